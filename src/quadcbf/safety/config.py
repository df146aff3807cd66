"""Settings of the safety filter ([safety] in a scenario file)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from quadcbf.safety.observer import OBSERVER_SIZE

KIND_NONE, KIND_C3BF, KIND_C3BF_ROTOR, KIND_DISTANCE = 0, 1, 2, 3
FILTER_KINDS = {"none": KIND_NONE, "c3bf": KIND_C3BF, "c3bf-rotor": KIND_C3BF_ROTOR, "distance": KIND_DISTANCE}
"""Filter names and the integer kinds the compiled kernels switch on."""
FILTERS = tuple(FILTER_KINDS)
SOLVERS = ("active-set", "osqp")
ROBUST_MODES = ("off", "auto")
ROBUST_BOUNDS = ("disturbance_accel_m_s2", "position_error_m", "velocity_error_m_s", "latency_s", "obstacle_error_m")
"""SafetyConfig fields of the declared uncertainty (TOML keys without the unit suffix)."""


@dataclass(frozen=True)
class SafetyConfig:
    """Filter choice and its parameters (SI units).

    kappa: class-K gain of the CBF condition h' + kappa h >= 0 (1/s).
    margin_m: added to obstacle radius plus vehicle radius to form the safe radius.
    v_max_m_s: per-axis bound on the commanded velocity (velocity-level filters).
    offset_l_m: offset of the constrained point q = p + l R e3 (rotor-level filter). The moments move q
        through l, so l sets how much the minimum-change thrust correction rotates the body. On the 50
        random fields of the shipped campaign random_fields (tests/test_campaign.py), with
        ``"safety.offset_l"`` swept, the Iris tipped past 90 deg in 0 fields at l = 0.05 m, 0 at 0.1 m, 1 at
        0.2 m and 2 at 0.3 m (goal reached 84, 84, 92, 68 %), none touching an obstacle or the ground;
        0.05 m is the default.
    solver: "active-set" (our exact dense solver, the default) or "osqp".

    Declared uncertainty, each 0 by default (the nominal filter; safety/robust.py derives the tightening):
    disturbance_accel_m_s2 bounds the unmodelled relative acceleration, position_error_m and
    velocity_error_m_s the state estimate's errors, latency_s the command delay, obstacle_error_m the error
    of the obstacles' positions (None: not given, 0). robust = "off" (default) derives nothing: the bounds given
    are used, the others are 0; "auto" fills the ones not given from the scenario's own [wind], [plant],
    [sensing] and motor lag, and may choose kappa and v_max when the scenario leaves them out.
    """

    filter: str = "c3bf"
    kappa: float = 1.0
    margin_m: float = 0.1
    v_max_m_s: float = 10.0
    offset_l_m: float = 0.05
    solver: str = "active-set"
    robust: str = "off"
    disturbance_accel_m_s2: float | None = None
    position_error_m: float | None = None
    velocity_error_m_s: float | None = None
    latency_s: float | None = None
    obstacle_error_m: float | None = None

    def __post_init__(self) -> None:
        if self.filter not in FILTERS:
            raise ValueError(f"unknown filter {self.filter!r}; choose from {', '.join(FILTERS)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; choose from {', '.join(SOLVERS)}")
        for name in ("kappa", "v_max_m_s", "offset_l_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"safety.{name} must be positive")
        if not self.margin_m >= 0:
            raise ValueError("safety.margin_m must be >= 0")
        if self.robust not in ROBUST_MODES:
            raise ValueError(f"unknown safety.robust {self.robust!r}; choose from {', '.join(ROBUST_MODES)}")
        for name in ROBUST_BOUNDS:
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"safety.{name} must be a finite number >= 0, not {value!r}")


class FilterParams(NamedTuple):
    """Safety settings in the flat form the compiled kernels take (robust fields: safety/robust.py)."""

    kind: int
    kappa: float
    safe_extra_m: float  # vehicle radius + margin, added to every obstacle radius
    v_max_m_s: float
    offset_l_m: float
    slack_weight: float
    steer_time_s: float = 0.85  # k_v / k_x of the nominal controller (the Iris gains' 8.5 / 10): box.hides_target
    ground: bool = False  # a ground plane z = ground_z_m to keep off
    ground_z_m: float = 0.0
    disturbance_accel_m_s2: float = 0.0  # D: bound on the unmodelled relative acceleration (horizontal part)
    disturbance_vertical_m_s2: float = 0.0  # its vertical part (equal to D for a declared, isotropic bound)
    gain_error: float = 0.0  # delta: the thrust's effect is (c +- delta) times the model's (mass, k_f errors)
    gain_center: float = 1.0  # c, the middle of that interval
    velocity_error_m_s: float = 0.0  # E_v: bound on the velocity estimate's error
    inflation_m: float = 0.0  # E_p + E_o: position and obstacle errors, added to every safe radius
    latency_s: float = 0.0  # tau: the command's delay, covered by |v_rel| tau + a_max tau^2 / 2
    accel_bound_m_s2: float = 0.0  # a_max of that bound
    robust_kappa: float = 4.0  # class-K gain of the robust distance rows (safety/robust.py)
    normalized_cone: bool = False  # the speed-normalised collision cone (barriers.py), used by the robust filters
    estimate_bounds: np.ndarray = np.zeros(2)  # live [E_p, E_v] from the estimator's covariance (robust = "auto")
    observer: np.ndarray = np.zeros(OBSERVER_SIZE)  # the cone rows' disturbance estimate and its state
    # (observer.py): give each flight its own, observer.observer_state(); the default is shared
