"""The robust filters' tilt bound, TILT_LIMIT_DEG, at both levels: the velocity filters' command box (tilt_box,
its docstring) and the rotor filter's tilt barrier, one second-order CBF row that keeps the body z axis within
the limit of the vertical, so the offset-point rows cannot bank the vehicle over (below).

Why. The c3bf-rotor rows act on q = p + l R e3 (rows.py); with l = 5 cm the only fast way they have to move q
sideways is an angular acceleration, and nothing in them limits the attitude that angular acceleration builds
up: measured on the shipped imperfect_world_robust study, the perfect-world flights tilted past 60 deg in a
third of the fields and past 90 deg in two.

The row. With b3 = R e3 and R' = R hat(Omega) (Omega body rates), let
    h = e3 . b3 - cos(theta_max)                      (>= 0: tilt at most theta_max),
    h'  = e3 . R (Omega x e3)  = R20 Omega_y - R21 Omega_x,
    h'' = e3 . R (Omega x (Omega x e3)) + e3 . R (Omega' x e3),
and the rigid body's Omega' = J^-1 (A_M f - Omega x J Omega) (A_M the moment rows of the allocation, f the
rotor thrusts), so with H = hat(e3) J^-1
    h'' = e3 . R (Omega x (Omega x e3) + e3 x J^-1 (Omega x J Omega)) - (R H)[2, :] A_M f,
affine in f: the same terms as the offset point's a0 and G_q divided by l (rows.offset_point_into). h has
relative degree two, so the row is the exponential (high-order) CBF condition of Nguyen & Sreenath (2016) /
Xiao & Belta (2019) with both poles at TILT_GAIN_1_S:
    h'' + 2 k h' + k^2 h >= 0   <=>   (R H)[2, :] A_M f <= a_z + 2 k h' + k^2 h,
which keeps h >= 0 from any state with h >= 0 and h' + k h >= 0 (hover is one), for the model the filter
believes in (thrusts applied as commanded: the filter's own assumption, kernel.rotor_filter).
It is on with the robust settings (robust != "off", like the velocity filters' tilt box); robust = "off" keeps
the seed's rotor filter unchanged.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.safety.rows import normalise_row
from quadcbf.vehicle import GRAVITY_M_S2

TILT_LIMIT_DEG = 45.0
"""The robust filters' bound on the tilt: of the velocity filters' command (tilt_box) and of the rotor
filter's attitude (tilt_row_into)."""

TILT_GAIN_1_S = 10.0
"""Both poles of the tilt row's second-order condition (1/s): about the attitude loop's bandwidth."""

COS_TILT_LIMIT = float(np.cos(np.radians(TILT_LIMIT_DEG)))


@njit(cache=True)
def tilt_barrier(x):
    """(h, h') of the tilt barrier at state x (h = cos(tilt) - cos(TILT_LIMIT_DEG))."""
    return x[14] - COS_TILT_LIMIT, x[12] * x[16] - x[13] * x[15]


@njit(cache=True)
def tilt_row_into(x, veh, G, b, k):
    """Write the tilt barrier's unit row G[k] f <= b[k] for the four rotor thrusts (see the module docstring)."""
    r20, r21, r22 = x[12], x[13], x[14]
    w0, w1, w2 = x[15], x[16], x[17]
    J, Jinv, A = veh.inertia_kg_m2, veh.inertia_inv, veh.allocation
    # e3 . R (Omega x (Omega x e3)): Omega x (Omega x e3) = (w0 w2, w1 w2, -(w0^2 + w1^2))
    a_z = r20 * w0 * w2 + r21 * w1 * w2 - r22 * (w0 * w0 + w1 * w1)
    # e3 . R (e3 x gyro), gyro = J^-1 (Omega x J Omega); e3 x g = (-g1, g0, 0)
    jw0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    jw1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    jw2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    c0, c1, c2 = w1 * jw2 - w2 * jw1, w2 * jw0 - w0 * jw2, w0 * jw1 - w1 * jw0
    g0 = Jinv[0, 0] * c0 + Jinv[0, 1] * c1 + Jinv[0, 2] * c2
    g1 = Jinv[1, 0] * c0 + Jinv[1, 1] * c1 + Jinv[1, 2] * c2
    a_z += -r20 * g1 + r21 * g0
    # (R H)[2, :] with H = hat(e3) J^-1: rows (-Jinv[1, :], Jinv[0, :], 0)
    s0 = -r20 * Jinv[1, 0] + r21 * Jinv[0, 0]
    s1 = -r20 * Jinv[1, 1] + r21 * Jinv[0, 1]
    s2 = -r20 * Jinv[1, 2] + r21 * Jinv[0, 2]
    for j in range(4):
        G[k, j] = s0 * A[1, j] + s1 * A[2, j] + s2 * A[3, j]
    h, h_dot = tilt_barrier(x)
    gain = TILT_GAIN_1_S
    normalise_row(G, b, k, a_z + 2.0 * gain * h_dot + gain * gain * h)


@njit(cache=True)
def tilt_box(v, a_d, kv_over_m, lo, hi):
    """Narrow the horizontal speed box to |u_i - v_i| <= delta (i = x, y), so that the model's horizontal
    acceleration |a_d,h + (k_v/m)(u_h - v_h)| <= |a_d,h| + (k_v/m) sqrt(2) delta stays within g tan(TILT_LIMIT_DEG)
    (at least a quarter of it for the command: a fast reference does not take all)."""
    a_max = GRAVITY_M_S2 * np.tan(np.radians(TILT_LIMIT_DEG))
    a_ref = np.sqrt(a_d[0] * a_d[0] + a_d[1] * a_d[1])
    delta = max(a_max - a_ref, 0.25 * a_max) / (kv_over_m * np.sqrt(2.0))
    for i in range(2):
        lo[i] = min(max(lo[i], v[i] - delta), hi[i])
        hi[i] = max(min(hi[i], v[i] + delta), lo[i])
