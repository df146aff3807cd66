"""Relative kinematics of a point q of the vehicle and one packed obstacle.

Spheres: p_rel = c - q, v_rel = c' - q'. A finite cylinder is treated as the capsule around its
axis segment, lengthened at each end by ``end_extension_m`` (the vehicle radius plus margin): the
relevant obstacle point is the segment point nearest to q. (The capsule around the unlengthened
segment would already contain the inflated cylinder; the lengthening is for the switch below. Its
cost: on the axis the kept-out set reaches r + 2e beyond an end face instead of e, e = end_extension_m,
and the filter and its "inside" flag treat a vehicle closer than that as too close.)
Beside the segment this is the seed's projection C3BF (eqs. 24-25): p_rel, v_rel
and a_rel are projected with P = I - n n^T, so motion along the axis is free. Beyond an end it is
the sphere C3BF about the segment's end, which stays safe when the cylinder is approached along
its axis. The switch between the two is where h jumps down (the sphere barrier counts axial
motion as passing by); the lengthening puts that switch a full inflation above the real end
face, so a vehicle sliding off the end has room to correct before it reaches the side.
Obstacles move at constant velocity, so c'' = 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import dot3
from quadcbf.safety.obstacles import (
    COL_AXIS,
    COL_CENTER,
    COL_HALF_HEIGHT,
    COL_RADIUS,
    COL_SHAPE,
    COL_VELOCITY,
    CYLINDER,
)


@njit(cache=True)
def relative_state(q, q_dot, obstacle, t, end_extension_m):
    """(p_rel, v_rel, P, radius) where P is the projection to apply to accelerations (3x3)."""
    c = obstacle[COL_CENTER:COL_CENTER + 3] + t * obstacle[COL_VELOCITY:COL_VELOCITY + 3]
    c_dot = obstacle[COL_VELOCITY:COL_VELOCITY + 3].copy()
    p_rel = c - q
    v_rel = c_dot - q_dot
    P = np.eye(3)
    if obstacle[COL_SHAPE] == CYLINDER:
        n = obstacle[COL_AXIS:COL_AXIS + 3]
        half = obstacle[COL_HALF_HEIGHT] + end_extension_m
        axial = -dot3(n, p_rel)  # coordinate of q along the axis, from the centre
        if abs(axial) <= half:
            for i in range(3):
                for j in range(3):
                    P[i, j] -= n[i] * n[j]
            p_rel = p_rel + axial * n  # P p_rel: the axial part removed
            v_rel = v_rel - dot3(n, v_rel) * n
        else:
            p_rel = p_rel + np.sign(axial) * half * n
    return p_rel, v_rel, P, obstacle[COL_RADIUS]


@njit(cache=True)
def fallback_direction(obstacle):
    """A direction for the degenerate case q at the obstacle point: perpendicular to a cylinder's axis."""
    if obstacle[COL_SHAPE] == CYLINDER:
        n = obstacle[COL_AXIS:COL_AXIS + 3]
        e = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        d = e - dot3(e, n) * n
        return d / np.sqrt(dot3(d, d))
    return np.array([1.0, 0.0, 0.0])
