"""The trajectory contract every reference generator follows."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Reference:
    """Flat outputs and their derivatives at one time (arrays (3,)) or many (arrays (n, 3)).

    World frame ENU, SI units; yaw in rad, yaw_rate rad/s, yaw_acceleration rad/s^2.
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    snap: np.ndarray
    yaw: np.ndarray | float
    yaw_rate: np.ndarray | float
    yaw_acceleration: np.ndarray | float


@runtime_checkable
class Trajectory(Protocol):
    """A time-parametrised reference, defined on [0, duration_s] and held constant after."""

    @property
    def duration_s(self) -> float: ...

    def sample(self, t: float | np.ndarray) -> Reference:
        """Reference at time t (s): scalar t gives (3,) arrays, an array of n times (n, 3)."""
        ...
