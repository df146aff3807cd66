"""From collective thrust and body moments to rotor thrusts, with a saturation policy.

Policy, so that large attitude errors stay recoverable:
 1. roll/pitch moments first: find the collective range in which the roll/pitch thrust
    differences fit inside [0, f_max] on every rotor, and move the requested collective
    into it (raise it when too low: an upside-down vehicle asking for negative thrust still
    gets its moments; shrink it when too high);
 2. if no collective fits, scale the roll/pitch moments down by the largest factor that fits;
 3. yaw last: add as much of the requested yaw moment as the remaining headroom allows.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def allocate_thrusts(f_collective, moments, veh):
    """Per-rotor thrusts (N) in [0, f_max] realising (f, M) as closely as the policy allows."""
    out = np.empty(4)
    allocate_thrusts_into(f_collective, moments, veh, out)
    return out


@njit(cache=True, inline="always")
def allocate_thrusts_into(f_collective, moments, veh, out):
    """allocate_thrusts written into ``out`` (4,), element by element (the flight loop's form: no allocation)."""
    f_max = veh.thrust_coefficient * veh.rotor_speed_max_rad_s**2
    f_min = veh.thrust_coefficient * veh.rotor_speed_min_rad_s**2
    Ainv = veh.allocation_inv
    w = Ainv[:, 0]  # thrusts per newton of collective, zero moments (all > 0)
    m0, m1, m2 = moments[0], moments[1], moments[2]
    d = (Ainv[0, 1] * m0 + Ainv[0, 2] * m1, Ainv[1, 1] * m0 + Ainv[1, 2] * m1,  # roll/pitch thrust differences
         Ainv[2, 1] * m0 + Ainv[2, 2] * m1, Ainv[3, 1] * m0 + Ainv[3, 2] * m1)
    y = (Ainv[0, 3] * m2, Ainv[1, 3] * m2, Ainv[2, 3] * m2, Ainv[3, 3] * m2)  # yaw thrust differences
    span = f_max - f_min
    # Largest scale a in [0, 1] of d for which some collective fits: for all i, j
    # (f_min - a d_i)/w_i <= (f_max - a d_j)/w_j  <=>  a (d_j/w_j - d_i/w_i) <= span / w_j.
    a = 1.0
    for i in range(4):
        for j in range(4):
            gap = d[j] / w[j] - d[i] / w[i]
            if gap > 0.0:
                a = min(a, (span / w[j] + f_min * (1.0 / w[j] - 1.0 / w[i])) / gap)
    a = max(a, 0.0)
    lower = -np.inf
    upper = np.inf
    for i in range(4):
        lower = max(lower, (f_min - a * d[i]) / w[i])
        upper = min(upper, (f_max - a * d[i]) / w[i])
    f = min(max(f_collective, lower), upper)
    for i in range(4):
        out[i] = f * w[i] + a * d[i]
    # Yaw last: largest b in [0, 1] keeping every rotor inside its bounds.
    b = 1.0
    for i in range(4):
        if y[i] > 1e-12:
            b = min(b, (f_max - out[i]) / y[i])
        elif y[i] < -1e-12:
            b = min(b, (f_min - out[i]) / y[i])
    b = max(b, 0.0)
    for i in range(4):
        out[i] = np.minimum(np.maximum(out[i] + b * y[i], f_min), f_max)


@njit(cache=True)
def thrusts_to_rotor_speeds(thrusts, veh):
    out = np.empty(4)
    thrusts_to_rotor_speeds_into(thrusts, veh, out)
    return out


@njit(cache=True, inline="always")
def thrusts_to_rotor_speeds_into(thrusts, veh, out):
    """Rotor speeds (rad/s) for thrusts (N), negative thrusts as zero, into ``out`` (4,)."""
    for i in range(4):
        out[i] = np.sqrt(np.maximum(thrusts[i], 0.0) / veh.thrust_coefficient)
