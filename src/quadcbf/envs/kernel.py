"""The compiled batch step of the Navigate environments: every vehicle, every control tick, one call.

``batch_step`` advances each selected vehicle by ``repeat`` control ticks of the 500 Hz loop: the policy's
action (a commanded velocity, or four rotor thrusts) -> [velocity shield] -> SE(3) law -> [rotor shield] ->
RK4 physics (the embedded engine), and measures per step the smallest clearance to the obstacles and the
ground, whether the shield changed the command and by how much. ``observe`` writes the observations
(layout: envs/spaces.py). The vehicles are independent: ``batch_step_threads`` shares them among numba's threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from quadcbf.control.allocation import thrusts_to_rotor_speeds
from quadcbf.control.geometric import REF_WIDTH, control_step
from quadcbf.dynamics.rigid_body import Forcing, rk4_step_forced
from quadcbf.safety.config import KIND_C3BF_ROTOR, KIND_NONE
from quadcbf.safety.kernel import N_FLAGS, rotor_filter, velocity_filter_into, velocity_work
from quadcbf.safety.relative import relative_state
from quadcbf.safety.surface_distance import surface_distance
from quadcbf.simulation.loop import state_is_sane

ACTION_VELOCITY, ACTION_THRUST = 0, 1


@njit(cache=True)
def clearance(x, obstacles, t, radius_m, ground, ground_z_m):
    """Smallest gap (m) between the vehicle's sphere and the obstacles or the ground; < 0 is a collision."""
    gap = x[2] - ground_z_m - radius_m if ground else np.inf
    for o in range(obstacles.shape[0]):
        gap = min(gap, surface_distance(x[0], x[1], x[2], obstacles[o], t) - radius_m)
    return gap


@njit(cache=True)
def _one_vehicle(x, action, action_type, fp, gains, veh, obstacles, t, dt, substeps, repeat, radius_m, ground,
                 ground_z_m):
    """``repeat`` ticks of one vehicle; returns (state, time, min clearance, shield changed, max correction,
    sane)."""
    m = obstacles.shape[0]
    known = np.ones(m, dtype=np.bool_)
    h, act, flags = np.empty(m), np.zeros(m, dtype=np.bool_), np.zeros(N_FLAGS)
    shield_work = velocity_work(m, fp)
    ref = np.zeros(REF_WIDTH)
    zero3 = np.zeros(3)
    forcing = Forcing(np.zeros(3), np.zeros(3), np.zeros(3))
    kv_over_m = gains.k_velocity / veh.mass_kg
    velocity_shield = fp.kind != KIND_NONE and fp.kind != KIND_C3BF_ROTOR
    min_gap, changed, correction = np.inf, False, 0.0
    dt_phys = dt / substeps
    for _ in range(repeat):
        if action_type == ACTION_VELOCITY:
            v_cmd = action[0:3].copy()
            if velocity_shield:
                v_safe, _ = velocity_filter_into(x, t, v_cmd, zero3, obstacles, known, fp, kv_over_m, h, act, flags,
                                                 shield_work)
                c = np.sqrt(np.sum((v_safe - v_cmd) ** 2))
                correction, changed = max(correction, c), changed or c > 1e-12
                v_cmd = v_safe
            rotor_cmd, thrusts, _, _ = control_step(x, ref, v_cmd, gains, veh)
        else:
            thrusts = action[0:4].copy()
            rotor_cmd = thrusts_to_rotor_speeds(thrusts, veh)
        if fp.kind == KIND_C3BF_ROTOR:
            safe, _ = rotor_filter(x, t, thrusts, obstacles, known, fp, veh, h, act, flags)
            c = np.sqrt(np.sum((safe - thrusts) ** 2))
            correction, changed = max(correction, c), changed or c > 1e-12
            rotor_cmd = thrusts_to_rotor_speeds(safe, veh)
        for _ in range(substeps):
            x = rk4_step_forced(x, rotor_cmd, dt_phys, veh, forcing)
        t += dt
        if not state_is_sane(x):
            return x, t, min_gap, changed, correction, False
        min_gap = min(min_gap, clearance(x, obstacles, t, radius_m, ground, ground_z_m))
    return x, t, min_gap, changed, correction, True


@njit(cache=True)
def _step_vehicle(i, states, actions, selected, action_type, fp, gains, veh, obstacles, counts, time_s, dt, substeps,
                  repeat, radius_m, ground, ground_z_m, min_gap, changed, correction, sane):
    if not selected[i]:
        return
    x, t, gap, ch, corr, ok = _one_vehicle(states[i].copy(), actions[i], action_type, fp, gains, veh,
                                           obstacles[i, :counts[i]], time_s[i], dt, substeps, repeat, radius_m,
                                           ground, ground_z_m)
    states[i] = x
    time_s[i] = t
    min_gap[i], changed[i], correction[i], sane[i] = gap, ch, corr, ok


@njit(cache=True)
def batch_step(states, actions, selected, action_type, fp, gains, veh, obstacles, counts, time_s, dt, substeps,
               repeat, radius_m, ground, ground_z_m, min_gap, changed, correction, sane):
    """Advance every vehicle i with selected[i] by ``repeat`` ticks, in place (states, time_s) and into the
    per-vehicle outputs (min_gap, changed, correction, sane); one thread."""
    for i in range(states.shape[0]):
        _step_vehicle(i, states, actions, selected, action_type, fp, gains, veh, obstacles, counts, time_s, dt,
                      substeps, repeat, radius_m, ground, ground_z_m, min_gap, changed, correction, sane)


@njit(cache=True, parallel=True)
def batch_step_threads(states, actions, selected, action_type, fp, gains, veh, obstacles, counts, time_s, dt,
                       substeps, repeat, radius_m, ground, ground_z_m, min_gap, changed, correction, sane):
    """``batch_step`` with the vehicles shared among numba's threads."""
    for i in prange(states.shape[0]):
        _step_vehicle(i, states, actions, selected, action_type, fp, gains, veh, obstacles, counts, time_s, dt,
                      substeps, repeat, radius_m, ground, ground_z_m, min_gap, changed, correction, sane)


@njit(cache=True)
def _write_obs(out, x, goal, obstacles, t, k_nearest, safe_extra_m, low, high):
    n = 0
    for a in range(3):
        out[n + a] = x[a]
        out[n + 3 + a] = x[3 + a]
    n = 6
    for a in range(9):
        out[n + a] = x[6 + a]
    n = 15
    for a in range(3):
        out[n + a] = x[15 + a]
        out[n + 3 + a] = goal[a] - x[a]
    n = 21
    m = obstacles.shape[0]
    dist = np.empty(m)
    for o in range(m):
        dist[o] = surface_distance(x[0], x[1], x[2], obstacles[o], t)
    order = np.argsort(dist)
    for j in range(k_nearest):
        base = n + 8 * j
        if j < m:
            p_rel, v_rel, _, radius, _ = relative_state(x[0:3], x[3:6], obstacles[order[j]], t, safe_extra_m, False)
            out[base] = 1.0
            for a in range(3):
                out[base + 1 + a] = p_rel[a]
                out[base + 4 + a] = v_rel[a]
            out[base + 7] = radius
        else:
            for a in range(8):
                out[base + a] = 0.0
    for a in range(out.shape[0]):
        v = out[a] if np.isfinite(out[a]) else 0.0
        out[a] = min(max(v, low[a]), high[a])


@njit(cache=True)
def observe(states, goals, obstacles, counts, time_s, k_nearest, safe_extra_m, low, high, out):
    """Every vehicle's observation into ``out`` (N, obs size), clipped to [low, high] (envs/spaces.py)."""
    for i in range(states.shape[0]):
        _write_obs(out[i], states[i], goals[i], obstacles[i, :counts[i]], time_s[i], k_nearest, safe_extra_m, low,
                   high)


@njit(cache=True)
def _outside(x, bounds):
    """Outside the arena or beyond the speed or rate bound; bounds = (half, z_min, z_max, speed, rate)."""
    if not (abs(x[0]) <= bounds[0] and abs(x[1]) <= bounds[0] and bounds[1] <= x[2] <= bounds[2]):
        return True
    for a in range(3):  # noqa: SIM110  (numba has no any() over a generator)
        if not (abs(x[3 + a]) <= bounds[3] and abs(x[15 + a]) <= bounds[4]):
            return True
    return False


@njit(cache=True)
def score(states, actions, selected, goals, distance, time_s, limit_s, min_gap, sane, bounds, weights, a0, scale,
          goal_radius_m, reward, terminated, truncated, collision, reached, lost):
    """Reward and endings of the selected vehicles after a step (envs/fleet.py's docstring), in place;
    ``distance`` (to the goal) updated; weights = (progress, effort, collision penalty, goal bonus)."""
    for i in range(states.shape[0]):
        reward[i] = 0.0
        terminated[i] = truncated[i] = collision[i] = reached[i] = lost[i] = False
        if not selected[i]:
            continue
        x = states[i]
        d = 0.0
        for a in range(3):
            d += (goals[i, a] - x[a]) ** 2
        d = np.sqrt(d)
        effort = 0.0
        for a in range(actions.shape[1]):
            effort += ((actions[i, a] - a0[a]) / scale) ** 2
        collision[i] = min_gap[i] < 0.0
        lost[i] = not sane[i] or _outside(x, bounds)
        reached[i] = d < goal_radius_m and not collision[i]
        r = weights[0] * (distance[i] - d) - weights[1] * effort
        if collision[i]:
            r -= weights[2]
        if reached[i]:
            r += weights[3]
        reward[i] = r if np.isfinite(r) else -weights[2]
        distance[i] = d
        terminated[i] = collision[i] or reached[i] or lost[i]
        truncated[i] = not terminated[i] and time_s[i] >= limit_s[i] - 1e-9
