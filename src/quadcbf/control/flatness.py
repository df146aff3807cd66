"""Desired attitude and its first two derivatives from the desired force and yaw.

Given the desired force F (N) and its time derivatives F', F'' and the yaw reference
psi, psi', psi'', this builds R_d = [b1d b2d b3d] as in Lee et al. (2010):
    b3d = F/|F|,  b1c = [cos psi, sin psi, 0],  b2d = b3d x b1c / |b3d x b1c|,  b1d = b2d x b3d
and differentiates it exactly, giving Omega_d = vee(R_d^T R_d') and
Omega_d' = vee(R_d^T R_d'' - hat(Omega_d)^2). With F' = m j_d and F'' = m s_d this is the
differential-flatness feed-forward of Mellinger & Kumar (2011).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import cross, dot3, hat, mm3, mtm3, norm3, vee


@njit(cache=True)
def unit_derivatives(u, u1, u2):
    """n = u/|u| and its first two time derivatives, for u with derivatives u1, u2."""
    nu = norm3(u)
    n = u / nu
    n1 = u1 / nu - u * (dot3(u, u1) / nu**3)
    n2 = (u2 / nu - 2.0 * u1 * (dot3(u, u1) / nu**3)
          - u * ((dot3(u1, u1) + dot3(u, u2)) / nu**3)
          + u * (3.0 * dot3(u, u1) ** 2 / nu**5))
    return n, n1, n2


@njit(cache=True)
def desired_attitude(F, F1, F2, yaw, yaw_rate, yaw_acc, R_fallback):
    """R_d, Omega_d and Omega_d' (body frame of R_d) for a desired force and yaw.

    Degenerate inputs fall back gracefully: |F| ~ 0 keeps the current thrust axis
    (R_fallback's third column, no feed-forward); b3d parallel to the heading keeps
    R_fallback's first axis as the heading.
    """
    Rd = np.empty((3, 3))
    if norm3(F) < 1e-9:
        b3 = R_fallback[:, 2].copy()
        b31 = np.zeros(3)
        b32 = np.zeros(3)
    else:
        b3, b31, b32 = unit_derivatives(F, F1, F2)
    c, s = np.cos(yaw), np.sin(yaw)
    b1c = np.array([c, s, 0.0])
    b1c1 = yaw_rate * np.array([-s, c, 0.0])
    b1c2 = yaw_acc * np.array([-s, c, 0.0]) - yaw_rate**2 * np.array([c, s, 0.0])
    C = cross(b3, b1c)
    if norm3(C) < 1e-6:
        b1c = R_fallback[:, 0].copy()
        b1c1 = np.zeros(3)
        b1c2 = np.zeros(3)
        C = cross(b3, b1c)
    C1 = cross(b31, b1c) + cross(b3, b1c1)
    C2 = cross(b32, b1c) + 2.0 * cross(b31, b1c1) + cross(b3, b1c2)
    b2, b21, b22 = unit_derivatives(C, C1, C2)
    b1 = cross(b2, b3)
    b11 = cross(b21, b3) + cross(b2, b31)
    b12 = cross(b22, b3) + 2.0 * cross(b21, b31) + cross(b2, b32)
    Rd1 = np.empty((3, 3))
    Rd2 = np.empty((3, 3))
    for i in range(3):
        Rd[i, 0], Rd[i, 1], Rd[i, 2] = b1[i], b2[i], b3[i]
        Rd1[i, 0], Rd1[i, 1], Rd1[i, 2] = b11[i], b21[i], b31[i]
        Rd2[i, 0], Rd2[i, 1], Rd2[i, 2] = b12[i], b22[i], b32[i]
    W = mtm3(Rd, Rd1)
    omega_d = 0.5 * (vee(W) - vee(W.T))  # W is skew up to rounding
    H = hat(omega_d)
    A = mtm3(Rd, Rd2) - mm3(H, H)
    omega_d_dot = 0.5 * (vee(A) - vee(A.T))
    return Rd, omega_d, omega_d_dot
