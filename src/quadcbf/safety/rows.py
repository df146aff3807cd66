"""Constraint rows G w <= b of the safety QP at both levels: one per obstacle and one for the ground plane
(when there is one), each with the declared errors' inflation, and, when a disturbance or velocity error is
declared, a robust distance row for each of them (safety/robust.py).

Velocity level (decision: commanded velocity u, 3 variables). Under the velocity form of the
geometric controller the translational loop is v' = a_d + (k_v/m)(u - v), so
    a_rel = c'' - v' = (c'' - a_d + (k_v/m) v) - (k_v/m) u.
Rotor level (decision: rotor thrusts f, 4 variables), on the offset point q = p + l R e3:
    q'' = a0 + G_q f,   G_q = (1/m) R e3 1^T - l R hat(e3) J^-1 A_M,
    a0 = -g e3 + drag/m + l R (Omega x (Omega x e3)) + l R hat(e3) J^-1 (Omega x J Omega),
with A_M the moment rows of the allocation matrix, so a_rel = -a0 - G_q f.
Either way a_rel = alpha + B w, and each barrier condition g . P a_rel + c0 >= 0 becomes
    -(P g)^T B w <= (P g) . alpha + c0,
normalised to a unit row. Rows also report h and whether the vehicle is inside the safe radius.

Model assumptions, each exact for the defaults: the velocity-level model holds when the controller
feeds forward the body drag (``drag_feedforward``, on by default; without it the drag acts as an
unmodelled deceleration); the rotor level treats the commanded thrusts as applied, exact without a
motor lag (the Pegasus default) and approximate with one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf import math3d as V
from quadcbf.math3d import dot3
from quadcbf.safety.barriers import (
    SMOOTHING_EPS_M_S,
    cone_condition,
    distance_condition,
    escape_condition,
    unit_or_fallback,
)
from quadcbf.safety.config import KIND_DISTANCE
from quadcbf.safety.ground import ground_relative_tuples
from quadcbf.safety.observer import disturbance_estimate
from quadcbf.safety.obstacles import COL_VELOCITY
from quadcbf.safety.relative import matrix_vector, relative_tuples
from quadcbf.safety.robust import extra_radius, gain_bounds, relative_speed, robust_active, robust_cost
from quadcbf.vehicle import GRAVITY_M_S2

GROUND_KAPPA_1_S = 4.0
"""Class-K gain of the ground plane's rows (row_kappa)."""

ESCAPE_SPEED_M_S = 0.5  # separation rate demanded when already inside a safe radius
ESCAPE_GAIN_1_S = 5.0  # how fast that rate is demanded (about the velocity loop's k_v/m)


@njit(cache=True, inline="always")
def barrier_gradient(p_rel, v_rel, P, r, use_cone, kappa, fallback, normalized=False):
    """(P g, c0, h, inside): the condition (P g) . a_rel + c0 >= 0 for one obstacle (fallback: the escape
    direction when p_rel has none, relative.relative_state). p_rel, v_rel and P g are 3-tuples, P a row-major
    9-tuple (relative.relative_tuples)."""
    inside = V.norm3(p_rel) <= r
    if inside:
        direction = unit_or_fallback(p_rel, fallback)
        h, g, c0 = escape_condition(p_rel, v_rel, direction, max(kappa, ESCAPE_GAIN_1_S), ESCAPE_SPEED_M_S)
    elif use_cone:
        h, g, c0 = cone_condition(p_rel, v_rel, r, kappa, SMOOTHING_EPS_M_S, normalized)
    else:
        h, g, c0 = distance_condition(p_rel, v_rel, r, kappa)
    return matrix_vector(P, g), c0, h, inside


@njit(cache=True, inline="always")
def normalise_row(G, b, k, rhs):
    """b[k] = rhs, then row k and b[k] divided by the row's norm (its squares summed in column order), both left
    as they are when the row vanishes: every row of both levels is a unit row."""
    scale = 0.0
    for j in range(G.shape[1]):
        scale += G[k, j] * G[k, j]
    scale = np.sqrt(scale)
    b[k] = rhs
    if scale > 1e-12:
        for j in range(G.shape[1]):
            G[k, j] = G[k, j] / scale
        b[k] = rhs / scale


@njit(cache=True, inline="always")
def row_count(m, fp):
    """(geometric, blocks) of the filter's QP for m obstacles: ``geometric`` rows per block, one per obstacle
    and one for the ground (if any); block 0 is the filter's own barrier, and further blocks repeat every
    geometric row (block_spec): at the other end of a thrust-gain interval, and as robust distance rows."""
    geometric = m + (1 if fp.ground else 0)
    gains = 2 if fp.gain_error > 0.0 else 1
    robust = robust_active(fp) and fp.kind != KIND_DISTANCE
    return geometric, gains * (2 if robust else 1)


@njit(cache=True, inline="always")
def block_spec(block, fp):
    """(own barrier?, thrust gain beta) of block ``block`` (row_count): the filter's own barrier at each end of
    the gain interval, then the robust distance rows at each end."""
    lo, hi = gain_bounds(fp)
    gains = 2 if fp.gain_error > 0.0 else 1
    beta = lo if block % gains == 0 else hi
    return block < gains, beta


@njit(cache=True, inline="always")
def geometry(q, q_dot, obstacles, i, t, extra_m, use_cone, fp):
    """relative_tuples of point q against obstacle i, or against the ground plane for i = len(obstacles)."""
    if i < obstacles.shape[0]:
        return relative_tuples(q, q_dot, obstacles[i], t, extra_m, use_cone)
    return ground_relative_tuples(q, q_dot, fp.ground_z_m)


@njit(cache=True, inline="always")
def barrier_row(q, q_dot, obstacles, i, t, fp, lift_m, use_cone, kappa, robust):
    """(P g, c0, h, inside) of obstacle i (or the ground) with the declared errors' inflation (and ``lift_m``,
    the rotor level's offset l), and the worst-case cost subtracted from c0 when ``robust`` (never from an
    escape row). P g a 3-tuple."""
    m = obstacles.shape[0]
    velocity = ((obstacles[i, COL_VELOCITY], obstacles[i, COL_VELOCITY + 1], obstacles[i, COL_VELOCITY + 2])
                if i < m else (0.0, 0.0, 0.0))
    extra = fp.safe_extra_m + lift_m + extra_radius(fp, relative_speed(q_dot, velocity))
    p_rel, v_rel, P, r_ob, fallback = geometry(q, q_dot, obstacles, i, t, extra, use_cone, fp)
    gP, c0, h, inside = barrier_gradient(p_rel, v_rel, P, r_ob + extra, use_cone, kappa, fallback,
                                         fp.normalized_cone)
    if robust and not inside:
        c0 -= robust_cost(gP, fp, kappa)
    return gP, c0, h, inside


@njit(cache=True, inline="always")
def row_kappa(i, m, fp, kappa):
    """The class-K gain of row i: the filter's, except for the ground plane's, which uses GROUND_KAPPA_1_S.
    A plane cannot be gone round, only braked for, so it needs no early steering; with kappa = 1 its row
    bounds the sink rate at every flying height (from rest, -kappa eps s / d ~ -0.5 m/s^2 of downward
    acceleration at 1 m, whichever the filter) and held back every descent of the test campaign."""
    # At the rotor level the plane's row keeps the moments' columns: with the collective alone, the row of a
    # tilted vehicle asked for more thrust than the rotors have and the flights fell (18 of 50 in the test
    # campaign), while with all four columns 46 of 50 reached the goal.
    return kappa if i < m else max(kappa, GROUND_KAPPA_1_S)


@njit(cache=True, inline="always")
def own_kappa(fp):
    """kappa of the filter's own rows: the declared one, but for the robust "distance" filter at least the
    robust rows' (safety/robust.py): its rows carry the worst-case cost themselves, and at kappa = 1 that cost
    pushed a hovering vehicle away from every obstacle within about 4 m (no flight of the wind campaign reached
    its goal)."""
    if fp.kind == KIND_DISTANCE and robust_active(fp):
        return max(fp.kappa, fp.robust_kappa)
    return fp.kappa


@njit(cache=True)
def velocity_rows(x, t, a_d, obstacles, fp, kv_over_m):
    """Rows on the commanded velocity (G (rows, 3), b (rows,)), and h (geometric,), inside (geometric,) for the
    obstacles and the ground; rows = geometric x blocks (row_count; block 0 first, its h is reported)."""
    geometric, blocks = row_count(obstacles.shape[0], fp)
    G = np.zeros((geometric * blocks, 3))
    b = np.zeros(geometric * blocks)
    h = np.zeros(geometric)
    inside = np.zeros(geometric, dtype=np.bool_)
    velocity_rows_into(x, t, a_d, obstacles, fp, kv_over_m, G, b, h, inside)
    return G, b, h, inside


@njit(cache=True)
def velocity_rows_into(x, t, a_d, obstacles, fp, kv_over_m, G, b, h, inside):
    """velocity_rows into arrays of exactly its shapes (the flight loop's, allocated once per flight): every
    entry is written."""
    m = obstacles.shape[0]
    geometric, blocks = row_count(m, fp)
    p, v = x[0:3], x[3:6]
    use_cone = fp.kind != KIND_DISTANCE
    robust_own = robust_active(fp) and not use_cone
    d_hat = disturbance_estimate(fp) if use_cone else (0.0, 0.0, 0.0)  # the cone rows' estimate (observer.py)
    for block in range(blocks):
        own, beta = block_spec(block, fp)
        # a_rel = -v' = alpha - beta (k_v/m) u, v' = beta (a_d + (k_v/m)(u - v) + g e3) - g e3: the model's
        # velocity loop with the thrust's effect scaled by beta (safety/robust.py)
        alpha = (beta * (kv_over_m * v[0] - a_d[0]), beta * (kv_over_m * v[1] - a_d[1]),
                 beta * (kv_over_m * v[2] - a_d[2]) + (1.0 - beta) * GRAVITY_M_S2)
        for i in range(geometric):
            # one call site (barrier_row is inlined): the filter's own row, or the robust distance row
            kappa = row_kappa(i, m, fp, own_kappa(fp)) if own else fp.robust_kappa
            gP, c0, hi, ins = barrier_row(p, v, obstacles, i, t, fp, 0.0, use_cone and own, kappa,
                                          robust_own if own else True)
            if own:
                if block == 0:
                    h[i], inside[i] = hi, ins
                rhs = dot3(gP, alpha) - dot3(gP, d_hat) + c0  # the cone's v' with the estimated disturbance
            else:
                rhs = dot3(gP, alpha) + c0  # the robust distance row pays for every d in the set instead
            k = block * geometric + i
            G[k, 0], G[k, 1], G[k, 2] = V.scale(beta * kv_over_m, gP)
            normalise_row(G, b, k, rhs)


@njit(cache=True)
def offset_point_dynamics(x, offset_l, veh):
    """q, q', and the affine map q'' = a0 + G_q f of the offset point q = p + l R e3 (q, q', a0 as arrays)."""
    Gq, H, RJ = np.empty((3, 4)), np.empty((3, 3)), np.empty((3, 3))
    q, q_dot, a0 = offset_point_into(x, offset_l, veh, Gq, H, RJ)
    return V.arr(q), V.arr(q_dot), V.arr(a0), Gq


@njit(cache=True)
def offset_point_into(x, offset_l, veh, Gq, H, RJ):
    """offset_point_dynamics with q, q', a0 as 3-tuples and G_q written into ``Gq`` (3, 4), through the scratch
    H = hat(e3) J^-1 and RJ = R H (3, 3): the rotor filter's per-tick form, allocating nothing."""
    R = x[6:15].reshape(3, 3)
    r0, r1, r2 = (x[6], x[9], x[12]), (x[7], x[10], x[13]), (x[8], x[11], x[14])  # columns of R
    v, omega = (x[3], x[4], x[5]), (x[15], x[16], x[17])
    J, Jinv, m = veh.inertia_kg_m2, veh.inertia_inv, veh.mass_kg
    j0, j1, j2 = (J[0, 0], J[1, 0], J[2, 0]), (J[0, 1], J[1, 1], J[2, 1]), (J[0, 2], J[1, 2], J[2, 2])
    i0, i1, i2 = ((Jinv[0, 0], Jinv[1, 0], Jinv[2, 0]), (Jinv[0, 1], Jinv[1, 1], Jinv[2, 1]),
                  (Jinv[0, 2], Jinv[1, 2], Jinv[2, 2]))
    e3 = (0.0, 0.0, 1.0)
    q = (x[0] + offset_l * R[0, 2], x[1] + offset_l * R[1, 2], x[2] + offset_l * R[2, 2])
    q_dot = V.add(v, V.scale(offset_l, V.mat_vec(r0, r1, r2, V.cross(omega, e3))))
    drag, body_v = veh.drag_body, V.mat_t_vec(r0, r1, r2, v)
    a0 = V.mat_vec(r0, r1, r2, ((-drag[0]) * body_v[0], (-drag[1]) * body_v[1], (-drag[2]) * body_v[2]))
    a0 = (a0[0] / m, a0[1] / m, a0[2] / m - GRAVITY_M_S2)
    a0 = V.add(a0, V.scale(offset_l, V.mat_vec(r0, r1, r2, V.cross(omega, V.cross(omega, e3)))))
    gyro = V.mat_vec(i0, i1, i2, V.cross(omega, V.mat_vec(j0, j1, j2, omega)))
    a0 = V.add(a0, V.scale(offset_l, V.mat_vec(r0, r1, r2, V.cross(e3, gyro))))
    _mm3_into(HAT_E3, Jinv, H)
    _mm3_into(R, H, RJ)  # R hat(e3) J^-1
    A = veh.allocation
    for i in range(3):
        for j in range(4):
            Gq[i, j] = R[i, 2] / m - offset_l * (RJ[i, 0] * A[1, j] + RJ[i, 1] * A[2, j] + RJ[i, 2] * A[3, j])
    return q, q_dot, a0


HAT_E3 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


@njit(cache=True)
def _mm3_into(A, B, out):
    """out = A @ B for 3x3 matrices, in math3d.mm3's order."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True)
def rotor_rows(x, t, obstacles, fp, veh):
    """Rows on the four rotor thrusts (as velocity_rows) for the offset point q = p + l R e3, whose safe
    radius grows by l; the gain interval scales the thrusts' effect, q'' = a0 + beta G_q f."""
    geometric, blocks = row_count(obstacles.shape[0], fp)
    G = np.zeros((geometric * blocks, 4))
    b = np.zeros(geometric * blocks)
    h = np.zeros(geometric)
    inside = np.zeros(geometric, dtype=np.bool_)
    rotor_rows_into(x, t, obstacles, fp, veh, G, b, h, inside, np.empty((3, 4)), np.empty((3, 3)), np.empty((3, 3)))
    return G, b, h, inside


@njit(cache=True)
def rotor_rows_into(x, t, obstacles, fp, veh, G, b, h, inside, Gq, H, RJ):
    """rotor_rows into arrays of exactly its shapes, with offset_point_into's scratch (Gq, H, RJ)."""
    m = obstacles.shape[0]
    geometric, blocks = row_count(m, fp)
    q, q_dot, a0 = offset_point_into(x, fp.offset_l_m, veh, Gq, H, RJ)
    lift = fp.offset_l_m
    for block in range(blocks):  # a_rel = -a0 - beta G_q f
        own, beta = block_spec(block, fp)
        for i in range(geometric):
            kappa = row_kappa(i, m, fp, fp.kappa) if own else fp.robust_kappa  # one call site, as above
            gP, c0, hi, ins = barrier_row(q, q_dot, obstacles, i, t, fp, lift, own, kappa, not own)
            if own and block == 0:
                h[i], inside[i] = hi, ins
            k = block * geometric + i
            for j in range(4):
                G[k, j] = beta * (gP[0] * Gq[0, j] + gP[1] * Gq[1, j] + gP[2] * Gq[2, j])
            normalise_row(G, b, k, c0 - dot3(gP, a0))
