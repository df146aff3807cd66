"""Relative kinematics of a point q of the vehicle and one packed obstacle.

Spheres: p_rel = c - q, v_rel = c' - q'. A finite cylinder is treated as the capsule around its
axis segment, lengthened at each end by ``safe_extra_m`` (the vehicle radius plus margin): the
relevant obstacle point is the segment point nearest to q. (The capsule around the unlengthened
segment would already contain the inflated cylinder; the lengthening is for the switch below. Its
cost: on the axis the kept-out set reaches r + 2e (plus the lead) beyond an end face instead of e,
and the filter and its "inside" flag treat a vehicle closer than that as too close.)
Boxes: safety/box.py (the face planes for the cone, the nearest point for the distance barrier).
Beside the segment this is the seed's projection C3BF (eqs. 24-25): p_rel, v_rel
and a_rel are projected with P = I - n n^T, so motion along the axis is free. Beyond an end it is
the sphere C3BF about the segment's end, which stays safe when the cylinder is approached along
its axis. The switch between the two is where h jumps down (the sphere barrier counts axial
motion as passing by); the lengthening puts that switch a full inflation above the real end
face, plus CAP_LEAD_S times the axial speed towards the middle (the side's barrier, which treats the
axis as going on, takes over that much earlier; beyond the switch the sphere stays about the end
lengthened by the inflation, so h depends on the velocity only through which side of the switch q
is), so a vehicle sliding off the end has room to correct before it reaches the side: the velocity
loop answers a new command in about m / k_v (0.18 s for the Iris), and a fixed 0.3 m is crossed in
0.08 s at 4 m/s (measured: a descent past a vertical cylinder's top face at 3.8 m/s touched its side,
-0.009 m; with the lead, +0.333 m).
Obstacles move at constant velocity, so c'' = 0.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf import math3d as V
from quadcbf.safety.barriers import SMOOTHING_EPS_M_S
from quadcbf.safety.box import box_relative_state
from quadcbf.safety.obstacles import (
    BOX,
    COL_AXIS,
    COL_CENTER,
    COL_HALF_HEIGHT,
    COL_RADIUS,
    COL_SHAPE,
    COL_VELOCITY,
    CYLINDER,
)

CAP_LEAD_S = 0.2  # the switch moves out by the axial closing speed times this (about the velocity loop's m / k_v)


@njit(cache=True)
def relative_state(q, q_dot, obstacle, t, safe_extra_m, use_cone):
    """(p_rel, v_rel, P, radius, fallback): P the projection to apply to accelerations (3x3), and the
    escape direction for when p_rel is too short to give one.

    safe_extra_m (vehicle radius + margin) lengthens a cylinder's segment and inflates a box;
    use_cone picks a box's geometry (the cone's face planes, or the distance barrier's nearest point).
    The arrays of ``relative_tuples``, for callers off the per-tick path.
    """
    p_rel, v_rel, P, radius, fallback = relative_tuples(q, q_dot, obstacle, t, safe_extra_m, use_cone)
    return V.arr(p_rel), V.arr(v_rel), matrix_array(P), radius, fallback


@njit(cache=True, inline="always")
def relative_tuples(q, q_dot, obstacle, t, safe_extra_m, use_cone):
    """relative_state with p_rel and v_rel as 3-tuples and P as a row-major 9-tuple: what the rows use every
    tick, so that spheres and cylinders allocate nothing (the arithmetic is the arrays' own, entry by entry)."""
    if obstacle[COL_SHAPE] == BOX:
        p_arr, v_arr, P_arr, fallback = box_relative_state(V.arr(q), V.arr(q_dot), obstacle, t, safe_extra_m,
                                                           use_cone, SMOOTHING_EPS_M_S)
        return V.tup(p_arr), V.tup(v_arr), matrix_tuple(P_arr), obstacle[COL_RADIUS], fallback
    vel = (obstacle[COL_VELOCITY], obstacle[COL_VELOCITY + 1], obstacle[COL_VELOCITY + 2])
    c = (obstacle[COL_CENTER] + t * vel[0], obstacle[COL_CENTER + 1] + t * vel[1],
         obstacle[COL_CENTER + 2] + t * vel[2])
    p_rel = (c[0] - q[0], c[1] - q[1], c[2] - q[2])
    v_rel = (vel[0] - q_dot[0], vel[1] - q_dot[1], vel[2] - q_dot[2])
    P = IDENTITY9
    if obstacle[COL_SHAPE] == CYLINDER:
        n = (obstacle[COL_AXIS], obstacle[COL_AXIS + 1], obstacle[COL_AXIS + 2])
        axial = -V.dot3(n, p_rel)  # coordinate of q along the axis, from the centre
        closing = -np.sign(axial) * V.dot3(n, (q_dot[0] - vel[0], q_dot[1] - vel[1], q_dot[2] - vel[2]))
        half = obstacle[COL_HALF_HEIGHT] + safe_extra_m  # closing: the axial speed towards the middle
        if abs(axial) <= half + CAP_LEAD_S * max(closing, 0.0):  # the switch, led by the closing speed
            P = (1.0 - n[0] * n[0], 0.0 - n[0] * n[1], 0.0 - n[0] * n[2],
                 0.0 - n[1] * n[0], 1.0 - n[1] * n[1], 0.0 - n[1] * n[2],
                 0.0 - n[2] * n[0], 0.0 - n[2] * n[1], 1.0 - n[2] * n[2])
            p_rel = V.add(p_rel, V.scale(axial, n))  # P p_rel: the axial part removed
            v_rel = V.sub(v_rel, V.scale(V.dot3(n, v_rel), n))
        else:
            p_rel = V.add(p_rel, V.scale(np.sign(axial) * half, n))
    return p_rel, v_rel, P, obstacle[COL_RADIUS], fallback_direction(obstacle)


IDENTITY9 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)



@njit(cache=True)
def matrix_tuple(M):
    """A 3x3 array as a row-major 9-tuple."""
    return (M[0, 0], M[0, 1], M[0, 2], M[1, 0], M[1, 1], M[1, 2], M[2, 0], M[2, 1], M[2, 2])


@njit(cache=True)
def matrix_array(P):
    """A row-major 9-tuple as a 3x3 array."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = P[3 * i + j]
    return out


@njit(cache=True, inline="always")
def matrix_vector(P, g):
    """P g for a row-major 9-tuple P and a 3-vector g (the sums in math3d.mv3's order)."""
    return (P[0] * g[0] + P[1] * g[1] + P[2] * g[2], P[3] * g[0] + P[4] * g[1] + P[5] * g[2],
            P[6] * g[0] + P[7] * g[1] + P[8] * g[2])


@njit(cache=True, inline="always")
def fallback_direction(obstacle):
    """A direction (3-tuple) for the degenerate case q at the obstacle point: perpendicular to a cylinder's
    axis, else e1. A tuple, so the rows allocate nothing for it on the ticks that do not need it."""
    if obstacle[COL_SHAPE] == CYLINDER:
        n = (obstacle[COL_AXIS], obstacle[COL_AXIS + 1], obstacle[COL_AXIS + 2])
        e = (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0)
        d = V.sub(e, V.scale(V.dot3(e, n), n))
        return V.scale(1.0 / V.norm3(d), d)
    return (1.0, 0.0, 0.0)
