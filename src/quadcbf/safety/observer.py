"""The disturbance the collision-cone rows see: an estimate of what the velocity-level model leaves out.

Why. The velocity-level filter believes v' = a_d + (k_v/m)(u - v) (rows.py). In wind the vehicle flies
v' = a_d + (k_v/m)(u - v) + d, with d the wind through the drag (safety/robust.py). The robust distance rows
pay for every |d| within the declared bound, so they need no estimate; the collision-cone rows are built for
d = 0, and a steady d biases them. A vehicle at rest, upwind of an obstacle at distance |p| (safe radius r,
s = sqrt(|p|^2 - r^2)), may accelerate towards it only by kappa eps s / |p| (the normalised cone,
barriers.py): with the command u the model predicts v' = (k_v/m) u, so the row caps the command's component
towards the obstacle at

    u_p <= (m / k_v) kappa eps s / |p|          (0.085 m/s at 3 m, kappa = 1, eps = 0.5 m/s, the Iris)

while the wind holds the vehicle at v = u + (m / k_v) d, i.e. pushes it back by (m / k_v) |d| (0.53 m/s for
the 3 m/s^2 of drag in a 9 m/s wind). The filter believes the vehicle is already braking, so it never lets
the command point at the obstacle, and the vehicle drifts downwind for the whole flight: measured in the
imperfect_world_robust study, c3bf reached the goal in 50 % (wind 3 m/s) and 38 % (6 m/s) of the flights,
drifting at 0.3-0.5 m/s away from obstacles 2-5 m upwind (or, past them, unable to come back upwind).

The estimate. A first-order disturbance observer on the velocity loop, without differentiating the
(noisy) velocity estimate: with the model prediction xi,

    xi' = a_d + (k_v/m)(u - v) + d_hat,      d_hat = L (v - xi),

so d_hat' = L (v' - a_d - (k_v/m)(u - v) - d_hat) = L (d - d_hat): d_hat follows d with the bandwidth L
(OBSERVER_GAIN_1_S), the velocity estimate's white noise enters only scaled by L. Each tick integrates xi
over the elapsed time with the previous tick's rate (the command is held over the tick), and d_hat is
clamped to the declared set (|d_hat_h| <= D_h, |d_hat_z| <= D_v), which is the set the guarantee covers.

What it changes, and what it does not. Only the collision-cone rows use d_hat (a_rel = alpha - d_hat -
(k_v/m) u); the robust distance rows keep paying the full bound for every d in the set, so the guarantee of
safety/robust.py (the distance to every obstacle stays above the safe radius for every |d| <= D) is the same
as without the observer: the cone rows steer, the distance rows are the last line. The observer runs only
with ``robust`` on and a disturbance bound to estimate within (D_h > 0 or D_v > 0); otherwise d_hat is 0 and
every row is bit for bit what it was. It keeps its state in ``FilterParams.observer`` (a fresh array per
flight) and updates only when the time advances, so a filter called repeatedly at one time (the benchmarks)
does not move it; a time before the last one starts it afresh.
"""

from __future__ import annotations

import numpy as np
from numba import njit

OBSERVER_GAIN_1_S = 2.0
"""L: the observer's bandwidth (1/s). The Dryden gusts near the ground change over L_u / V (seconds, 23 m at
1-3 m/s of airspeed); the velocity loop settles in m / k_v = 0.18 s, which a faster observer would chase."""
OBSERVER_SIZE = 11
"""FilterParams.observer: d_hat (0:3), xi (3:6), the rate of xi over the last tick (6:9), its time (9), ready (10)."""
D_HAT, XI, RATE, T_LAST, READY = 0, 3, 6, 9, 10


def observer_state() -> np.ndarray:
    """A fresh observer (FilterParams.observer): not started, d_hat = 0."""
    return np.zeros(OBSERVER_SIZE)


@njit(cache=True, inline="always")
def observer_on(fp):
    """Whether the cone rows use the estimate: robust settings with a disturbance bound (module docstring)."""
    return fp.normalized_cone and (fp.disturbance_accel_m_s2 > 0.0 or fp.disturbance_vertical_m_s2 > 0.0)


@njit(cache=True)
def clamp_to_bounds(d, d_h, d_v):
    """d with its horizontal part at most d_h long and its vertical part within +-d_v, in place."""
    horizontal = np.sqrt(d[0] * d[0] + d[1] * d[1])
    if horizontal > d_h:
        scale = d_h / horizontal if horizontal > 0.0 else 0.0
        d[0] *= scale
        d[1] *= scale
    d[2] = min(max(d[2], -d_v), d_v)


@njit(cache=True, inline="always")
def observe(fp, t, v):
    """Advance the observer to time t with the velocity estimate v (start it at the first call)."""
    s = fp.observer
    if not observer_on(fp):
        return
    if s[READY] == 0.0 or t < s[T_LAST]:  # the first call, or a new flight on the same filter
        s[XI:XI + 3] = v
        s[D_HAT:D_HAT + 3] = 0.0
        s[T_LAST] = t
        s[READY] = 1.0
        return
    dt = t - s[T_LAST]
    if not dt > 0.0:
        return
    for a in range(3):
        s[XI + a] += dt * s[RATE + a]
        s[D_HAT + a] = OBSERVER_GAIN_1_S * (v[a] - s[XI + a])
    clamp_to_bounds(s[D_HAT:D_HAT + 3], fp.disturbance_accel_m_s2, fp.disturbance_vertical_m_s2)
    s[T_LAST] = t


@njit(cache=True, inline="always")
def remember_command(fp, v, u, a_d, kv_over_m):
    """The rate of xi until the next tick: the model's v' under the command u, plus d_hat."""
    s = fp.observer
    if not observer_on(fp) or s[READY] == 0.0:
        return
    for a in range(3):
        s[RATE + a] = a_d[a] + kv_over_m * (u[a] - v[a]) + s[D_HAT + a]


@njit(cache=True)
def disturbance_estimate(fp):
    """d_hat (a 3-tuple): what the cone rows add to the model's v' (zero when the observer is off)."""
    if not observer_on(fp):
        return (0.0, 0.0, 0.0)
    s = fp.observer
    return (s[D_HAT], s[D_HAT + 1], s[D_HAT + 2])
