"""How well the flown motion kept the condition the filter imposed on its model (issue: the velocity-level
model): the flown h' + kappa h at every tick where the obstacle's row was active, per unit gradient.

The velocity-level rows assume the closed velocity loop v' = a_d + (k_v/m)(u - v); the real vehicle turns
its thrust with the attitude loop's lag, so the condition h' + kappa h >= 0 the QP enforced on the model can
fail in flight. From the logged states (what the filter saw: the estimate and the obstacles as it knew them,
the truth in a perfect world) this recomputes h with the filter's own barrier and gradient g = dh/dv_rel at
every tick, differentiates h by the forward difference over one control tick, and reports on the active
ticks (h_{k+1} - h_k) / dt + kappa h_k divided by |g|: an acceleration (m/s^2), how far the flown relative
acceleration fell short of what the model promised along the barrier's gradient. For the "distance" filter
the barrier is its second-order psi = h0' + kappa h0 (the row's condition is psi' + kappa psi >= 0). Region
switches of a finite cylinder or a box (where h jumps) show up as isolated spikes.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import dot3, norm3
from quadcbf.safety.config import KIND_DISTANCE
from quadcbf.safety.obstacles import COL_VELOCITY
from quadcbf.safety.relative import relative_state
from quadcbf.safety.robust import extra_radius, relative_speed
from quadcbf.safety.rows import barrier_row, offset_point_dynamics, own_kappa


@njit(cache=True, inline="always")
def barrier_values(x, t, obstacles, fp, veh, rotor_level, wanted, b_out, g_out):
    """(b, |g|) of one state x at time t against every obstacle i with wanted[i] != 0, into b_out and g_out
    (m,) (barrier_series); the others' entries are left as they were (the in-loop metrics need an obstacle's
    values only on the ticks its row was active and the ticks after)."""
    use_cone = fp.kind != KIND_DISTANCE or rotor_level
    kappa = own_kappa(fp)
    if rotor_level:
        q, q_dot, _, _ = offset_point_dynamics(x, fp.offset_l_m, veh)
        lift = fp.offset_l_m
    else:
        q, q_dot, lift = x[0:3], x[3:6], 0.0
    for i in range(obstacles.shape[0]):
        if wanted[i] == 0.0:
            continue
        gP, _, hi, inside = barrier_row(q, q_dot, obstacles, i, t, fp, lift, use_cone, kappa, False)
        if not use_cone and not inside:
            speed = relative_speed(q_dot, obstacles[i, COL_VELOCITY:COL_VELOCITY + 3])
            extra = fp.safe_extra_m + extra_radius(fp, speed)
            p_rel, v_rel, _, _, _ = relative_state(q, q_dot, obstacles[i], t, extra, False)
            hi = 2.0 * dot3(p_rel, v_rel) + kappa * hi  # psi = h0' + kappa h0
        b_out[i] = hi if not inside else np.nan
        g_out[i] = norm3(gP)


@njit(cache=True)
def barrier_series(states, times, obstacles, fp, veh, rotor_level):
    """(b, |g|) at every logged state, (n, m) each: b the barrier whose condition b' + kappa b >= 0 the row
    enforced, the cone h (c3bf, c3bf-rotor) or, for the second-order distance barrier, psi = h0' + kappa h0
    with h0 = |p_rel|^2 - r^2 (barriers.py); NaN inside a safe radius (the escape row's condition is another)."""
    n, m = states.shape[0], obstacles.shape[0]
    b = np.zeros((n, m))
    grad = np.zeros((n, m))
    every = np.ones(m)
    for k in range(n):
        barrier_values(states[k], times[k], obstacles, fp, veh, rotor_level, every, b[k], grad[k])
    return b, grad


def violations(states: np.ndarray, times: np.ndarray, obstacles: np.ndarray, active: np.ndarray, fp, veh,
               rotor_level: bool) -> tuple[float | None, float | None]:
    """(barrier_violation_fraction, worst_barrier_violation_m_s2) over the ticks (but the last) where a row
    was active; (None, None) when none was."""
    if obstacles.shape[0] == 0 or len(times) < 2:
        return None, None
    h, grad = barrier_series(states, times, obstacles, fp, veh, rotor_level)
    dt = np.diff(times)[:, None]
    flown = (np.diff(h, axis=0) / dt + own_kappa(fp) * h[:-1]) / np.maximum(grad[:-1], 1e-12)
    mask = active[:-1] & np.isfinite(flown)
    if not mask.any():
        return None, None
    values = flown[mask]
    return float(np.mean(values < 0.0)), float(min(values.min(), 0.0))
