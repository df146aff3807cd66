"""The ground plane: ``[world] ground`` and ``ground_z``, a horizontal plane z = ground_z (world ENU).

The vehicle's bounding sphere touching the plane is a collision, like touching an obstacle. The embedded
simulator applies no contact force (obstacles have none either): a flight that hits the ground is
measured, not stopped. The MuJoCo back-end can make contacts physical.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

MAX_GROUND_DEPTH_M = 1e5
"""|ground_z|: the same 100 km scale as every coordinate (scenarios/limits.py)."""


@dataclass(frozen=True)
class WorldConfig:
    """The world the vehicle flies in: a ground plane at ``ground_z_m`` (on by default) or none."""

    ground: bool = True
    ground_z_m: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.ground, (bool, np.bool_)):
            raise ValueError(f"world.ground must be true or false, not {self.ground!r}")
        if not (math.isfinite(self.ground_z_m) and abs(self.ground_z_m) <= MAX_GROUND_DEPTH_M):
            raise ValueError(f"world.ground_z must be a finite number within +-{MAX_GROUND_DEPTH_M:g} m")


def ground_clearance_m(points_m: np.ndarray, world: WorldConfig, vehicle_radius_m: float) -> np.ndarray:
    """Gap between the vehicle's bounding sphere and the ground for each point (m); +inf without ground."""
    z = np.asarray(points_m, dtype=float)[..., 2]
    if not world.ground:
        return np.full(z.shape, np.inf)
    return z - world.ground_z_m - vehicle_radius_m


@njit(cache=True)
def ground_relative_tuples(q, q_dot, ground_z_m):
    """(p_rel, v_rel, P, radius, fallback) of point q against the plane z = ground_z, as
    relative.relative_tuples gives them for an obstacle (3-tuples, P a row-major 9-tuple): the plane's nearest
    point is straight below, so p_rel and v_rel are vertical and P = e3 e3^T (motion along the plane is free:
    the projection C3BF of a plane); the escape direction is down (towards the plane), radius 0 (the safe
    radius is the vehicle's extra alone)."""
    P = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    return (0.0, 0.0, ground_z_m - q[2]), (0.0, 0.0, -q_dot[2]), P, 0.0, (0.0, 0.0, -1.0)
