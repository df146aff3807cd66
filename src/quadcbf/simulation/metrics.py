"""Metrics of one flight, computed from its log only. The key names are a contract."""

from __future__ import annotations

import numpy as np

from quadcbf.math3d import tilt_angle
from quadcbf.safety.geometry import center_distance_m, surface_distance_m
from quadcbf.safety.kernel import FLAG_CHANGED, FLAG_INFEASIBLE, FLAG_INSIDE, FLAG_TIE_BREAK
from quadcbf.safety.obstacles import unpack
from quadcbf.simulation.log import FlightLog


def clearance_table(log: FlightLog) -> tuple[np.ndarray, np.ndarray]:
    """(clearance (n, m) between the vehicle's bounding sphere and each surface, centre distance (n, m))."""
    obstacles = unpack(log.obstacles) if len(log.obstacles) else []
    n = len(log.time_s)
    radius = log.meta["vehicle_radius_m"]
    clearance = np.empty((n, len(obstacles)))
    center = np.empty((n, len(obstacles)))
    for j, ob in enumerate(obstacles):
        clearance[:, j] = surface_distance_m(log.position, ob, log.time_s) - radius
        center[:, j] = center_distance_m(log.position, ob, log.time_s)
    return clearance, center


def _stats_us(values: np.ndarray) -> dict | None:
    if values.size == 0:
        return None
    return {"mean": float(np.mean(values)), "p50": float(np.percentile(values, 50)),
            "p99": float(np.percentile(values, 99)), "max": float(np.max(values))}


def flight_metrics(log: FlightLog) -> dict:
    meta = log.meta
    err = log.position - log.reference[:, 0:3]
    err_norm = np.linalg.norm(err, axis=1)
    metrics: dict = {
        "scenario": meta["scenario"],
        "filter": meta["filter"],
        "solver": meta.get("solver"),
        "duration_s": float(meta["duration_s"]),
        "rmse_m": [float(v) for v in np.sqrt(np.mean(err**2, axis=0))],
        "mae_m": float(np.mean(err_norm)),
        "final_position_error_m": float(err_norm[-1]),
        "max_tilt_deg": float(np.degrees(np.max(tilt_angle(log.rotation)))),
        "max_speed_m_s": float(np.max(np.linalg.norm(log.velocity, axis=1))),
    }
    clearance, center = clearance_table(log)
    if clearance.shape[1]:
        j = int(np.argmin(clearance.min(axis=0)))
        obstacle_radius = unpack(log.obstacles)[j].radius_m
        collided = np.nonzero(clearance.min(axis=1) < 0.0)[0]
        metrics.update({
            "min_center_distance_m": float(center[:, j].min()),
            "safe_radius_m": float(obstacle_radius + meta["vehicle_radius_m"]),
            "closest_obstacle": j,
            "min_clearance_m": float(clearance.min()),
            "collision": bool(collided.size),
            "first_collision_time_s": float(log.time_s[collided[0]]) if collided.size else None,
        })
    else:
        metrics.update({"min_center_distance_m": None, "safe_radius_m": None, "closest_obstacle": None,
                        "min_clearance_m": None, "collision": False, "first_collision_time_s": None})
    filtered = meta["filter"] != "none"
    correction = np.linalg.norm(log.v_commanded - log.v_nominal, axis=1)
    metrics.update({
        "filter_time_us": _stats_us(log.filter_time_us) if filtered else None,
        "filter_active_fraction": float(np.mean(log.flags[:, FLAG_CHANGED])) if filtered else 0.0,
        "infeasible_steps": int(np.sum(log.flags[:, FLAG_INFEASIBLE])),
        "tie_break_steps": int(np.sum(log.flags[:, FLAG_TIE_BREAK])),
        "inside_safe_radius_steps": int(np.sum(log.flags[:, FLAG_INSIDE])),
        "max_velocity_correction_m_s": float(correction.max()),
        "wall_time_s": float(meta["wall_time_s"]),
        "real_time_factor": float(meta["duration_s"] / max(meta["wall_time_s"], 1e-12)),
    })
    return metrics
