"""Obstacles: spheres and finite cylinders moving at constant velocity (world frame ENU)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

SPHERE, CYLINDER = 0, 1
# Columns of the packed obstacle array the compiled kernels read.
COL_SHAPE, COL_CENTER, COL_VELOCITY, COL_RADIUS, COL_AXIS, COL_HALF_HEIGHT = 0, 1, 4, 7, 8, 11
PACKED_WIDTH = 12


def _vec3(values, name: str) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(3)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be three finite numbers, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A sphere, or a cylinder of finite ``height_m`` (``inf`` for unbounded) along unit ``axis``.

    ``center_m`` is the position at t = 0; the obstacle moves as center_m + velocity_m_s * t.
    """

    shape: str
    center_m: np.ndarray
    radius_m: float
    velocity_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height_m: float = float("inf")
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        if self.shape not in ("sphere", "cylinder"):
            raise ValueError(f"shape must be 'sphere' or 'cylinder', not {self.shape!r}")
        object.__setattr__(self, "center_m", _vec3(self.center_m, "center"))
        object.__setattr__(self, "velocity_m_s", _vec3(self.velocity_m_s, "velocity"))
        axis = np.array(self.axis, dtype=float).reshape(3)
        scale = np.max(np.abs(axis))  # normalise in two steps: no overflow for huge finite entries
        if not np.isfinite(scale) or scale < 1e-9:
            raise ValueError("cylinder axis must be a non-zero finite vector")
        axis = axis / scale
        object.__setattr__(self, "axis", _vec3(axis / np.linalg.norm(axis), "axis"))
        if not (self.radius_m > 0 and np.isfinite(self.radius_m)):
            raise ValueError("radius must be a positive finite number")
        if not self.height_m > 0:  # inf allowed: an unbounded cylinder
            raise ValueError("height must be positive")

    def center_at(self, t_s: float | np.ndarray) -> np.ndarray:
        """Centre position (3,) at time t, or (n, 3) for an array of times."""
        t = np.asarray(t_s, dtype=float)
        return self.center_m + np.multiply.outer(t, self.velocity_m_s)


def sphere(center, radius, velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle("sphere", center, float(radius), velocity)


def cylinder(center, radius, height=float("inf"), axis=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle("cylinder", center, float(radius), velocity, float(height), axis)


def pack(obstacles: list[Obstacle] | tuple[Obstacle, ...]) -> np.ndarray:
    """Obstacles as a float array (n, PACKED_WIDTH) for the compiled kernels."""
    out = np.zeros((len(obstacles), PACKED_WIDTH))
    for i, ob in enumerate(obstacles):
        out[i, COL_SHAPE] = SPHERE if ob.shape == "sphere" else CYLINDER
        out[i, COL_CENTER:COL_CENTER + 3] = ob.center_m
        out[i, COL_VELOCITY:COL_VELOCITY + 3] = ob.velocity_m_s
        out[i, COL_RADIUS] = ob.radius_m
        out[i, COL_AXIS:COL_AXIS + 3] = ob.axis
        out[i, COL_HALF_HEIGHT] = 0.5 * ob.height_m if ob.shape == "cylinder" else 0.0
    return out


def unpack(packed: np.ndarray) -> list[Obstacle]:
    """Inverse of ``pack``."""
    obstacles = []
    for row in np.atleast_2d(packed):
        center = row[COL_CENTER:COL_CENTER + 3]
        velocity = row[COL_VELOCITY:COL_VELOCITY + 3]
        if int(row[COL_SHAPE]) == SPHERE:
            obstacles.append(sphere(center, row[COL_RADIUS], velocity))
        else:
            obstacles.append(cylinder(center, row[COL_RADIUS], 2.0 * row[COL_HALF_HEIGHT],
                                      row[COL_AXIS:COL_AXIS + 3], velocity))
    return obstacles
