"""Desired attitude and its first two derivatives from the desired force and yaw.

Given the desired force F (N) and its time derivatives F', F'' and the yaw reference
psi, psi', psi'', this builds R_d = [b1d b2d b3d] as in Lee et al. (2010):
    b3d = F/|F|,  b1c = [cos psi, sin psi, 0],  b2d = b3d x b1c / |b3d x b1c|,  b1d = b2d x b3d
and differentiates it exactly, giving Omega_d = vee(R_d^T R_d') and
Omega_d' = vee(R_d^T R_d'' - hat(Omega_d)^2). With F' = m j_d and F'' = m s_d this is the
differential-flatness feed-forward of Mellinger & Kumar (2011). Vectors are tuples (math3d.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf import math3d as V


@njit(cache=True)
def unit_derivatives(u, u1, u2):
    """n = u/|u| and its first two time derivatives, for u with derivatives u1, u2 (tuples)."""
    nu = V.norm3(u)
    k1 = V.dot3(u, u1) / nu**3
    k2 = (V.dot3(u1, u1) + V.dot3(u, u2)) / nu**3 - 3.0 * V.dot3(u, u1) ** 2 / nu**5
    n = V.scale(1.0 / nu, u)
    n1 = V.sub(V.scale(1.0 / nu, u1), V.scale(k1, u))
    n2 = V.sub(V.sub(V.scale(1.0 / nu, u2), V.scale(2.0 * k1, u1)), V.scale(k2, u))
    return n, n1, n2


@njit(cache=True)
def attitude_from_force(F, F1, F2, yaw, yaw_rate, yaw_acc, b3_fallback, b1_fallback):
    """(b1, b2, b3, Omega_d, Omega_d') as tuples; the columns of R_d and its body rates.

    Degenerate inputs fall back gracefully: |F| ~ 0 keeps the current thrust axis
    (no feed-forward); b3d parallel to the heading keeps the current first body axis.
    """
    zero = (0.0, 0.0, 0.0)
    if V.norm3(F) < 1e-9:
        b3, b31, b32 = b3_fallback, zero, zero
    else:
        b3, b31, b32 = unit_derivatives(F, F1, F2)
    c, s = np.cos(yaw), np.sin(yaw)
    b1c = (c, s, 0.0)
    b1c1 = (-s * yaw_rate, c * yaw_rate, 0.0)
    b1c2 = (-s * yaw_acc - c * yaw_rate**2, c * yaw_acc - s * yaw_rate**2, 0.0)
    C = V.cross(b3, b1c)
    if V.norm3(C) < 1e-6:
        b1c, b1c1, b1c2 = b1_fallback, zero, zero
        C = V.cross(b3, b1c)
    C1 = V.add(V.cross(b31, b1c), V.cross(b3, b1c1))
    C2 = V.add(V.add(V.cross(b32, b1c), V.scale(2.0, V.cross(b31, b1c1))), V.cross(b3, b1c2))
    b2, b21, b22 = unit_derivatives(C, C1, C2)
    b1 = V.cross(b2, b3)
    b11 = V.add(V.cross(b21, b3), V.cross(b2, b31))
    b12 = V.add(V.add(V.cross(b22, b3), V.scale(2.0, V.cross(b21, b31))), V.cross(b2, b32))
    # Omega_d = vee(R_d^T R_d'): with columns b_i, (R_d^T R_d')_{ij} = b_i . b_j'
    wx = 0.5 * (V.dot3(b3, b21) - V.dot3(b2, b31))
    wy = 0.5 * (V.dot3(b1, b31) - V.dot3(b3, b11))
    wz = 0.5 * (V.dot3(b2, b11) - V.dot3(b1, b21))
    # Omega_d' = vee(R_d^T R_d''), since hat(Omega_d)^2 is symmetric and drops out of vee
    ax = 0.5 * (V.dot3(b3, b22) - V.dot3(b2, b32))
    ay = 0.5 * (V.dot3(b1, b32) - V.dot3(b3, b12))
    az = 0.5 * (V.dot3(b2, b12) - V.dot3(b1, b22))
    return b1, b2, b3, (wx, wy, wz), (ax, ay, az)


@njit(cache=True)
def desired_attitude(F, F1, F2, yaw, yaw_rate, yaw_acc, R_fallback):
    """Array form: (R_d (3,3), Omega_d (3,), Omega_d' (3,)) for arrays F, F', F'' and a fallback R."""
    b1, b2, b3, w, a = attitude_from_force(V.tup(F), V.tup(F1), V.tup(F2), yaw, yaw_rate, yaw_acc,
                                           V.tup(R_fallback[:, 2]), V.tup(R_fallback[:, 0]))
    Rd = np.empty((3, 3))
    for i in range(3):
        Rd[i, 0], Rd[i, 1], Rd[i, 2] = b1[i], b2[i], b3[i]
    return Rd, V.arr(w), V.arr(a)
