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

from quadcbf.math3d import cross, dot3, mm3, mtv3, mv3, norm3
from quadcbf.safety.barriers import (
    SMOOTHING_EPS_M_S,
    cone_condition,
    distance_condition,
    escape_condition,
    unit_or_fallback,
)
from quadcbf.safety.config import KIND_DISTANCE
from quadcbf.safety.ground import ground_relative_state
from quadcbf.safety.observer import disturbance_estimate
from quadcbf.safety.obstacles import COL_VELOCITY
from quadcbf.safety.relative import relative_state
from quadcbf.safety.robust import extra_radius, gain_bounds, relative_speed, robust_active, robust_cost
from quadcbf.vehicle import GRAVITY_M_S2

ZERO3 = np.zeros(3)
GROUND_KAPPA_1_S = 4.0
"""Class-K gain of the ground plane's rows (row_kappa)."""

ESCAPE_SPEED_M_S = 0.5  # separation rate demanded when already inside a safe radius
ESCAPE_GAIN_1_S = 5.0  # how fast that rate is demanded (about the velocity loop's k_v/m)


@njit(cache=True)
def barrier_gradient(p_rel, v_rel, P, r, use_cone, kappa, fallback, normalized=False):
    """(P g, c0, h, inside): the condition (P g) . a_rel + c0 >= 0 for one obstacle (fallback: the escape
    direction when p_rel has none, relative.relative_state)."""
    inside = norm3(p_rel) <= r
    if inside:
        direction = unit_or_fallback(p_rel, fallback)
        h, g, c0 = escape_condition(p_rel, v_rel, direction, max(kappa, ESCAPE_GAIN_1_S), ESCAPE_SPEED_M_S)
    elif use_cone:
        h, g, c0 = cone_condition(p_rel, v_rel, r, kappa, SMOOTHING_EPS_M_S, normalized)
    else:
        h, g, c0 = distance_condition(p_rel, v_rel, r, kappa)
    return mv3(P, g), c0, h, inside


@njit(cache=True)
def normalised(row, rhs):
    scale = np.sqrt(np.sum(row * row))
    if scale > 1e-12:
        return row / scale, rhs / scale
    return row, rhs


@njit(cache=True)
def row_count(m, fp):
    """(geometric, blocks) of the filter's QP for m obstacles: ``geometric`` rows per block, one per obstacle
    and one for the ground (if any); block 0 is the filter's own barrier, and further blocks repeat every
    geometric row (block_spec): at the other end of a thrust-gain interval, and as robust distance rows."""
    geometric = m + (1 if fp.ground else 0)
    gains = 2 if fp.gain_error > 0.0 else 1
    robust = robust_active(fp) and fp.kind != KIND_DISTANCE
    return geometric, gains * (2 if robust else 1)


@njit(cache=True)
def block_spec(block, fp):
    """(own barrier?, thrust gain beta) of block ``block`` (row_count): the filter's own barrier at each end of
    the gain interval, then the robust distance rows at each end."""
    lo, hi = gain_bounds(fp)
    gains = 2 if fp.gain_error > 0.0 else 1
    beta = lo if block % gains == 0 else hi
    return block < gains, beta


@njit(cache=True)
def geometry(q, q_dot, obstacles, i, t, extra_m, use_cone, fp):
    """relative_state of point q against obstacle i, or against the ground plane for i = len(obstacles)."""
    if i < obstacles.shape[0]:
        return relative_state(q, q_dot, obstacles[i], t, extra_m, use_cone)
    return ground_relative_state(q, q_dot, fp.ground_z_m)


@njit(cache=True)
def barrier_row(q, q_dot, obstacles, i, t, fp, lift_m, use_cone, kappa, robust):
    """(P g, c0, h, inside) of obstacle i (or the ground) with the declared errors' inflation (and ``lift_m``,
    the rotor level's offset l), and the worst-case cost subtracted from c0 when ``robust`` (never from an
    escape row)."""
    velocity = obstacles[i, COL_VELOCITY:COL_VELOCITY + 3] if i < obstacles.shape[0] else ZERO3
    extra = fp.safe_extra_m + lift_m + extra_radius(fp, relative_speed(q_dot, velocity))
    p_rel, v_rel, P, r_ob, fallback = geometry(q, q_dot, obstacles, i, t, extra, use_cone, fp)
    gP, c0, h, inside = barrier_gradient(p_rel, v_rel, P, r_ob + extra, use_cone, kappa, fallback,
                                         fp.normalized_cone)
    if robust and not inside:
        c0 -= robust_cost(gP, fp, kappa)
    return gP, c0, h, inside


@njit(cache=True)
def row_kappa(i, m, fp, kappa):
    """The class-K gain of row i: the filter's, except for the ground plane's, which uses GROUND_KAPPA_1_S.
    A plane cannot be gone round, only braked for, so it needs no early steering; with kappa = 1 its row
    bounds the sink rate at every flying height (from rest, -kappa eps s / d ~ -0.5 m/s^2 of downward
    acceleration at 1 m, whichever the filter) and held back every descent of the test campaign."""
    # At the rotor level the plane's row keeps the moments' columns: with the collective alone, the row of a
    # tilted vehicle asked for more thrust than the rotors have and the flights fell (18 of 50 in the test
    # campaign), while with all four columns 46 of 50 reached the goal.
    return kappa if i < m else max(kappa, GROUND_KAPPA_1_S)


@njit(cache=True)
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
    m = obstacles.shape[0]
    geometric, blocks = row_count(m, fp)
    G = np.zeros((geometric * blocks, 3))
    b = np.zeros(geometric * blocks)
    h = np.zeros(geometric)
    inside = np.zeros(geometric, dtype=np.bool_)
    p, v = x[0:3], x[3:6]
    use_cone = fp.kind != KIND_DISTANCE
    robust_own = robust_active(fp) and not use_cone
    d_hat = disturbance_estimate(fp) if use_cone else ZERO3  # the cone rows' estimate (observer.py)
    for block in range(blocks):
        own, beta = block_spec(block, fp)
        # a_rel = -v' = alpha - beta (k_v/m) u, v' = beta (a_d + (k_v/m)(u - v) + g e3) - g e3: the model's
        # velocity loop with the thrust's effect scaled by beta (safety/robust.py)
        alpha = beta * (kv_over_m * v - a_d)
        alpha[2] += (1.0 - beta) * GRAVITY_M_S2
        for i in range(geometric):
            if own:
                gP, c0, hi, ins = barrier_row(p, v, obstacles, i, t, fp, 0.0, use_cone,
                                              row_kappa(i, m, fp, own_kappa(fp)), robust_own)
                if block == 0:
                    h[i], inside[i] = hi, ins
                rhs = dot3(gP, alpha) - dot3(gP, d_hat) + c0  # the cone's v' with the estimated disturbance
            else:
                gP, c0, _, _ = barrier_row(p, v, obstacles, i, t, fp, 0.0, False, fp.robust_kappa, True)
                rhs = dot3(gP, alpha) + c0  # the robust distance row pays for every d in the set instead
            k = block * geometric + i
            G[k], b[k] = normalised(beta * kv_over_m * gP, rhs)
    return G, b, h, inside


@njit(cache=True)
def offset_point_dynamics(x, offset_l, veh):
    """q, q', and the affine map q'' = a0 + G_q f of the offset point q = p + l R e3."""
    R = x[6:15].reshape(3, 3)
    v, omega = x[3:6], x[15:18]
    J, Jinv, m = veh.inertia_kg_m2, veh.inertia_inv, veh.mass_kg
    e3 = np.array([0.0, 0.0, 1.0])
    q = x[0:3] + offset_l * R[:, 2]
    q_dot = v + offset_l * mv3(R, cross(omega, e3))
    a0 = mv3(R, -veh.drag_body * mtv3(R, v)) / m
    a0[2] -= GRAVITY_M_S2
    a0 += offset_l * mv3(R, cross(omega, cross(omega, e3)))
    a0 += offset_l * mv3(R, cross(e3, mv3(Jinv, cross(omega, mv3(J, omega)))))
    hat_e3 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    RJ = mm3(R, mm3(hat_e3, Jinv))  # R hat(e3) J^-1
    A = veh.allocation
    Gq = np.empty((3, 4))
    for i in range(3):
        for j in range(4):
            Gq[i, j] = R[i, 2] / m - offset_l * (RJ[i, 0] * A[1, j] + RJ[i, 1] * A[2, j] + RJ[i, 2] * A[3, j])
    return q, q_dot, a0, Gq


@njit(cache=True)
def rotor_rows(x, t, obstacles, fp, veh):
    """Rows on the four rotor thrusts (as velocity_rows) for the offset point q = p + l R e3, whose safe
    radius grows by l; the gain interval scales the thrusts' effect, q'' = a0 + beta G_q f."""
    m = obstacles.shape[0]
    geometric, blocks = row_count(m, fp)
    G = np.zeros((geometric * blocks, 4))
    b = np.zeros(geometric * blocks)
    h = np.zeros(geometric)
    inside = np.zeros(geometric, dtype=np.bool_)
    q, q_dot, a0, Gq = offset_point_dynamics(x, fp.offset_l_m, veh)
    lift = fp.offset_l_m
    row = np.empty(4)
    for block in range(blocks):  # a_rel = -a0 - beta G_q f
        own, beta = block_spec(block, fp)
        for i in range(geometric):
            if own:
                gP, c0, hi, ins = barrier_row(q, q_dot, obstacles, i, t, fp, lift, True,
                                              row_kappa(i, m, fp, fp.kappa), False)
                if block == 0:
                    h[i], inside[i] = hi, ins
            else:
                gP, c0, _, _ = barrier_row(q, q_dot, obstacles, i, t, fp, lift, False, fp.robust_kappa, True)
            for j in range(4):
                row[j] = beta * (gP[0] * Gq[0, j] + gP[1] * Gq[1, j] + gP[2] * Gq[2, j])
            k = block * geometric + i
            G[k], b[k] = normalised(row, c0 - dot3(gP, a0))
    return G, b, h, inside
