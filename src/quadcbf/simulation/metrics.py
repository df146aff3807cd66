"""Metrics of one flight, computed from its log only. The key names are a contract (README, issue 2).

Distances, for the obstacle whose clearance came lowest:

- ``min_clearance_m``: the smallest gap between the vehicle's bounding sphere and the obstacle's surface;
  negative means contact, and ``collision`` is exactly ``min_clearance_m < 0``.
- ``min_center_distance_m`` against ``safe_radius_m`` (obstacle radius + vehicle radius), the seed's
  Table V: the distance to a sphere's centre, or beside a cylinder to its axis. Beyond a finite
  cylinder's end face the axis distance says nothing about contact (0.5 m above the top it can be 0),
  so there it is ``safe_radius_m + clearance``. A box is its own centre set with radius 0: its centre
  distance is the distance to the box itself and its safe radius the vehicle's. Either way
  ``min_center_distance_m < safe_radius_m`` exactly when there is a collision, for every shape.

The ground (``[world] ground``, on by default) is a surface too: ``min_ground_clearance_m`` is the gap
between the bounding sphere and the plane, and ``collision`` covers obstacles and ground alike, with
``collision_with`` saying which (obstacle indices and/or "ground"). ``min_clearance_m`` stays the
obstacles'. Metrics use the true state; the estimate's error has its own metrics.

The rotors: ``min_rotor_clearance_m`` is the smallest signed gap over the flight between the four flat rotor discs
(true attitude, the airframe's rotor centres and blade radius, both in the log's meta) and every obstacle and the
ground, and ``rotor_collision`` whether it is negative (safety/rotor_clearance.py says what is measured and how).

A log with non-finite states (a diverged flight) has no honest metrics: ``flight_metrics`` raises
MetricsError (a ValueError) instead of returning NaN, and a NaN can never read as "no collision"; so
does a log whose metrics overflow (every number it returns is finite, so metrics.json can always be
written).
"""

from __future__ import annotations

import math

import numpy as np

from quadcbf.errors import RunError
from quadcbf.math3d import tilt_angle
from quadcbf.safety.geometry import center_distance_m, surface_distance_m
from quadcbf.safety.kernel import FLAG_CHANGED, FLAG_INFEASIBLE, FLAG_INSIDE, FLAG_TIE_BREAK
from quadcbf.safety.obstacles import PACKED_WIDTH, Obstacle, pack, unpack
from quadcbf.safety.rotor_clearance import rotor_clearance
from quadcbf.simulation.log import FlightLog


def beyond_end_face(points_m: np.ndarray, obstacle: Obstacle, times_s: np.ndarray) -> np.ndarray:
    """Per point: is it past a finite cylinder's end planes (where the axis distance is not the gap)?"""
    if obstacle.shape != "cylinder" or not np.isfinite(obstacle.height_m):
        return np.zeros(len(points_m), dtype=bool)
    axial = (points_m - obstacle.center_at(times_s)) @ obstacle.axis
    return np.abs(axial) > 0.5 * obstacle.height_m


def clearance_table(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """(clearance (n, m) between the vehicle's bounding sphere and each surface, centre distance (n, m)).

    The centre distance is the Table V measure of the module docstring: centre or axis distance, and
    safe radius + clearance beyond a finite cylinder's end face.
    """
    obstacles = unpack(log.obstacles) if len(log.obstacles) else []
    n = len(log.time_s)
    radius = log.meta["vehicle_radius_m"]
    clearance = np.empty((n, len(obstacles)))
    center = np.empty((n, len(obstacles)))
    for j, ob in enumerate(obstacles):
        clearance[:, j] = surface_distance_m(log.position, ob, log.time_s) - radius
        center[:, j] = center_distance_m(log.position, ob, log.time_s)
        beyond = beyond_end_face(log.position, ob, log.time_s)
        center[beyond, j] = ob.radius_m + radius + clearance[beyond, j]
    return clearance, center


def ground_clearance(log: FlightLog) -> np.ndarray | None:
    """Per tick, the gap between the vehicle's bounding sphere and the ground plane (None without ground)."""
    ground_z = log.meta.get("ground_z_m")
    if ground_z is None:
        return None
    return log.position[:, 2] - ground_z - log.meta["vehicle_radius_m"]


def rotor_disc_clearance(log: FlightLog) -> tuple[float | None, bool | None]:
    """(min_rotor_clearance_m, rotor_collision): (None, False) with nothing to touch (no obstacle, no ground),
    (None, None) for a log that does not record the rotor geometry (saved before it was logged)."""
    positions, radius = log.meta.get("rotor_positions_m"), log.meta.get("rotor_radius_m")
    if positions is None or radius is None:
        return None, None
    obstacles = log.obstacles if log.obstacles.shape[-1] == PACKED_WIDTH else pack(unpack(log.obstacles))
    gap = rotor_clearance(log.state, log.time_s, obstacles, np.asarray(positions, dtype=float), float(radius),
                          log.meta.get("ground_z_m"))[0]
    if not np.isfinite(gap):
        return None, False
    return gap, gap < 0.0


def filter_level(meta: dict) -> str | None:
    """"velocity" or "rotor" for a filtered flight, None without a filter (inferred for older logs)."""
    if "filter_level" in meta:
        return meta["filter_level"]
    name = meta["filter"]
    return None if name == "none" else "rotor" if name == "c3bf-rotor" else "velocity"


class MetricsError(RunError, ValueError):
    """A log without honest metrics: non-finite states, or metrics that overflow (exit code 1 in the CLI)."""


def _check_finite(log: FlightLog) -> None:
    bad = ~np.all(np.isfinite(log.state), axis=1) | ~np.all(np.isfinite(log.reference[:, 0:3]), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise MetricsError(f"flight log of {log.meta.get('scenario', '?')!r} has non-finite values from t = "
                           f"{log.time_s[k]:.3f} s (tick {k}); a diverged flight has no metrics")


def non_finite_metric(metrics: dict, prefix: str = "") -> str | None:
    """The dotted name of the first number in ``metrics`` that is NaN or infinite, or None."""
    for key, value in metrics.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            inner = non_finite_metric(value, f"{name}.")
            if inner:
                return inner
        elif isinstance(value, (list, tuple)):
            for i, item in enumerate(value):
                if isinstance(item, float) and not math.isfinite(item):
                    return f"{name}[{i}]"
        elif isinstance(value, float) and not math.isfinite(value):
            return name
    return None


def _lookup(metrics: dict, dotted: str):
    """The value of a dotted metric name such as ``filter_time_us.max`` or ``rmse_m[1]``."""
    value = metrics
    for part in dotted.split("."):
        name, _, index = part.partition("[")
        value = value[name]
        if index:
            value = value[int(index[:-1])]
    return value


def _stats_us(values: np.ndarray) -> dict | None:
    if values.size == 0:
        return None
    return {"mean": float(np.mean(values)), "p50": float(np.percentile(values, 50)),
            "p99": float(np.percentile(values, 99)), "max": float(np.max(values))}


def flight_metrics(log: FlightLog) -> dict:
    """The metrics of one flight (module docstring); MetricsError (a ValueError) for a log with non-finite
    values or metrics that would not be finite."""
    _check_finite(log)
    with np.errstate(over="ignore", invalid="ignore"):  # an overflow is caught below, by name, not warned
        metrics = _metrics(log)
    bad = non_finite_metric(metrics)
    if bad:
        raise MetricsError(f"flight log of {log.meta['scenario']!r}: the metric {bad} is not finite "
                           f"({_lookup(metrics, bad)}); the inputs let a number overflow")
    return metrics


def _metrics(log: FlightLog) -> dict:
    """flight_metrics' numbers, unchecked."""
    meta = log.meta
    err = log.position - log.reference[:, 0:3]
    err_norm = np.linalg.norm(err, axis=1)
    estimate_err = np.linalg.norm(log.position_estimate - log.position, axis=1)
    goal = meta.get("goal_m")
    metrics: dict = {
        "scenario": meta["scenario"],
        "filter": meta["filter"],
        "solver": meta.get("solver"),
        "duration_s": float(meta["duration_s"]),
        "rmse_m": [float(v) for v in np.sqrt(np.mean(err**2, axis=0))],
        "mae_m": float(np.mean(err_norm)),
        "final_position_error_m": float(err_norm[-1]),
        "final_goal_distance_m": float(np.linalg.norm(log.position[-1] - goal)) if goal is not None else None,
        "max_tilt_deg": float(np.degrees(np.max(tilt_angle(log.rotation)))),
        "max_speed_m_s": float(np.max(np.linalg.norm(log.velocity, axis=1))),
        "position_estimate_rmse_m": float(np.sqrt(np.mean(estimate_err**2))),
        "max_estimate_error_m": float(np.max(estimate_err)),
    }
    clearance, center = clearance_table(log)
    if not np.all(np.isfinite(clearance)):
        raise MetricsError(f"flight log of {meta['scenario']!r} gives non-finite clearances")
    ground = ground_clearance(log)
    contact = np.zeros(len(log.time_s), dtype=bool) if ground is None else ground < 0.0
    collision_with: list = []
    if clearance.shape[1]:
        j = int(np.argmin(clearance.min(axis=0)))
        obstacle_radius = unpack(log.obstacles)[j].radius_m
        contact |= clearance.min(axis=1) < 0.0
        collision_with = [int(i) for i in np.flatnonzero(clearance.min(axis=0) < 0.0)]
        metrics.update({
            "min_center_distance_m": float(center[:, j].min()),
            "safe_radius_m": float(obstacle_radius + meta["vehicle_radius_m"]),
            "closest_obstacle": j,
            "min_clearance_m": float(clearance.min()),
        })
    else:
        metrics.update({"min_center_distance_m": None, "safe_radius_m": None, "closest_obstacle": None,
                        "min_clearance_m": None})
    if ground is not None and np.any(ground < 0.0):
        collision_with.append("ground")
    hits = np.flatnonzero(contact)
    rotor_gap, rotor_hit = rotor_disc_clearance(log)
    metrics.update({
        "min_ground_clearance_m": float(ground.min()) if ground is not None else None,
        "collision": bool(hits.size),
        "collision_with": collision_with,
        "first_collision_time_s": float(log.time_s[hits[0]]) if hits.size else None,
        "min_rotor_clearance_m": rotor_gap,
        "rotor_collision": rotor_hit,
    })
    level = filter_level(meta)
    filtered = level is not None
    metrics.update({
        "filter_level": level,
        "filter_time_us": _stats_us(log.filter_time_us) if filtered else None,
        "filter_active_fraction": float(np.mean(log.flags[:, FLAG_CHANGED])) if filtered else 0.0,
        "infeasible_steps": int(np.sum(log.flags[:, FLAG_INFEASIBLE])),
        "tie_break_steps": int(np.sum(log.flags[:, FLAG_TIE_BREAK])),
        "inside_safe_radius_steps": int(np.sum(log.flags[:, FLAG_INSIDE])),
        **barrier_violations(log, level),
        **corrections(log, level),
        **timing(meta),
    })
    return metrics


def violation_settings(meta: dict, level: str | None):
    """(FilterParams, VehicleArrays) the barrier-violation metrics use for a built-in filter's flight, from the
    log's meta; None where those metrics are null (no filter, a plug-in filter, an older log without the
    filter's settings, a rotor-level flight of a vehicle that is not a preset)."""
    settings = meta.get("filter_params")
    if level is None or not settings:
        return None
    from quadcbf.safety.config import FilterParams
    from quadcbf.safety.observer import observer_state
    from quadcbf.vehicle import PRESETS, preset

    fields = {k: (bool(v) if k in ("ground", "normalized_cone") else (int(v) if k == "kind" else float(v)))
              for k, v in settings.items() if k in FilterParams._fields}
    fp = FilterParams(**fields, estimate_bounds=np.zeros(2), observer=observer_state())
    name = meta.get("vehicle")
    if level == "rotor" and name not in PRESETS:
        return None
    return fp, preset(name if name in PRESETS else "iris").arrays()  # a copy of the preset's record, made once


def barrier_violations(log: FlightLog, level: str | None) -> dict:
    """barrier_violation_fraction and worst_barrier_violation_m_s2 (safety/violation.py) of a built-in
    filter's flight; null for a plug-in filter, without a filter, and for a log without the filter's settings."""
    setting = violation_settings(log.meta, level)
    if setting is None:
        return {"barrier_violation_fraction": None, "worst_barrier_violation_m_s2": None}
    from quadcbf.safety.violation import violations

    fp, veh = setting
    fraction, worst = violations(log.estimate, log.time_s, np.ascontiguousarray(log.obstacles_believed),
                                 log.active, fp, veh, level == "rotor")
    return {"barrier_violation_fraction": fraction, "worst_barrier_violation_m_s2": worst}


def corrections(log: FlightLog, level: str | None) -> dict:
    """The largest change the filter made to the command, at the level it works on (null at the other).

    max_velocity_correction_m_s: max over ticks of |v_cmd - v_nom| (velocity-level filters; 0 without a
    filter; null for a rotor-level filter, whose v_cmd is v_nom). max_thrust_correction_n: max over ticks
    of the Euclidean norm over the four rotors of f_cmd - f_nom (rotor-level filters; 0 without a filter;
    null for a velocity-level filter, and for a log that did not record the nominal thrusts).
    """
    velocity = thrust = 0.0
    if level == "rotor":
        velocity = None
        nominal = log.thrusts_nominal
        thrust = None if nominal is None else float(np.linalg.norm(log.thrusts - nominal, axis=1).max())
    elif level == "velocity":
        velocity, thrust = float(np.linalg.norm(log.v_commanded - log.v_nominal, axis=1).max()), None
    return {"max_velocity_correction_m_s": velocity, "max_thrust_correction_n": thrust}


def timing(meta: dict) -> dict:
    """Wall time of the loop call, time in the flight loop itself, and the real-time factor of the latter.

    wall_time_s includes the one-off cost of the first flight in a process (numba's dispatch and cache
    load, or compilation); loop_time_s is the flight loop alone (runner.simulate says how it is timed),
    and real_time_factor = duration_s / loop_time_s.
    """
    wall = float(meta["wall_time_s"])
    loop = float(meta.get("loop_time_s", wall))
    return {"wall_time_s": wall, "loop_time_s": loop,
            "real_time_factor": float(meta["duration_s"] / max(loop, 1e-12))}
