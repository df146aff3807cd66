"""Obstacles: spheres, finite cylinders and boxes moving at constant velocity (world frame ENU).

The compiled kernels read obstacles as rows of one float array (``pack``), at the named columns
below; a column a shape does not use holds its neutral value (0, axis e3, yaw cos 1 / sin 0).

Packed columns (PACKED_WIDTH = 17):

    0  COL_SHAPE       SPHERE (0), CYLINDER (1) or BOX (2)
    1  COL_CENTER      centre at t = 0 (3 columns, m)
    4  COL_VELOCITY    constant velocity (3 columns, m/s)
    7  COL_RADIUS      sphere or cylinder radius (m); 0 for a box
    8  COL_AXIS        cylinder unit axis (3 columns); e3 otherwise
    11 COL_HALF_HEIGHT half a cylinder's height (m, inf when unbounded); 0 otherwise
    12 COL_HALF_SIZE   a box's half edge lengths along its own x, y, z (3 columns, m); 0 otherwise
    15 COL_YAW_COS     cos of a box's yaw about world z; 1 otherwise
    16 COL_YAW_SIN     sin of a box's yaw; 0 otherwise

A box's own axes are world x, y, z turned by ``yaw`` about world z: its frame maps to the world by
R = Rz(yaw), so a point q has box coordinates R^T (q - c(t)). A box has no radius: it is its own
"centre set", the way a cylinder's axis segment is (safety/geometry.py, docs/metrics.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

SPHERE, CYLINDER, BOX = 0, 1, 2
SHAPES = ("sphere", "cylinder", "box")
# Columns of the packed obstacle array the compiled kernels read (module docstring).
COL_SHAPE, COL_CENTER, COL_VELOCITY, COL_RADIUS, COL_AXIS, COL_HALF_HEIGHT = 0, 1, 4, 7, 8, 11
COL_HALF_SIZE, COL_YAW_COS, COL_YAW_SIN = 12, 15, 16
PACKED_WIDTH = 17
LEGACY_PACKED_WIDTH = 12  # logs written before boxes existed: spheres and cylinders only


def _vec3(values, name: str) -> np.ndarray:
    arr = np.array(values, dtype=float).reshape(3)
    listed = arr.tolist()
    if not (math.isfinite(listed[0]) and math.isfinite(listed[1]) and math.isfinite(listed[2])):
        raise ValueError(f"{name} must be three finite numbers, got {listed}")
    arr.setflags(write=False)
    return arr


_UP = (0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class Obstacle:
    """A sphere, a cylinder of finite ``height_m`` (``inf`` for unbounded) along unit ``axis``, or a box
    of full edge lengths ``size_m`` turned by ``yaw_deg`` about world z (``radius_m`` 0 for a box).

    ``center_m`` is the position at t = 0; the obstacle moves as center_m + velocity_m_s * t.
    """

    shape: str
    center_m: np.ndarray
    radius_m: float
    velocity_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    height_m: float = float("inf")
    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    size_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"shape must be 'sphere', 'cylinder' or 'box', not {self.shape!r}")
        object.__setattr__(self, "center_m", _vec3(self.center_m, "center"))
        object.__setattr__(self, "velocity_m_s", _vec3(self.velocity_m_s, "velocity"))
        object.__setattr__(self, "size_m", _vec3(self.size_m, "size"))
        axis = np.array(self.axis, dtype=float).reshape(3)
        if tuple(axis.tolist()) == _UP:  # the default: already a unit vector (the steps below return it exactly)
            object.__setattr__(self, "axis", _vec3(axis, "axis"))
        else:
            scale = np.max(np.abs(axis))  # normalise in two steps: no overflow for huge finite entries
            if not np.isfinite(scale) or scale < 1e-9:
                raise ValueError("cylinder axis must be a non-zero finite vector")
            axis = axis / scale
            object.__setattr__(self, "axis", _vec3(axis / np.linalg.norm(axis), "axis"))
        if not math.isfinite(self.yaw_deg):
            raise ValueError("yaw must be a finite number of degrees")
        if self.shape == "box":
            if not np.all(self.size_m > 0):
                raise ValueError(f"box size must be three positive edge lengths, got {self.size_m.tolist()}")
            if self.radius_m != 0.0:
                raise ValueError("a box has no radius (radius_m must be 0)")
            return
        if self.size_m.tolist() != [0.0, 0.0, 0.0] or self.yaw_deg != 0.0:
            raise ValueError("only a box has a size and a yaw")
        if not (self.radius_m > 0 and np.isfinite(self.radius_m)):
            raise ValueError("radius must be a positive finite number")
        if not self.height_m > 0:  # inf allowed: an unbounded cylinder
            raise ValueError("height must be positive")

    @property
    def half_size_m(self) -> np.ndarray:
        """A box's half edge lengths along its own axes (zeros for the other shapes)."""
        return 0.5 * self.size_m

    @property
    def rotation(self) -> np.ndarray:
        """Rz(yaw): box frame to world (the identity for the other shapes)."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def center_at(self, t_s: float | np.ndarray) -> np.ndarray:
        """Centre position (3,) at time t, or (n, 3) for an array of times."""
        t = np.asarray(t_s, dtype=float)
        return self.center_m + np.multiply.outer(t, self.velocity_m_s)


def sphere(center, radius, velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle("sphere", center, float(radius), velocity)


def cylinder(center, radius, height=float("inf"), axis=(0.0, 0.0, 1.0), velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    return Obstacle("cylinder", center, float(radius), velocity, float(height), axis)


def box(center, size, yaw_deg=0.0, velocity=(0.0, 0.0, 0.0)) -> Obstacle:
    """A box of full edge lengths ``size`` (m) along its own axes, turned by ``yaw_deg`` about world z."""
    return Obstacle("box", center, 0.0, velocity, size_m=size, yaw_deg=float(yaw_deg))


def pack(obstacles: list[Obstacle] | tuple[Obstacle, ...]) -> np.ndarray:
    """Obstacles as a float array (n, PACKED_WIDTH) for the compiled kernels (module docstring)."""
    out = np.zeros((len(obstacles), PACKED_WIDTH))
    out[:, COL_AXIS + 2] = 1.0
    out[:, COL_YAW_COS] = 1.0
    for i, ob in enumerate(obstacles):
        out[i, COL_SHAPE] = SHAPES.index(ob.shape)
        out[i, COL_CENTER:COL_CENTER + 3] = ob.center_m
        out[i, COL_VELOCITY:COL_VELOCITY + 3] = ob.velocity_m_s
        out[i, COL_RADIUS] = ob.radius_m
        out[i, COL_AXIS:COL_AXIS + 3] = ob.axis
        if ob.shape == "cylinder":
            out[i, COL_HALF_HEIGHT] = 0.5 * ob.height_m
        elif ob.shape == "box":
            out[i, COL_HALF_SIZE:COL_HALF_SIZE + 3] = ob.half_size_m
            yaw = math.radians(ob.yaw_deg)
            out[i, COL_YAW_COS], out[i, COL_YAW_SIN] = math.cos(yaw), math.sin(yaw)
    return out


def unpack(packed: np.ndarray) -> list[Obstacle]:
    """Inverse of ``pack`` (a box's yaw comes back in (-180, 180] deg); also reads the 12 columns of
    logs written before boxes existed."""
    obstacles = []
    for row in np.atleast_2d(packed):
        center = row[COL_CENTER:COL_CENTER + 3]
        velocity = row[COL_VELOCITY:COL_VELOCITY + 3]
        kind = int(row[COL_SHAPE])
        if kind == SPHERE:
            obstacles.append(sphere(center, row[COL_RADIUS], velocity))
        elif kind == CYLINDER:
            obstacles.append(cylinder(center, row[COL_RADIUS], 2.0 * row[COL_HALF_HEIGHT],
                                      row[COL_AXIS:COL_AXIS + 3], velocity))
        else:
            yaw = math.degrees(math.atan2(row[COL_YAW_SIN], row[COL_YAW_COS]))
            obstacles.append(box(center, 2.0 * row[COL_HALF_SIZE:COL_HALF_SIZE + 3], yaw, velocity))
    return obstacles
