"""The clearance metrics of one point at one time, compiled, rounding exactly as ``safety/geometry.py`` does.

``metrics.clearance_table`` measures every logged position with numpy (``geometry.surface_distance_m``,
``geometry.center_distance_m``, ``metrics.beyond_end_face``). The in-loop metrics (flight_stats.py) measure
one position per tick instead; to give the same numbers to the last bit, ``point_clearance`` repeats
numpy's operations in numpy's order: the offset d = p - (c + t v), norms as sqrt((x0^2 + x1^2) + x2^2), the
cylinder's axial coordinate d @ axis and the box coordinates d @ R with the fused multiply-adds of
OpenBLAS's kernels (stream_sums.py), hypot for the cylinder's rim.

``metric_rows`` lays the obstacles out for it, from the same Obstacle objects ``clearance_table`` uses
(``unpack(log.obstacles)``), one row each (columns GEO_*).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quadcbf.safety.obstacles import (
    BOX,
    COL_AXIS,
    COL_CENTER,
    COL_HALF_HEIGHT,
    COL_HALF_SIZE,
    COL_RADIUS,
    COL_SHAPE,
    COL_VELOCITY,
    COL_YAW_COS,
    COL_YAW_SIN,
    CYLINDER,
    SHAPES,
    Obstacle,
)
from quadcbf.simulation.stream_sums import matmat3_column, matvec3

GEO_SHAPE, GEO_CENTER, GEO_VELOCITY, GEO_RADIUS, GEO_AXIS, GEO_HALF_HEIGHT, GEO_ROTATION, GEO_HALF_SIZE = (
    0, 1, 4, 7, 8, 11, 12, 21)
GEO_WIDTH = 24
SPHERE_CODE, CYLINDER_CODE, BOX_CODE = (float(SHAPES.index(s)) for s in ("sphere", "cylinder", "box"))


def metric_rows(obstacles: list[Obstacle]) -> np.ndarray:
    """(m, GEO_WIDTH): each obstacle's shape code, centre, velocity, radius, axis, half height (0.5 height,
    inf when unbounded), rotation (row-major) and half sizes, the values numpy's geometry reads."""
    out = np.zeros((len(obstacles), GEO_WIDTH))
    for i, ob in enumerate(obstacles):
        out[i, GEO_SHAPE] = SHAPES.index(ob.shape)
        out[i, GEO_CENTER:GEO_CENTER + 3] = ob.center_m
        out[i, GEO_VELOCITY:GEO_VELOCITY + 3] = ob.velocity_m_s
        out[i, GEO_RADIUS] = ob.radius_m
        out[i, GEO_AXIS:GEO_AXIS + 3] = ob.axis
        out[i, GEO_HALF_HEIGHT] = 0.5 * ob.height_m
        out[i, GEO_ROTATION:GEO_ROTATION + 9] = ob.rotation.reshape(9)
        out[i, GEO_HALF_SIZE:GEO_HALF_SIZE + 3] = ob.half_size_m
    return out


def packed_metric_rows(packed: np.ndarray) -> np.ndarray:
    """``metric_rows(unpack(packed))`` without building the Obstacles: each value as ``unpack`` and the
    Obstacle's own normalisation give it, by the same operations (a cylinder's axis scaled by its largest
    entry, then by its norm; a box's yaw through atan2 and back), so the same bits (tests/test_streamed_metrics.py)."""
    out = np.zeros((len(packed), GEO_WIDTH))
    for i, row in enumerate(packed):
        kind = int(row[COL_SHAPE])
        out[i, GEO_SHAPE] = kind
        out[i, GEO_CENTER:GEO_CENTER + 3] = row[COL_CENTER:COL_CENTER + 3]
        out[i, GEO_VELOCITY:GEO_VELOCITY + 3] = row[COL_VELOCITY:COL_VELOCITY + 3]
        out[i, GEO_RADIUS] = row[COL_RADIUS] if kind != BOX else 0.0
        out[i, GEO_AXIS + 2] = 1.0
        out[i, GEO_HALF_HEIGHT] = np.inf
        yaw = math.radians(math.degrees(math.atan2(row[COL_YAW_SIN], row[COL_YAW_COS]))) if kind == BOX else 0.0
        c, s = math.cos(yaw), math.sin(yaw)
        out[i, GEO_ROTATION:GEO_ROTATION + 9] = (c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)  # Obstacle.rotation's
        if kind == CYLINDER:
            axis = np.array(row[COL_AXIS:COL_AXIS + 3], dtype=float)
            axis = axis / np.max(np.abs(axis))
            out[i, GEO_AXIS:GEO_AXIS + 3] = axis / np.linalg.norm(axis)
            out[i, GEO_HALF_HEIGHT] = 0.5 * (2.0 * row[COL_HALF_HEIGHT])
        elif kind == BOX:
            out[i, GEO_HALF_SIZE:GEO_HALF_SIZE + 3] = 0.5 * (2.0 * row[COL_HALF_SIZE:COL_HALF_SIZE + 3])
    return out


@njit(cache=True)
def _norm3(a, b, c):
    return np.sqrt((a * a + b * b) + c * c)


@njit(cache=True)
def point_clearance(px, py, pz, t, row, vehicle_radius):
    """(clearance, centre distance) of the vehicle's bounding sphere at p, time t, against one obstacle row:
    ``clearance_table``'s two entries for that tick, bit for bit (module docstring)."""
    d0 = px - (row[GEO_CENTER] + t * row[GEO_VELOCITY])
    d1 = py - (row[GEO_CENTER + 1] + t * row[GEO_VELOCITY + 1])
    d2 = pz - (row[GEO_CENTER + 2] + t * row[GEO_VELOCITY + 2])
    shape = row[GEO_SHAPE]
    if shape == SPHERE_CODE:
        norm = _norm3(d0, d1, d2)
        return (norm - row[GEO_RADIUS]) - vehicle_radius, norm
    if shape == BOX_CODE:
        rot = row[GEO_ROTATION:GEO_ROTATION + 9].reshape(3, 3)
        e0 = abs(matmat3_column(d0, d1, d2, rot, 0)) - row[GEO_HALF_SIZE]
        e1 = abs(matmat3_column(d0, d1, d2, rot, 1)) - row[GEO_HALF_SIZE + 1]
        e2 = abs(matmat3_column(d0, d1, d2, rot, 2)) - row[GEO_HALF_SIZE + 2]
        outside = _norm3(max(e0, 0.0), max(e1, 0.0), max(e2, 0.0))
        surface = outside + min(max(max(e0, e1), e2), 0.0)
        return surface - vehicle_radius, outside
    axis = row[GEO_AXIS:GEO_AXIS + 3]
    z = matvec3(d0, d1, d2, axis)
    dr = _norm3(d0 - z * axis[0], d1 - z * axis[1], d2 - z * axis[2]) - row[GEO_RADIUS]
    half = row[GEO_HALF_HEIGHT]
    dz = abs(z) - half
    surface = math.hypot(max(dr, 0.0), max(dz, 0.0)) + min(max(dr, dz), 0.0)
    clearance = surface - vehicle_radius
    if math.isfinite(half) and abs(z) > half:  # beyond an end face: safe radius + clearance (metrics.py)
        return clearance, (row[GEO_RADIUS] + vehicle_radius) + clearance
    zc = min(max(z, -half), half)
    return clearance, _norm3(d0 - zc * axis[0], d1 - zc * axis[1], d2 - zc * axis[2])
