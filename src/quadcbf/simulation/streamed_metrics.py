"""A flight's metrics without its log: the FlightStats record the compiled loop fills (flight_stats.py) and
the metrics dict made from it, the same dict ``metrics.flight_metrics`` makes from the full log.

Every metric but the timing ones is the same number to the last bit (tests/test_streamed_metrics.py
compares all keys on the shipped scenarios and campaign flights). The filter-time statistics come from a
histogram of the per-call cycle counts (64 bins per octave): ``mean`` and ``max`` exact, ``p50`` and ``p99``
to the bin (1.6 %); they are measurements, not results, and differ from run to run anyway.
"""

from __future__ import annotations

import numpy as np

from quadcbf.math3d import tilt_angle
from quadcbf.safety.obstacles import COL_RADIUS, PACKED_WIDTH, Obstacle, pack
from quadcbf.safety.rotor_clearance import envelope_radius, search_steps
from quadcbf.simulation import flight_stats as fs
from quadcbf.simulation.flight_stats import FlightStats
from quadcbf.simulation.metrics import (
    MetricsError,
    _lookup,
    filter_level,
    non_finite_metric,
    timing,
    violation_settings,
)
from quadcbf.simulation.stream_geometry import GEO_WIDTH, packed_metric_rows
from quadcbf.simulation.stream_sums import new_sums, pairwise_total
from quadcbf.simulation.tick import FlightInputs


def _empty(width: int) -> np.ndarray:
    return np.zeros((0, width))


def log_mode_stats(inputs: FlightInputs, n_ticks: int) -> FlightStats:
    """The record a flight with a full log passes (disabled; only n_ticks is read)."""
    ints, floats = new_sums(fs.N_SUMS)
    return FlightStats(False, int(n_ticks), 1.0, 0.0, False, 0.0, _empty(GEO_WIDTH), _empty(PACKED_WIDTH),
                       np.zeros((4, 3)), 0.0, 0.0, 0, 0, False, False, inputs.filter, inputs.vehicle,
                       inputs.obstacles, np.zeros(fs.N_ACC), np.zeros(fs.N_CNT, dtype=np.int64),
                       np.zeros((fs.N_PER, 0)), ints, floats, np.zeros(1, dtype=np.int64), np.zeros((1, 16)),
                       np.zeros((1, 22)))


def flight_stats(inputs: FlightInputs, obstacles: tuple[Obstacle, ...], meta: dict, n_ticks: int) -> FlightStats:
    """The enabled record of a metrics-only flight: the settings ``flight_metrics`` would read from its log's
    meta and arrays (the true obstacles ``obstacles``, the filter's in ``inputs``)."""
    packed = pack(obstacles)
    geometry = packed_metric_rows(packed) if len(packed) else _empty(GEO_WIDTH)
    positions = np.ascontiguousarray(np.asarray(meta["rotor_positions_m"], dtype=float).reshape(-1, 3))
    radius = float(meta["rotor_radius_m"])
    outer, inner = search_steps(radius)
    ground = meta.get("ground_z_m")
    setting = violation_settings(meta, meta["filter_level"])
    fp, veh = setting if setting is not None else (inputs.filter, inputs.vehicle)
    ints, floats = new_sums(fs.N_SUMS)
    return FlightStats(True, int(n_ticks), float(meta["control_hz"]), float(meta["vehicle_radius_m"]),
                       ground is not None, 0.0 if ground is None else float(ground), geometry,
                       packed.reshape(-1, PACKED_WIDTH), positions, radius, envelope_radius(positions, radius),
                       outer, inner, setting is not None, meta["filter_level"] == "rotor", fp, veh,
                       inputs.obstacles, np.zeros(fs.N_ACC), np.zeros(fs.N_CNT, dtype=np.int64),
                       np.zeros((fs.N_PER, len(packed))), ints, floats, np.zeros(fs.HIST_BINS, dtype=np.int64),
                       np.zeros((fs.CANDIDATES, 16)), np.zeros((1, 22)))


def _bin_value(b: int) -> float:
    """The middle of histogram bin b, in cycles (flight_stats._hist_bin)."""
    if b < 64:
        return float(b)
    e, sub = b // 64 + 5, b % 64
    width = 2.0 ** (e - 6)
    return (64 + sub) * width + 0.5 * width


def _percentile(hist: np.ndarray, q: float) -> float:
    """np.percentile's linear rule on the binned counts (each count at its bin's middle)."""
    n = int(hist.sum())
    rank = q / 100.0 * (n - 1)
    lo, hi = int(np.floor(rank)), int(np.ceil(rank))
    cum = np.cumsum(hist)
    v_lo = _bin_value(int(np.searchsorted(cum, lo + 1)))
    v_hi = _bin_value(int(np.searchsorted(cum, hi + 1)))
    return v_lo + (rank - lo) * (v_hi - v_lo)


def _filter_time(st: FlightStats, n: int, counter_rate: float) -> dict:
    scale = 1e6 / counter_rate
    return {"mean": float(st.acc[fs.A_CYCLES] / n * scale), "p50": float(_percentile(st.hist, 50) * scale),
            "p99": float(_percentile(st.hist, 99) * scale), "max": float(st.acc[fs.A_CYCLES_MAX] * scale)}


def stats_metrics(st: FlightStats, last_state: np.ndarray, last_reference: np.ndarray, meta: dict,
                  counter_rate: float) -> dict:
    """flight_metrics' dict from the accumulated record (``last_*``: the final tick's rows, (1, width))."""
    bad = int(st.cnt[fs.C_BAD_REF])
    if bad >= 0:
        raise MetricsError(f"flight log of {meta.get('scenario', '?')!r} has non-finite values from t = "
                           f"{bad / st.control_hz:.3f} s (tick {bad}); a diverged flight has no metrics")
    with np.errstate(over="ignore", invalid="ignore"):
        metrics = _metrics(st, last_state, last_reference, meta, counter_rate)
    name = non_finite_metric(metrics)
    if name:
        raise MetricsError(f"flight log of {meta['scenario']!r}: the metric {name} is not finite "
                           f"({_lookup(metrics, name)}); the inputs let a number overflow")
    return metrics


def _metrics(st: FlightStats, last_state: np.ndarray, last_reference: np.ndarray, meta: dict,
             counter_rate: float) -> dict:
    n, acc, cnt, per = st.n_ticks, st.acc, st.cnt, st.per_obstacle
    err_last = last_state[:, 0:3] - last_reference[:, 0:3]
    goal = meta.get("goal_m")
    rotation = np.eye(3)[None].copy()
    rotation[0, 2, 2] = acc[fs.A_MIN_R22]  # arccos falls as R22 rises: the largest tilt is at the smallest R22
    metrics: dict = {
        "scenario": meta["scenario"],
        "filter": meta["filter"],
        "solver": meta.get("solver"),
        "duration_s": float(meta["duration_s"]),
        "rmse_m": [float(v) for v in np.sqrt(acc[fs.A_SQ_X:fs.A_SQ_Z + 1] / n)],
        "mae_m": float(pairwise_total(st.sums_float, fs.S_ERR) / n),
        "final_position_error_m": float(np.linalg.norm(err_last, axis=1)[0]),
        "final_goal_distance_m": float(np.linalg.norm(last_state[0, 0:3] - goal)) if goal is not None else None,
        "max_tilt_deg": float(np.degrees(np.max(tilt_angle(rotation)))),
        "max_speed_m_s": float(acc[fs.A_MAX_SPEED]),
        "position_estimate_rmse_m": float(np.sqrt(pairwise_total(st.sums_float, fs.S_EST) / n)),
        "max_estimate_error_m": float(acc[fs.A_MAX_EST]),
    }
    if cnt[fs.C_BAD_CLEARANCE]:
        raise MetricsError(f"flight log of {meta['scenario']!r} gives non-finite clearances")
    collision_with: list = []
    m = per.shape[1]
    if m:
        lowest = per[fs.P_MIN_CLEAR]
        j = int(np.argmin(lowest))
        obstacle_radius = float(st.packed[j, COL_RADIUS])  # unpack(st.packed)[j].radius_m, for every shape
        collision_with = [int(i) for i in np.flatnonzero(lowest < 0.0)]
        metrics.update({
            "min_center_distance_m": float(per[fs.P_MIN_CENTER, j]),
            "safe_radius_m": float(obstacle_radius + meta["vehicle_radius_m"]),
            "closest_obstacle": j,
            "min_clearance_m": float(lowest.min()),
        })
    else:
        metrics.update({"min_center_distance_m": None, "safe_radius_m": None, "closest_obstacle": None,
                        "min_clearance_m": None})
    if st.has_ground and acc[fs.A_MIN_GROUND] < 0.0:
        collision_with.append("ground")
    contact = int(cnt[fs.C_CONTACT])
    gap = float(acc[fs.A_ROTOR])
    metrics.update({
        "min_ground_clearance_m": float(acc[fs.A_MIN_GROUND]) if st.has_ground else None,
        "collision": contact >= 0,
        "collision_with": collision_with,
        "first_collision_time_s": float(np.float64(contact) / st.control_hz) if contact >= 0 else None,
        "min_rotor_clearance_m": gap if np.isfinite(gap) else None,
        "rotor_collision": gap < 0.0 if np.isfinite(gap) else False,
    })
    level = filter_level(meta)
    filtered = level is not None
    metrics.update({
        "filter_level": level,
        "filter_time_us": _filter_time(st, n, counter_rate) if filtered else None,
        "filter_active_fraction": float(np.float64(cnt[fs.C_CHANGED]) / n) if filtered else 0.0,
        "infeasible_steps": int(cnt[fs.C_INFEASIBLE]),
        "tie_break_steps": int(cnt[fs.C_TIE]),
        "inside_safe_radius_steps": int(cnt[fs.C_INSIDE]),
        **_violations(st, n),
        **_corrections(st, level),
        **timing(meta),
    })
    return metrics


def _violations(st: FlightStats, n: int) -> dict:
    total = int(st.cnt[fs.C_VIOL_N])
    if not st.violation or st.believed.shape[0] == 0 or n < 2 or total == 0:
        return {"barrier_violation_fraction": None, "worst_barrier_violation_m_s2": None}
    return {"barrier_violation_fraction": float(np.float64(st.cnt[fs.C_VIOL_NEG]) / total),
            "worst_barrier_violation_m_s2": float(min(st.acc[fs.A_WORST], 0.0))}


def _corrections(st: FlightStats, level: str | None) -> dict:
    if level == "rotor":
        return {"max_velocity_correction_m_s": None, "max_thrust_correction_n": float(st.acc[fs.A_MAX_DF])}
    if level == "velocity":
        return {"max_velocity_correction_m_s": float(st.acc[fs.A_MAX_DV]), "max_thrust_correction_n": None}
    return {"max_velocity_correction_m_s": 0.0, "max_thrust_correction_n": 0.0}
