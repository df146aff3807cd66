"""The physics back-end seam: anything that holds a vehicle state and advances it.

The embedded back-end integrates dynamics/rigid_body.py with RK4. Another engine (Isaac Sim via
Pegasus, MuJoCo, hardware-in-the-loop) plugs in by implementing the same three methods and
returning states in the 22-float layout of dynamics/state.py (world ENU, body FLU).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from quadcbf.dynamics.rigid_body import rk4_step
from quadcbf.vehicle import Vehicle


class PhysicsBackend(Protocol):
    def reset(self, x0: np.ndarray) -> None: ...

    def step(self, rotor_speed_cmd_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
        """Advance by dt_s with the rotor command held; return the new state vector."""
        ...

    @property
    def state(self) -> np.ndarray: ...


class EmbeddedBackend:
    """quadcbf's own rigid-body simulator (RK4, rotor command held over each step)."""

    def __init__(self, vehicle: Vehicle) -> None:
        self._veh = vehicle.arrays()
        self._x = np.zeros(22)

    def reset(self, x0: np.ndarray) -> None:
        self._x = np.array(x0, dtype=float)

    def step(self, rotor_speed_cmd_rad_s: np.ndarray, dt_s: float) -> np.ndarray:
        self._x = rk4_step(self._x, np.asarray(rotor_speed_cmd_rad_s, dtype=float), float(dt_s), self._veh)
        return self._x

    @property
    def state(self) -> np.ndarray:
        return self._x.copy()
