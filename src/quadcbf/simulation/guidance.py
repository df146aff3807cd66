"""The reference and the nominal velocity of one control tick, for the three kinds of mission.

- "time": the trajectory at the tick's time k / control_hz on the flight's clock: a minimum-snap one sampled
  from its pieces (trajectories/sampling.py; the bits of control.geometric.reference_table by construction:
  the same coefficients, segment and Horner order), any other read from that table, computed before the
  flight (simulation/inputs.py);
  v_nom = v_d - (k_x/k_v) e_x (control/geometric.py).
- "path": the same trajectory on its own clock tau = t - lag, advancing at the rate of
  trajectories/progress.py (driven by the reference's lead ahead of the vehicle along the path's tangent)
  and sampled with the chain rule of trajectories/sampling.py; on schedule (lag 0) it is exactly the
  "time" row.
- "waypoints": the seed's policy (trajectories/waypoints.py), v_nom = sat(k_wp (w_i - p), v_max), a_d = 0;
  the logged reference is the nearest point of the current leg to the true position (Table IV's error).
Integral action (control/integral.py) is added to v_nom for every kind; its error e_x is the estimated
position against the reference (for waypoints, against the nearest point of the leg).

The controller sees the estimated state x_hat; only the waypoint kind's logged reference uses the truth.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadcbf.control.geometric import nominal_velocity_into
from quadcbf.control.integral import integral_velocity
from quadcbf.safety.surface_distance import surface_distance
from quadcbf.trajectories.base import REF_ACC, REF_POS, REF_VEL, REF_WIDTH, REF_YAW
from quadcbf.trajectories.progress import progress_rate
from quadcbf.trajectories.sampling import retimed_into, sample_pieces
from quadcbf.trajectories.waypoints import nearest_on_segment, waypoint_velocity

GUIDE_TIME, GUIDE_PATH, GUIDE_WAYPOINTS = 0, 1, 2
TANGENT_MIN_SPEED_M_S = 1e-3
"""Below this reference speed the path has no usable tangent: the "path" clock measures the whole error."""


class GuidanceParams(NamedTuple):
    mode: int  # GUIDE_*
    progress_error_m: float  # e_max of the "path" law
    waypoint_speed_m_s: float
    waypoint_gain_1_s: float
    reach_radius_m: float
    yaw_rad: float
    control_hz: float  # the tick k is at k / control_hz s (the reference table's times, bit for bit)


class GuidanceData(NamedTuple):
    table: np.ndarray  # (n, REF_WIDTH) the reference at every tick on the flight's clock ("time", "path");
    #                    (0, REF_WIDTH) for a minimum-snap trajectory: its pieces are sampled instead
    breaks: np.ndarray  # base.Pieces of the trajectory ("time", "path")
    coeffs: np.ndarray
    waypoints: np.ndarray  # (w, 3) ("waypoints")


class GuidanceState(NamedTuple):
    """What guidance carries from tick to tick (allocated once per flight)."""

    lag_s: np.ndarray  # (1,) t - tau of the "path" clock
    target: np.ndarray  # (1,) int64, current waypoint
    leg_start: np.ndarray  # (3,) start of the current leg
    goal_reached: np.ndarray  # (1,) bool, inside the reach radius of the last waypoint
    e_i: np.ndarray  # (3,) integral of the position error (m s)
    e_x: np.ndarray  # (3,) this tick's position error, for the integral update
    raw: np.ndarray  # (REF_WIDTH,) scratch
    point: np.ndarray  # (3,) scratch


def new_state(start_position_m: np.ndarray) -> GuidanceState:
    return GuidanceState(np.zeros(1), np.zeros(1, dtype=np.int64), np.array(start_position_m, dtype=float),
                         np.zeros(1, dtype=np.bool_), np.zeros(3), np.zeros(3), np.zeros(REF_WIDTH), np.zeros(3))


@njit(cache=True)
def copy_row(table, k, out):
    """out[:] = table[k], element by element (numba's slice assignment copies its source first, a heap
    allocation every tick)."""
    for c in range(out.shape[0]):
        out[c] = table[k, c]


@njit(cache=True)
def scheduled_reference(k, gp, gd, out):
    """The trajectory at tick k on the flight's clock, t = k / control_hz: from its pieces, or the table's row."""
    if gd.table.shape[0] == 0:
        sample_pieces(gd.breaks, gd.coeffs, k / gp.control_hz, out)
    else:
        copy_row(gd.table, k, out)


@njit(cache=True)
def _path_reference(k, t, x_hat, gp, gd, gs, obstacles, known, safe_extra_m, ref_out):
    lag = gs.lag_s[0]
    if lag == 0.0:
        scheduled_reference(k, gp, gd, gs.raw)
    else:
        sample_pieces(gd.breaks, gd.coeffs, t - lag, gs.raw)
    speed2 = 0.0
    for a in range(3):
        gs.e_x[a] = x_hat[a] - gs.raw[REF_POS + a]
        speed2 += gs.raw[REF_VEL + a] ** 2
    if _inside_an_obstacle(gs.raw, t, obstacles, known, safe_extra_m):
        sigma, sigma_dot = 1.0, 0.0  # never wait inside an obstacle: the vehicle could only reach it through it
    else:
        sigma, _ = progress_rate(_lead(gs), 0.0, gp.progress_error_m)
        sigma, sigma_dot = progress_rate(_lead(gs), _lead_rate(gs, x_hat, sigma, np.sqrt(speed2)),
                                         gp.progress_error_m)
    retimed_into(gs.raw, sigma, sigma_dot, ref_out)
    return sigma


@njit(cache=True)
def _inside_an_obstacle(ref_row, t, obstacles, known, safe_extra_m):
    """Whether the reference point lies within a known obstacle's safe radius (radius + vehicle + margin):
    closer than safe_extra_m to its surface."""
    for i in range(obstacles.shape[0]):
        if known[i] and surface_distance(ref_row[REF_POS], ref_row[REF_POS + 1], ref_row[REF_POS + 2], obstacles[i],
                                         t) < safe_extra_m:
            return True
    return False


@njit(cache=True)
def _lead(gs):
    """How far the reference is ahead of the vehicle along the path: (c - p) . t, t = c'/|c'| the tangent;
    |c - p| where the reference is at rest (no tangent), e.g. at the start of a rest-to-rest trajectory."""
    speed2 = 0.0
    along = 0.0
    for a in range(3):
        speed2 += gs.raw[REF_VEL + a] ** 2
        along -= gs.e_x[a] * gs.raw[REF_VEL + a]
    if speed2 < TANGENT_MIN_SPEED_M_S**2:
        return np.sqrt(gs.e_x[0] ** 2 + gs.e_x[1] ** 2 + gs.e_x[2] ** 2)
    return max(along / np.sqrt(speed2), 0.0)


@njit(cache=True)
def _lead_rate(gs, x_hat, sigma, speed):
    """d/dt of _lead along the motion: (c' sigma - v) . t + (c - p) . (I - t t^T) c'' sigma / |c'| (the
    tangent turns with the path), or e_x . (v - c' sigma) / |e_x| at rest."""
    if speed < TANGENT_MIN_SPEED_M_S:
        e = np.sqrt(gs.e_x[0] ** 2 + gs.e_x[1] ** 2 + gs.e_x[2] ** 2)
        if e == 0.0:
            return 0.0
        rate = 0.0
        for a in range(3):
            rate += gs.e_x[a] * (x_hat[3 + a] - gs.raw[REF_VEL + a] * sigma)
        return rate / e
    closing = 0.0
    bend_t = 0.0
    for a in range(3):
        tangent = gs.raw[REF_VEL + a] / speed
        closing += (gs.raw[REF_VEL + a] * sigma - x_hat[3 + a]) * tangent
        bend_t += gs.raw[REF_ACC + a] * tangent
    turning = 0.0
    for a in range(3):
        tangent = gs.raw[REF_VEL + a] / speed
        turning -= gs.e_x[a] * (gs.raw[REF_ACC + a] - bend_t * tangent)
    return closing + turning * sigma / speed


@njit(cache=True)
def _waypoint_reference(x_hat, x_true, gp, gd, gs, ref_out, v_nom_out):
    n = gd.waypoints.shape[0]
    i = gs.target[0]
    dist2 = 0.0
    for a in range(3):
        dist2 += (gd.waypoints[i, a] - x_hat[a]) ** 2
    if dist2 < gp.reach_radius_m * gp.reach_radius_m:
        if i < n - 1:
            gs.leg_start[:] = gd.waypoints[i]
            i += 1
            gs.target[0] = i
        else:
            gs.goal_reached[0] = True
    waypoint_velocity(x_hat, gd.waypoints[i], gp.waypoint_gain_1_s, gp.waypoint_speed_m_s, v_nom_out)
    for c in range(REF_WIDTH):
        ref_out[c] = 0.0
    if gs.goal_reached[0]:
        ref_out[REF_POS:REF_POS + 3] = gd.waypoints[n - 1]
        gs.point[:] = gd.waypoints[n - 1]
    else:
        nearest_on_segment(gs.leg_start, gd.waypoints[i], x_true[0:3], ref_out[REF_POS:REF_POS + 3])
        nearest_on_segment(gs.leg_start, gd.waypoints[i], x_hat[0:3], gs.point)
    ref_out[REF_YAW] = gp.yaw_rad
    for a in range(3):
        gs.e_x[a] = x_hat[a] - gs.point[a]


@njit(cache=True, inline="always")
def guidance_tick(k, t, x_hat, x_true, gains, gp, gd, gs, obstacles, known, safe_extra_m, ref_out, v_nom_out):
    """Write the tick's reference row and nominal velocity; keeps gs.e_x for the integral's update.

    ``obstacles`` (as the filter knows them), ``known`` and ``safe_extra_m`` (vehicle radius + margin): the
    "path" clock does not wait while its reference point is inside an obstacle's safe radius.

    Returns the progress rate sigma (1 except for a "path" clock that is slowing or waiting)."""
    sigma = 1.0
    if gp.mode == GUIDE_WAYPOINTS:
        _waypoint_reference(x_hat, x_true, gp, gd, gs, ref_out, v_nom_out)
    else:
        if gp.mode == GUIDE_PATH:
            sigma = _path_reference(k, t, x_hat, gp, gd, gs, obstacles, known, safe_extra_m, ref_out)
        else:
            scheduled_reference(k, gp, gd, ref_out)
            for a in range(3):
                gs.e_x[a] = x_hat[a] - ref_out[REF_POS + a]
        nominal_velocity_into(x_hat, ref_out, gains, v_nom_out)
    integral_velocity(gs.e_i, gains, v_nom_out)
    return sigma


@njit(cache=True)
def advance_clock(gs, sigma, dt):
    """After the tick: the "path" clock falls behind by (1 - sigma) dt (exactly 0 while on schedule)."""
    gs.lag_s[0] += (1.0 - sigma) * dt
