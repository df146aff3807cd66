"""The flight metrics accumulated inside the compiled loop, one tick at a time, with no per-tick log.

``accumulate(st, k, log, row)`` is called by the loop after tick k's command is logged into buffer row
``row`` (the one-row buffers of a metrics-only flight); ``finish(st)`` closes the flight. Together they
keep, in memory that does not grow with the flight, everything ``metrics.flight_metrics`` reads from a log:
sums in numpy's pairwise order (stream_sums.py), extremes, counts, the clearances of stream_geometry.py,
the previous tick's barriers for the barrier-violation metrics (safety/violation.py), the filter-time
histogram, and the rotor-disc clearance's candidates.

The rotor-disc clearance (safety/rotor_clearance.py) keeps every value the log version keeps that can still
lower the minimum: each tick's ground gaps (skipped while the centre's height less the rotor envelope clears
it), hub and sphere gaps, and, for cylinders and boxes, the (tick, rotor, obstacle) triples whose
supporting-plane bound is below the running minimum, with the state they need, in a buffer of
CANDIDATES rows; ``finish`` searches them best bound first, as ``min_rotor_gap`` does (a full buffer
searches its better half at once). The running minimum here only ever stands above the log version's, so
this keeps a superset of its values, and the values it keeps beyond them cannot undercut its minimum (each
is at or above its own lower bound, which is at or above that minimum): the result is the same number.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadcbf.safety.obstacles import COL_SHAPE, SPHERE
from quadcbf.safety.rotor_clearance import (
    _rotor_frame,
    disc_ground_gap,
    disc_search_gap,
    disc_sphere_gap,
    supporting_plane_bound,
)
from quadcbf.safety.rows import own_kappa
from quadcbf.safety.surface_distance import surface_distance
from quadcbf.safety.violation import barrier_values
from quadcbf.simulation.stream_geometry import point_clearance
from quadcbf.simulation.stream_sums import pairwise_add, pairwise_start

# Float accumulators (FlightStats.acc).
(A_SQ_X, A_SQ_Y, A_SQ_Z, A_MAX_SPEED, A_MIN_R22, A_MAX_EST, A_MIN_GROUND, A_MAX_DV, A_MAX_DF, A_WORST,
 A_ROTOR, A_CYCLES, A_CYCLES_MAX) = range(13)
N_ACC = 13
# Integer counters (FlightStats.cnt).
(C_CHANGED, C_INFEASIBLE, C_TIE, C_INSIDE, C_CONTACT, C_VIOL_N, C_VIOL_NEG, C_CANDIDATES, C_BAD_REF,
 C_BAD_CLEARANCE, C_TICK) = range(11)
N_CNT = 11
# Per-obstacle rows (FlightStats.per_obstacle).
P_MIN_CLEAR, P_MIN_CENTER, P_PREV_B, P_PREV_G, P_PREV_ACTIVE, P_B, P_G, P_WANTED = range(8)
N_PER = 8
# Pairwise sums (FlightStats.sums_*).
S_ERR, S_EST = 0, 1
N_SUMS = 2
CANDIDATES = 512
"""Rotor-disc search candidates a flight keeps (16 floats each)."""
GROUND_BOUND_MARGIN_M = 1e-6
"""How far the ground bound of _rotor_discs must clear the running minimum to skip the rotors' ground gaps."""
HIST_BINS = 64 * 64
"""Filter-time histogram: 64 sub-bins per power of two of the cycle count (1.6 % wide)."""


class FlightStats(NamedTuple):
    """What the in-loop metrics need (fixed) and hold (accumulated); streamed_metrics.flight_stats builds it."""

    enabled: bool  # False: the flight keeps its full log and this record is not touched
    n_ticks: int
    control_hz: float  # t_k = k / control_hz, the log's time_s
    vehicle_radius_m: float
    has_ground: bool
    ground_z_m: float
    geometry: np.ndarray  # (m, GEO_WIDTH) the true obstacles (stream_geometry.metric_rows)
    packed: np.ndarray  # (m, PACKED_WIDTH) the true obstacles, packed (rotor discs)
    rotor_positions: np.ndarray  # (4, 3) body FLU (m)
    rotor_radius_m: float
    envelope_m: float
    outer: int  # golden-section steps (rotor_clearance.search_steps)
    inner: int
    violation: bool  # a built-in filter flew: the barrier-violation metrics are kept
    rotor_level: bool
    violation_fp: object  # FilterParams as metrics.barrier_violations rebuilds them
    violation_vehicle: object  # VehicleArrays the same
    believed: np.ndarray  # (m, PACKED_WIDTH) the obstacles as the filter knew them
    acc: np.ndarray  # (N_ACC,)
    cnt: np.ndarray  # (N_CNT,) int64
    per_obstacle: np.ndarray  # (N_PER, m)
    sums_int: np.ndarray  # pairwise sum states (stream_sums.new_sums)
    sums_float: np.ndarray
    hist: np.ndarray  # (HIST_BINS,) int64
    candidates: np.ndarray  # (CANDIDATES, 16)
    frame: np.ndarray  # (1, 22) scratch: a candidate's state


@njit(cache=True)
def stats_start(st):
    """Reset the accumulators for a flight of st.n_ticks ticks."""
    st.acc[:] = 0.0
    st.acc[A_MIN_R22] = np.inf
    st.acc[A_MIN_GROUND] = np.inf
    st.acc[A_ROTOR] = np.inf
    st.cnt[:] = 0
    st.cnt[C_CONTACT] = -1
    st.cnt[C_BAD_REF] = -1
    st.per_obstacle[P_MIN_CLEAR] = np.inf
    st.per_obstacle[P_MIN_CENTER] = np.inf
    st.per_obstacle[P_PREV_ACTIVE] = 0.0
    st.hist[:] = 0
    for s in range(N_SUMS):
        pairwise_start(st.sums_int, st.sums_float, s, st.n_ticks)


@njit(cache=True, inline="always")
def _hist_bin(c):
    """Histogram bin of a cycle count: exact below 64, else 64 sub-bins per octave."""
    if c < 64:
        return max(c, 0)
    e = 0
    v = c
    while v > 1:
        v >>= 1
        e += 1
    return min((e - 5) * 64 + ((c >> (e - 6)) & 63), HIST_BINS - 1)


@njit(cache=True, inline="always")
def _tracking(st, x, x_hat, ref):
    """Tracking error, speed, tilt and estimate error of one tick (metrics._metrics' first block)."""
    e0, e1, e2 = x[0] - ref[0], x[1] - ref[1], x[2] - ref[2]
    st.acc[A_SQ_X] += e0 * e0
    st.acc[A_SQ_Y] += e1 * e1
    st.acc[A_SQ_Z] += e2 * e2
    pairwise_add(st.sums_int, st.sums_float, S_ERR, np.sqrt((e0 * e0 + e1 * e1) + e2 * e2))
    st.acc[A_MAX_SPEED] = max(st.acc[A_MAX_SPEED], np.sqrt((x[3] * x[3] + x[4] * x[4]) + x[5] * x[5]))
    st.acc[A_MIN_R22] = min(st.acc[A_MIN_R22], x[14])
    d0, d1, d2 = x_hat[0] - x[0], x_hat[1] - x[1], x_hat[2] - x[2]
    est = np.sqrt((d0 * d0 + d1 * d1) + d2 * d2)
    pairwise_add(st.sums_int, st.sums_float, S_EST, est * est)
    st.acc[A_MAX_EST] = max(st.acc[A_MAX_EST], est)


@njit(cache=True, inline="always")
def _clearances(st, k, x, t):
    """Clearance to every obstacle and the ground; the first tick of contact."""
    contact = False
    per = st.per_obstacle
    for j in range(st.geometry.shape[0]):
        clearance, center = point_clearance(x[0], x[1], x[2], t, st.geometry[j], st.vehicle_radius_m)
        if not np.isfinite(clearance):
            st.cnt[C_BAD_CLEARANCE] += 1
        per[P_MIN_CLEAR, j] = min(per[P_MIN_CLEAR, j], clearance)
        per[P_MIN_CENTER, j] = min(per[P_MIN_CENTER, j], center)
        contact = contact or clearance < 0.0
    if st.has_ground:
        ground = (x[2] - st.ground_z_m) - st.vehicle_radius_m
        st.acc[A_MIN_GROUND] = min(st.acc[A_MIN_GROUND], ground)
        contact = contact or ground < 0.0
    if contact and st.cnt[C_CONTACT] < 0:
        st.cnt[C_CONTACT] = k


@njit(cache=True, inline="always")
def _commands(st, cmd, flags, cycles, filtered):
    """Flags, the filter's corrections (metrics.corrections) and its time."""
    st.cnt[C_CHANGED] += int(flags[0])
    st.cnt[C_INFEASIBLE] += int(flags[1])
    st.cnt[C_TIE] += int(flags[2])
    st.cnt[C_INSIDE] += int(flags[3])
    v0, v1, v2 = cmd[15] - cmd[12], cmd[16] - cmd[13], cmd[17] - cmd[14]
    st.acc[A_MAX_DV] = max(st.acc[A_MAX_DV], np.sqrt((v0 * v0 + v1 * v1) + v2 * v2))
    f0, f1, f2, f3 = cmd[4] - cmd[19], cmd[5] - cmd[20], cmd[6] - cmd[21], cmd[7] - cmd[22]
    st.acc[A_MAX_DF] = max(st.acc[A_MAX_DF], np.sqrt(((f0 * f0 + f1 * f1) + f2 * f2) + f3 * f3))
    if filtered:
        st.acc[A_CYCLES] += cycles
        st.acc[A_CYCLES_MAX] = max(st.acc[A_CYCLES_MAX], cycles)
        st.hist[_hist_bin(cycles)] += 1


@njit(cache=True, inline="always")
def _violations(st, k, x_hat, t, active):
    """The flown h' + kappa h on the ticks whose row was active (safety/violation.py, one tick behind)."""
    per = st.per_obstacle
    m = st.believed.shape[0]
    for i in range(m):  # a row's values matter on its active ticks and the tick after each (the difference)
        per[P_WANTED, i] = 1.0 if active[i] or per[P_PREV_ACTIVE, i] != 0.0 else 0.0
    barrier_values(x_hat, t, st.believed, st.violation_fp, st.violation_vehicle, st.rotor_level, per[P_WANTED],
                   per[P_B], per[P_G])
    if k > 0:
        dt = t - (k - 1) / st.control_hz
        kappa = own_kappa(st.violation_fp)
        for i in range(m):
            if per[P_PREV_ACTIVE, i] != 0.0:
                flown = ((per[P_B, i] - per[P_PREV_B, i]) / dt + kappa * per[P_PREV_B, i]) / max(per[P_PREV_G, i],
                                                                                                  1e-12)
                if np.isfinite(flown):
                    st.cnt[C_VIOL_N] += 1
                    if flown < 0.0:
                        st.cnt[C_VIOL_NEG] += 1
                    st.acc[A_WORST] = min(st.acc[A_WORST], flown)
    for i in range(m):
        per[P_PREV_B, i] = per[P_B, i]
        per[P_PREV_G, i] = per[P_G, i]
        per[P_PREV_ACTIVE, i] = 1.0 if active[i] else 0.0


@njit(cache=True)
def _compact(st):
    """Drop the candidates whose bound no longer beats the running minimum (they never will: it only falls)."""
    cand, best, kept = st.candidates, st.acc[A_ROTOR], 0
    for c in range(st.cnt[C_CANDIDATES]):
        if cand[c, 0] < best:
            if kept != c:
                cand[kept] = cand[c]
            kept += 1
    st.cnt[C_CANDIDATES] = kept


@njit(cache=True)
def _search(st, count):
    """Search the ``count`` candidates of lowest bound, lowest first, while one can still lower the minimum;
    then drop what can no longer matter. A triple searched before the log version would search it (or that it
    would not search at all) gives a value at or above that version's minimum, so the result is unchanged."""
    n = st.cnt[C_CANDIDATES]
    order = np.argsort(st.candidates[:n, 0])
    frame = st.frame
    for c in order[:count]:
        row = st.candidates[c]
        if row[0] >= st.acc[A_ROTOR]:
            break
        frame[0, 0:3] = row[4:7]
        frame[0, 6:15] = row[7:16]
        i, j = int(row[2]), int(row[3])
        q, a, b = _rotor_frame(frame, 0, st.rotor_positions, i)
        gap = disc_search_gap(q, a, b, st.rotor_radius_m, st.packed[j], row[1] / st.control_hz, st.outer, st.inner)
        st.acc[A_ROTOR] = min(st.acc[A_ROTOR], gap)
        row[0] = np.inf  # searched: dropped by the compaction
    _compact(st)


@njit(cache=True)
def _keep_candidate(st, bound, k, i, j, state, row):
    """Keep a triple to search later; a full buffer first drops what can no longer matter, then searches its
    better half (so nothing is ever dropped that could lower the minimum)."""
    cand = st.candidates
    if st.cnt[C_CANDIDATES] == cand.shape[0]:
        _compact(st)
        if st.cnt[C_CANDIDATES] == cand.shape[0]:
            _search(st, max(1, cand.shape[0] // 2))
    if bound >= st.acc[A_ROTOR]:
        return
    n = st.cnt[C_CANDIDATES]
    cand[n, 0], cand[n, 1], cand[n, 2], cand[n, 3] = bound, k, i, j
    cand[n, 4:7] = state[row, 0:3]
    cand[n, 7:16] = state[row, 6:15]
    st.cnt[C_CANDIDATES] = n + 1


@njit(cache=True, inline="always")
def _rotor_discs(st, k, state, row, t):
    """One tick of rotor_clearance.min_rotor_gap, streamed (module docstring)."""
    rotors, radius = st.rotor_positions.shape[0], st.rotor_radius_m
    x = state[row]
    # No disc point is lower than the centre less the envelope: while that bound clears the running minimum
    # (by more than any rounding), no rotor's ground gap can lower it, and the four are not computed.
    if st.has_ground and (x[2] - st.ground_z_m) - st.envelope_m < st.acc[A_ROTOR] + GROUND_BOUND_MARGIN_M:
        for i in range(rotors):
            q, a, b = _rotor_frame(state, row, st.rotor_positions, i)
            st.acc[A_ROTOR] = min(st.acc[A_ROTOR], disc_ground_gap(q[2], a[2], b[2], radius, st.ground_z_m))
    for j in range(st.packed.shape[0]):
        ob = st.packed[j]
        if surface_distance(x[0], x[1], x[2], ob, t) - st.envelope_m >= st.acc[A_ROTOR]:
            continue
        for i in range(rotors):
            q, a, b = _rotor_frame(state, row, st.rotor_positions, i)
            hub = surface_distance(q[0], q[1], q[2], ob, t)
            best = st.acc[A_ROTOR]
            if radius > 0.0 and ob[COL_SHAPE] == SPHERE:
                hub = disc_sphere_gap(q, a, b, radius, ob, t)
            elif radius > 0.0 and hub - radius < best:
                bound = supporting_plane_bound(q, a, b, radius, ob, t, hub)
                if bound < min(best, hub):
                    _keep_candidate(st, bound, k, i, j, state, row)
            st.acc[A_ROTOR] = min(st.acc[A_ROTOR], hub)


@njit(cache=True, inline="always")
def accumulate(st, k, log, row, filtered):
    """Fold tick k (its state, estimate, reference, command and filter outcome in buffer row ``row``) into st."""
    x, x_hat, ref = log.state[row], log.estimate[row], log.reference[row]
    t = k / st.control_hz
    if st.cnt[C_BAD_REF] < 0 and not (np.isfinite(ref[0]) and np.isfinite(ref[1]) and np.isfinite(ref[2])):
        st.cnt[C_BAD_REF] = k
    _tracking(st, x, x_hat, ref)
    _clearances(st, k, x, t)
    _commands(st, log.command[row], log.flags[row], log.cycles[row], filtered)
    if st.violation:
        _violations(st, k, x_hat, t, log.active[row])
    _rotor_discs(st, k, log.state, row, t)


@njit(cache=True)
def finish(st):
    """Search the remaining rotor-disc candidates, best bound first, while one can still lower the minimum."""
    _search(st, st.cnt[C_CANDIDATES])
