"""The compiled safety-filter step: rows built, QP solved, hard cases handled, outcome reported.

Hard cases (each reported per step through the returned flags):
- infeasible rows: the QP solver relaxes every row with one heavily penalised slack and returns
  the least-violating command (never the nominal command, never NaN); status 1. The infeasible
  flag is raised for any status but "solved" (also a solver that stopped short, e.g. OSQP not
  converging), so the log never hides a command that is not the exact optimum;
- inside a safe radius: that obstacle's row becomes an escape condition (barriers.py);
- head-on deadlock (velocity level): when the filter blocks progress, i.e. the safe command
  keeps less than STALL_RATIO of a nominal speed above STALL_MIN_SPEED_M_S, the nominal is
  re-solved with a lateral bias of TIE_BREAK_GAIN |v_nom| (at most TIE_BREAK_MAX_M_S) towards the
  vehicle's right of the blocking obstacle (direction p_rel x e3, or p_rel x e1 for an obstacle
  straight above or below); beside a cylinder, perpendicular to its axis as well (a horizontal
  cylinder is passed over). Below a lying cylinder across the way, or pinned on the ground beside it,
  the way round is along its axis to the nearer end (along_to_an_end); with the robust settings, pinned on the
  ground under such a cylinder, that cylinder decides even when another obstacle is nearer (pinned_under). The
  cone then opens on that
  side and the vehicle passes by. Beside a box the bias lies within the blocking face, towards its
  nearest passable border, and raises the nominal's component along it to at least that amount; it
  also applies, without a stall, while the face hides the nominal's target (box.py, rule 6: a wall
  across the path is walked round by its nearer side or over its top, by its right side when hit in
  the middle).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import cross3, dot3, norm3
from quadcbf.safety.box import face_bias, hides_target
from quadcbf.safety.config import KIND_DISTANCE, FilterParams  # noqa: F401  (FilterParams re-exported)
from quadcbf.safety.observer import observe, remember_command
from quadcbf.safety.obstacles import BOX, COL_AXIS, COL_CENTER, COL_SHAPE, COL_VELOCITY, CYLINDER
from quadcbf.safety.qp import STATUS_SOLVED, row_dot, solve_projection_qp_into
from quadcbf.safety.relative import relative_state, relative_tuples
from quadcbf.safety.rows import rotor_rows, rotor_rows_into, row_count, velocity_rows, velocity_rows_into
from quadcbf.safety.tilt import tilt_box, tilt_row_into
from quadcbf.safety.workspace import (  # noqa: F401  (RotorWork, VelocityWork re-exported)
    RotorWork,
    VelocityWork,
    rotor_work,
    thrust_box,
    velocity_work,
)

STALL_MIN_SPEED_M_S = 0.2
STALL_RATIO = 0.25
TIE_BREAK_GAIN = 0.5
TIE_BREAK_MAX_M_S = 1.0
TIE_BREAK_RIGHT_MIN = 0.1  # |bias . right| below this: bias upwards instead (tie_break_direction)
TIE_BREAK_SIDE_MIN_M_S = 0.02  # a blocked command sliding this fast against the bias sets the side instead
TIE_BREAK_END_MIDDLE_M = 0.1  # within this of a lying cylinder's middle, go round its end to the right
ACTIVE_TOL = 1e-7
CHANGED_TOL = 1e-12  # a command differing from the nominal by more than this (any entry) counts as changed

FLAG_CHANGED, FLAG_INFEASIBLE, FLAG_TIE_BREAK, FLAG_INSIDE = 0, 1, 2, 3
N_FLAGS = 4


@njit(cache=True)
def right_of(p_rel):
    """Unit vector to the right of the line of sight p_rel (deadlock tie-break direction)."""
    d = cross3(p_rel, np.array([0.0, 0.0, 1.0]))
    if norm3(d) < 1e-6 * max(norm3(p_rel), 1e-9):
        d = cross3(p_rel, np.array([1.0, 0.0, 0.0]))
    n = norm3(d)
    if n < 1e-12:
        return np.array([0.0, -1.0, 0.0])
    return d / n


@njit(cache=True)
def tie_break_direction(p_rel, P, obstacle):
    """Where to bias a blocked nominal: to the right of the line of sight, within the directions that
    open the cone. Beside a cylinder (P != I) motion along its axis is free, so the bias must be
    perpendicular to both the line of sight and the axis: p_rel x n, signed to the right, or upwards
    when that is nearly vertical. Vertical cylinders and spheres: right_of(p_rel)."""
    right = right_of(p_rel)
    if P[0, 0] + P[1, 1] + P[2, 2] > 2.5:  # sphere, or beyond a cylinder's end
        return right
    d = cross3(p_rel, obstacle[COL_AXIS:COL_AXIS + 3])
    n = norm3(d)
    if n < 1e-9:
        return right
    d = d / n
    s = dot3(d, right)
    # Sign: to the right, unless the bias is almost vertical (an axis nearly along "right", e.g. a
    # horizontal cylinder across the path), where s is rounding noise: then upwards. A sign taken
    # from noise would flip between ticks and the vehicle would never leave the stall.
    flip = s < 0.0 if abs(s) > TIE_BREAK_RIGHT_MIN else d[2] < 0.0
    return -d if flip else d


@njit(cache=True, inline="always")
def is_stalled(u, w_nom):
    speed = norm3(w_nom)
    return speed > STALL_MIN_SPEED_M_S and norm3(u) < STALL_RATIO * speed


@njit(cache=True)
def blocking_obstacle(x, t, w_nom, G, u, b, obstacles, fp, stalled):
    """The obstacle whose deadlock to break, or -1: when the command is stalled, the nearest obstacle whose
    row (in any block of rows.row_count) is active at u; else the nearest box whose face hides the nominal's
    target (box.hides_target), provided its row is active (one box at a time: a farther box's active row
    does not take over). Called only when the command is stalled or some box's row is active
    (tie_break_nominal's common case has returned before)."""
    best, best_gap = -1, np.inf
    q, q_dot = x[0:3], x[3:6]
    use_cone = fp.kind != KIND_DISTANCE
    m = obstacles.shape[0]  # the ground's row never blocks: a plane has no way round
    geometric = m + (1 if fp.ground else 0)
    for i in range(m):
        active = row_active(G, b, u, i, geometric)
        if stalled and active:  # the nearest active one: its gap from the tuples (no arrays to allocate)
            p_tup, _, _, r_ob, _ = relative_tuples(q, q_dot, obstacles[i], t, fp.safe_extra_m, use_cone)
            gap = norm3(p_tup) - r_ob - fp.safe_extra_m
        elif not stalled and obstacles[i][COL_SHAPE] == BOX:
            p_rel, _, P, r_ob, _ = relative_state(q, q_dot, obstacles[i], t, fp.safe_extra_m, use_cone)
            if not hides_target(q, t, w_nom, p_rel, P, obstacles[i], fp.safe_extra_m, fp.steer_time_s):
                continue
            gap = norm3(p_rel) - r_ob - fp.safe_extra_m
        else:
            continue
        if gap < best_gap:
            best_gap, best = gap, i
    if best >= 0 and not stalled and not row_active(G, b, u, best, geometric):
        return -1
    return best


@njit(cache=True, inline="always")
def row_active(G, b, u, i, geometric):
    """Whether row i is active at u in any block of rows (rows.row_count: every geometric-th row)."""
    for k in range(i, G.shape[0], geometric):  # noqa: SIM110  (a loop: numba compiles no generator for any())
        if row_dot(G, k, u) >= b[k] - 1e-6:
            return True
    return False


@njit(cache=True, inline="always")
def tie_break_nominal(x, t, w_nom, G, u, b, obstacles, fp):
    """(biased nominal, True) when the filter blocks progress (module docstring), else (w_nom, False).

    Inlined into the filter, the common case (not stalled, not pinned on the ground, no box row active: no
    obstacle can block) returns before a call that would copy the filter's records (biased_nominal does the rest).
    """
    m = obstacles.shape[0]
    on_ground = fp.ground and row_active(G, b, u, m, m + 1)
    blocked = is_stalled(u, w_nom) or on_ground
    if not (blocked or box_row_active(G, b, u, obstacles, m + (1 if fp.ground else 0))):
        return w_nom, False
    return biased_nominal(x, t, w_nom, G, u, b, obstacles, fp, blocked, on_ground)


@njit(cache=True, inline="always")
def box_row_active(G, b, u, obstacles, geometric):
    """Whether the row of some box is active at u (in any block of rows)."""
    for i in range(obstacles.shape[0]):  # noqa: SIM110  (a loop: numba compiles no generator for any())
        if obstacles[i][COL_SHAPE] == BOX and row_active(G, b, u, i, geometric):
            return True
    return False


@njit(cache=True)
def biased_nominal(x, t, w_nom, G, u, b, obstacles, fp, blocked, on_ground):
    """tie_break_nominal past its common case (blocked: the command is stalled or on_ground; else a box's row
    is active); on_ground: the ground's row is active at u.

    Spheres and cylinders: w_nom + s d with s = min(TIE_BREAK_GAIN |w_nom|, TIE_BREAK_MAX_M_S) and d from
    tie_break_direction. Boxes: the component of w_nom along the face direction d (box.face_bias) raised
    to at least s, because the nominal's own tangential part points back to the middle of a wall.
    With the ground's row active the filter is pinned against the plane, and an active obstacle row is
    treated as a stall even while the command still slides (it slides under a horizontal cylinder it cannot
    pass below, measured in the test campaign); the bias then loses any downward part (it knows the
    ground: under an obstacle close to the ground the way round is over or beside it, not under).
    """
    best = blocking_obstacle(x, t, w_nom, G, u, b, obstacles, fp, blocked)
    if best < 0:
        return w_nom, False  # not a copy: the caller re-solves only on a tie-break
    if on_ground and fp.normalized_cone:  # robust settings: pinned under a lying cylinder, that one decides
        under = pinned_under(x, t, w_nom, G, u, b, obstacles, fp)
        if under >= 0:
            best = under
    q = x[0:3]
    p_rel, _, P, _, _ = relative_state(q, x[3:6], obstacles[best], t, fp.safe_extra_m, fp.kind != KIND_DISTANCE)
    speed = min(TIE_BREAK_GAIN * norm3(w_nom), TIE_BREAK_MAX_M_S)
    if obstacles[best][COL_SHAPE] == BOX:
        d = face_bias(q, t, p_rel, P, obstacles[best], fp.safe_extra_m, right_of(p_rel))
        return w_nom + max(speed - dot3(w_nom, d), 0.0) * d, True
    direction = tie_break_direction(p_rel, P, obstacles[best])
    if dot3(direction, u) < -TIE_BREAK_SIDE_MIN_M_S:  # the blocked command already slides the other way: follow it
        direction = -direction
    if (on_ground or p_rel[2] > 0.0) and lies_across(obstacles[best], w_nom):  # pinned, or below its nearest point
        # Along the axis the nominal's own pull back to the path grows with the offset, so an added bias
        # would meet it half way under the cylinder and hold the vehicle there (measured: stalled at 0.85 m
        # of a 1 m half-length): raise the nominal's axial component to at least the bias speed instead.
        d = along_to_an_end(q, t, p_rel, obstacles[best])
        return w_nom + max(speed - dot3(w_nom, d), 0.0) * d, True
    if on_ground and direction[2] < 0.0:
        direction = off_the_ground(direction, p_rel)
    return w_nom + speed * direction, True


@njit(cache=True)
def pinned_under(x, t, w_nom, G, u, b, obstacles, fp):
    """The nearest lying cylinder across the way (lies_across) whose row is active and whose axis is above the
    vehicle, or -1. Pinned on the ground under it, the way out is along it to an end (along_to_an_end), even when
    another obstacle beside the vehicle is nearer: that one's bias, to its right, can point straight into the
    lying cylinder's row (measured in the robust study: a heavier vehicle sagged under a lying cylinder beside a
    standing one and crept at 0.1-0.3 m/s for the rest of the flight). Used with the robust settings only, so
    the nominal filter's flights stay the paper's."""
    q = x[0:3]
    m = obstacles.shape[0]
    best, best_gap = -1, np.inf
    for i in range(m):
        if not lies_across(obstacles[i], w_nom) or not row_active(G, b, u, i, m + 1):
            continue
        p_rel, _, _, r_ob, _ = relative_state(q, x[3:6], obstacles[i], t, fp.safe_extra_m, True)
        gap = norm3(p_rel) - r_ob - fp.safe_extra_m
        if p_rel[2] > 0.0 and gap < best_gap:
            best, best_gap = i, gap
    return best


@njit(cache=True)
def lies_across(obstacle, w_nom):
    """A lying cylinder (axis within 30 deg of horizontal) across the nominal's way (axis within 45 deg of
    perpendicular to it). One lying along the way is passed by its side, like a sphere."""
    n = obstacle[COL_AXIS:COL_AXIS + 3]
    return (obstacle[COL_SHAPE] == CYLINDER and abs(n[2]) <= 0.5
            and abs(dot3(n, w_nom)) <= np.sqrt(0.5) * norm3(w_nom))


@njit(cache=True)
def along_to_an_end(q, t, p_rel, obstacle):
    """Below a lying cylinder across the way (lies_across), the way round is along its axis to its nearer end, not
    over it (which the cone blocks while the vehicle is below the axis) nor under it (no room above the
    ground, or boxed in by the ground's rows; measured in the imperfect-world campaign: wind and mass errors
    left the vehicle stalled under such cylinders): the unit axis, signed towards the vehicle's side of the
    middle (or to its right in the middle)."""
    n = obstacle[COL_AXIS:COL_AXIS + 3]
    axial = dot3(q - obstacle[COL_CENTER:COL_CENTER + 3] - t * obstacle[COL_VELOCITY:COL_VELOCITY + 3], n)
    sign = np.sign(axial)
    if abs(axial) < TIE_BREAK_END_MIDDLE_M:
        sign = 1.0 if dot3(n, right_of(p_rel)) >= 0.0 else -1.0
    return sign * n


@njit(cache=True)
def off_the_ground(direction, p_rel):
    """The bias without its downward part, renormalised; straight up if nothing horizontal is left (the way
    round an obstacle low over the ground is over it)."""
    d = direction.copy()
    d[2] = 0.0
    n = norm3(d)
    if n < 0.1:
        d[:] = 0.0
        d[2] = 1.0
        return d
    return d / n


@njit(cache=True, inline="always")
def mark_outcome(G, b, w, w_nom, inside, status, tie, active_out, flags_out):
    """Flags of the call, and per obstacle whether its row (or its robust row) is active at the command."""
    geometric = inside.shape[0]
    for i in range(active_out.shape[0]):
        active_out[i] = False
        for k in range(i, G.shape[0], geometric):  # its row in every block (rows.row_count)
            active_out[i] = active_out[i] or row_dot(G, k, w) >= b[k] - ACTIVE_TOL
    changed = False
    for j in range(w.shape[0]):
        changed = changed or abs(w[j] - w_nom[j]) > CHANGED_TOL
    flags_out[FLAG_CHANGED] = 1.0 if changed else 0.0
    flags_out[FLAG_INFEASIBLE] = 1.0 if status != STATUS_SOLVED else 0.0  # relaxed, or the solver stopped
    flags_out[FLAG_TIE_BREAK] = 1.0 if tie else 0.0
    flags_out[FLAG_INSIDE] = 1.0 if np.any(inside) else 0.0


@njit(cache=True, inline="always")
def drop_unknown(known, G, b, h, inside):
    """Obstacles the vehicle has not detected yet (``known[i]`` False) constrain nothing: zero rows with
    b = +inf (the QP skips them; the obstacle's robust row too), h NaN (not evaluated), not inside."""
    geometric = h.shape[0]
    for i in range(known.shape[0]):
        if not known[i]:
            h[i] = np.nan
            inside[i] = False
            for k in range(i, G.shape[0], geometric):  # its row in every block (rows.row_count)
                G[k] = 0.0
                b[k] = np.inf


@njit(cache=True)
def velocity_problem(x, t, a_d, obstacles, known, fp, kv_over_m):
    """The velocity-level QP: rows (G u <= b), barrier values, inside flags, and the speed box."""
    G, b, h, inside = velocity_rows(x, t, a_d, obstacles, fp, kv_over_m)
    drop_unknown(known, G, b, h, inside)
    lo, hi = np.empty(3), np.empty(3)
    speed_box(x, a_d, fp, kv_over_m, lo, hi)
    return G, b, h, inside, lo, hi


@njit(cache=True, inline="always")
def speed_box(x, a_d, fp, kv_over_m, lo, hi):
    """lo, hi (3,) = the command's box: +-v_max, narrowed by tilt_box with the robust settings (which keep the
    commanded tilt within TILT_LIMIT_DEG)."""
    for i in range(3):
        lo[i], hi[i] = -fp.v_max_m_s, fp.v_max_m_s
    if fp.normalized_cone:
        tilt_box(x[3:6], a_d, kv_over_m, lo, hi)


@njit(cache=True)
def rotor_problem(x, t, obstacles, known, fp, veh):
    """The rotor-level QP on q = p + l R e3 (whose safe radius grows by l), with the thrust box."""
    G, b, h, inside = rotor_rows(x, t, obstacles, fp, veh)
    drop_unknown(known, G, b, h, inside)
    if fp.normalized_cone:  # the robust settings: and the tilt row, last (tilt.tilt_row_into)
        n = G.shape[0]
        G, b = np.vstack((G, np.zeros((1, 4)))), np.append(b, 0.0)
        tilt_row_into(x, veh, G, b, n)
    lo, hi = thrust_box(veh)
    return G, b, h, inside, lo, hi


@njit(cache=True)
def velocity_filter(x, t, v_nom, a_d, obstacles, known, fp, kv_over_m, h_out, active_out, flags_out):
    """Safe commanded velocity for a nominal one; writes h, active rows and flags in place.

    ``known`` (m,) bool: the obstacles the filter knows of (see drop_unknown). Returns (u, slack).
    """
    return velocity_filter_into(x, t, v_nom, a_d, obstacles, known, fp, kv_over_m, h_out, active_out, flags_out,
                                velocity_work(obstacles.shape[0], fp))


@njit(cache=True, inline="always")
def velocity_filter_into(x, t, v_nom, a_d, obstacles, known, fp, kv_over_m, h_out, active_out, flags_out, work):
    """velocity_filter on the flight's VelocityWork ``work``; returns (u, slack) with u = work.u (the next call
    overwrites it). Allocates nothing unless the tie-break biases the nominal."""
    observe(fp, t, x[3:6])
    geometric, blocks = row_count(obstacles.shape[0], fp)  # this tick's (a live bound may add blocks)
    G, b = work.G[:geometric * blocks], work.b[:geometric * blocks]
    h, inside, lo, hi, u = work.h, work.inside, work.lo, work.hi, work.u
    velocity_rows_into(x, t, a_d, obstacles, fp, kv_over_m, G, b, h, inside)
    drop_unknown(known, G, b, h, inside)
    speed_box(x, a_d, fp, kv_over_m, lo, hi)  # this tick's (the tilt box moves with the velocity)
    for i in range(h_out.shape[0]):  # not h_out[:] = ...: numba's slice assignment allocates a copy
        h_out[i] = h[i]
    target, tie = v_nom, False
    for attempt in range(2):  # the nominal, then a biased nominal on a tie-break; one call site of the inlined QP
        status, slack = solve_projection_qp_into(target, G, b, lo, hi, fp.slack_weight, u, work.qp)
        if attempt == 1:
            break
        target, tie = tie_break_nominal(x, t, v_nom, G, u, b, obstacles, fp)
        if not tie:
            break
    mark_outcome(G, b, u, v_nom, inside, status, tie, active_out, flags_out)
    remember_command(fp, x[3:6], u, a_d, kv_over_m)
    return u, slack


@njit(cache=True)
def rotor_filter(x, t, thrusts_nom, obstacles, known, fp, veh, h_out, active_out, flags_out):
    """Safe rotor thrusts (N) for nominal ones; the offset point's radius grows by l.

    ``known`` as for velocity_filter. Returns (thrusts, slack).
    """
    return rotor_filter_into(x, t, thrusts_nom, obstacles, known, fp, veh, h_out, active_out, flags_out,
                             rotor_work(obstacles.shape[0], fp, veh))


@njit(cache=True)
def rotor_filter_into(x, t, thrusts_nom, obstacles, known, fp, veh, h_out, active_out, flags_out, work):
    """rotor_filter on the flight's RotorWork ``work``; returns (f, slack) with f = work.f (the next call
    overwrites it). Allocates nothing. With the robust settings the QP has one more row, the tilt barrier's."""
    geometric, blocks = row_count(obstacles.shape[0], fp)
    n = geometric * blocks
    G, b = work.G[:n], work.b[:n]
    h, inside, f = work.h, work.inside, work.f
    rotor_rows_into(x, t, obstacles, fp, veh, G, b, h, inside, work.Gq, work.H, work.RJ)
    drop_unknown(known, G, b, h, inside)
    for i in range(h_out.shape[0]):
        h_out[i] = h[i]
    rows = n
    if fp.normalized_cone:  # the robust settings: and the tilt row, last (tilt.tilt_row_into)
        tilt_row_into(x, veh, work.G, work.b, n)
        rows = n + 1
    status, slack = solve_projection_qp_into(thrusts_nom, work.G[:rows], work.b[:rows], work.lo, work.hi,
                                             fp.slack_weight, f, work.qp)
    mark_outcome(G, b, f, thrusts_nom, inside, status, False, active_out, flags_out)
    return f, slack

