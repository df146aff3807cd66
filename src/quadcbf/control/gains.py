"""Controller settings (the geometric SE(3) law of Lee, Leok & McClamroch 2010)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from quadcbf.vehicle import Vehicle, iris


@dataclass(frozen=True)
class ControllerGains:
    """Gains of the SE(3) law; defaults are the Pegasus Simulator's Iris example's.

    ``flatness_feedforward``: Omega_d and its derivative from the reference jerk and snap.
    ``drag_feedforward``: cancel the known body drag at the measured velocity (see geometric.py).
    """

    k_position: float = 10.0
    k_velocity: float = 8.5
    k_attitude: float = 3.5
    k_angular_rate: float = 0.5
    flatness_feedforward: bool = True
    drag_feedforward: bool = True

    def __post_init__(self) -> None:
        for name in ("k_position", "k_velocity", "k_attitude", "k_angular_rate"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"controller gain {name} must be a positive finite number, not {value!r}")

    @classmethod
    def scaled_for(cls, vehicle: Vehicle, **overrides) -> ControllerGains:
        """The Pegasus Iris gains scaled to another airframe: k_x, k_v by mass and k_R, k_Omega by the
        roll/pitch inertia, which keeps the Iris's closed-loop natural frequencies and damping (the
        error dynamics are m e'' = -k_x e - k_v e' and J e_R'' ~ -k_R e_R - k_Omega e_R'). The Iris
        gets exactly the defaults. ``overrides``: gains or switches set explicitly."""
        reference = iris()
        mass_ratio = vehicle.mass_kg / reference.mass_kg
        inertia_ratio = float(np.mean(np.diag(vehicle.inertia_kg_m2)[:2]) /
                              np.mean(np.diag(reference.inertia_kg_m2)[:2]))
        base = cls()
        scaled = {"k_position": base.k_position * mass_ratio, "k_velocity": base.k_velocity * mass_ratio,
                  "k_attitude": base.k_attitude * inertia_ratio,
                  "k_angular_rate": base.k_angular_rate * inertia_ratio}
        return cls(**{**scaled, **overrides})

    def array(self) -> np.ndarray:
        """[k_x, k_v, k_R, k_Omega, flatness_ff, drag_ff] as floats for the compiled kernels."""
        return np.array([self.k_position, self.k_velocity, self.k_attitude, self.k_angular_rate,
                         float(self.flatness_feedforward), float(self.drag_feedforward)])
