"""Sampling a reference inside the compiled kernels: piecewise polynomials (base.Pieces) at any time, and
the chain rule for a reference whose own clock tau(t) runs at a varying rate (path progress).

With c(tau) the reference and sigma = tau', sigma' its rate of change (sigma'' taken as 0: the progress
law changes its rate only through the tracking error, whose second derivative the kernel does not know):
    p_d = c,   v_d = c' sigma,   a_d = c'' sigma^2 + c' sigma',
    j_d = c''' sigma^3 + 3 c'' sigma sigma',   s_d = c'''' sigma^4 + 6 c''' sigma^2 sigma' + 3 c'' sigma'^2,
    yaw_d = psi,   yaw_d' = psi' sigma,   yaw_d'' = psi'' sigma^2 + psi' sigma'
(primes on c and psi: derivatives in tau). With sigma = 1, sigma' = 0 the reference is c itself.
"""

from __future__ import annotations

from numba import njit

from quadcbf.trajectories.base import (
    REF_ACC,
    REF_JERK,
    REF_POS,
    REF_SNAP,
    REF_VEL,
    REF_WIDTH,
    REF_YAW,
    REF_YAW_ACC,
    REF_YAW_RATE,
)


@njit(cache=True)
def sample_pieces(breaks, coeffs, t, out):
    """Write the reference row at time t into out (REF_WIDTH,): Horner on the segment holding t, held outside."""
    end = breaks[breaks.shape[0] - 1]
    tc = min(max(t, 0.0), end)
    lo, hi = 0, breaks.shape[0] - 2  # the last segment i with breaks[i] <= tc (bisection)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if breaks[mid] <= tc:
            lo = mid
        else:
            hi = mid - 1
    tau = tc - breaks[lo]
    degree = coeffs.shape[2] - 1
    for c in range(REF_WIDTH):
        out[c] = coeffs[lo, c, degree]
    for k in range(degree - 1, -1, -1):  # power outermost: the entries' Horner chains side by side, not one
        for c in range(REF_WIDTH):      # after another (each entry's arithmetic, and so its bits, the same)
            out[c] = out[c] * tau + coeffs[lo, c, k]
    if t < 0.0 or t > end:
        for c in range(REF_VEL, REF_SNAP + 3):
            out[c] = 0.0
        out[REF_YAW_RATE] = 0.0
        out[REF_YAW_ACC] = 0.0


@njit(cache=True)
def retimed_into(raw, sigma, sigma_dot, out):
    """The reference of a clock running at tau' = sigma, tau'' = sigma_dot (module docstring), from the row
    ``raw`` sampled at tau; ``out`` may not be ``raw``."""
    s2 = sigma * sigma
    for a in range(3):
        c1, c2, c3, c4 = raw[REF_VEL + a], raw[REF_ACC + a], raw[REF_JERK + a], raw[REF_SNAP + a]
        out[REF_POS + a] = raw[REF_POS + a]
        out[REF_VEL + a] = c1 * sigma
        out[REF_ACC + a] = c2 * s2 + c1 * sigma_dot
        out[REF_JERK + a] = c3 * s2 * sigma + 3.0 * c2 * sigma * sigma_dot
        out[REF_SNAP + a] = c4 * s2 * s2 + 6.0 * c3 * s2 * sigma_dot + 3.0 * c2 * sigma_dot * sigma_dot
    out[REF_YAW] = raw[REF_YAW]
    out[REF_YAW_RATE] = raw[REF_YAW_RATE] * sigma
    out[REF_YAW_ACC] = raw[REF_YAW_ACC] * s2 + raw[REF_YAW_RATE] * sigma_dot
