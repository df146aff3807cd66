"""Piecewise-polynomial derivatives at many times, compiled: the array path of ``MinimumSnap.derivatives``.

A flight's reference table samples the trajectory at every control tick (10,000 for a 20 s flight); in
numpy that is seven broadcast multiply-adds over an (n, 5, 3) array and its temporaries, about a
millisecond per flight, more than the rest of a campaign flight's set-up. Here each entry is the same
Horner recurrence, ``acc = acc * tau + c_k``, in the same order and without fused multiply-adds (numba
enables no fast-math), so the table is bit-for-bit the scalar path's (tests/test_trajectories.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def horner_derivatives(horner: np.ndarray, breaks: np.ndarray, times: np.ndarray) -> np.ndarray:
    """(n, D, 3) derivatives at ``times`` from the shifted coefficients ``horner`` (segments, D, 3, K):
    times clamped to [0, breaks[-1]], and held at rest outside it (derivatives 1.. zero)."""
    n_segments, n_derivatives, n_axes, n_coeffs = horner.shape
    duration = breaks[-1]
    out = np.empty((times.shape[0], n_derivatives, n_axes))
    for i in range(times.shape[0]):
        t = times[i]
        tc = min(max(t, 0.0), duration)
        segment = min(max(np.searchsorted(breaks, tc, side="right") - 1, 0), n_segments - 1)
        tau = tc - breaks[segment]
        row = out[i]
        for q in range(n_derivatives):
            for a in range(n_axes):
                row[q, a] = horner[segment, q, a, n_coeffs - 1]
        for k in range(n_coeffs - 2, -1, -1):  # the entries' recurrences side by side: independent, pipelined
            for q in range(n_derivatives):
                for a in range(n_axes):
                    row[q, a] = row[q, a] * tau + horner[segment, q, a, k]
        if t < 0.0 or t > duration:
            out[i, 1:, :] = 0.0
    return out


@njit(cache=True)
def horner_table_into(coeffs: np.ndarray, breaks: np.ndarray, times: np.ndarray, held_from: int,
                      out: np.ndarray) -> None:
    """``horner_derivatives`` written straight into the columns 0..E-1 of a reference table ``out`` (n, >= E),
    from the same coefficients laid out by power (segments, K, E): entry e = 3 q + axis. The same recurrence
    per entry, so the same bits; columns from ``held_from`` on are zero outside [0, breaks[-1]]."""
    n_segments, n_coeffs, n_entries = coeffs.shape
    duration = breaks[-1]
    for i in range(times.shape[0]):
        t = times[i]
        tc = min(max(t, 0.0), duration)
        segment = min(max(np.searchsorted(breaks, tc, side="right") - 1, 0), n_segments - 1)
        tau = tc - breaks[segment]
        for e in range(n_entries):
            out[i, e] = coeffs[segment, n_coeffs - 1, e]
        for k in range(n_coeffs - 2, -1, -1):
            for e in range(n_entries):
                out[i, e] = out[i, e] * tau + coeffs[segment, k, e]
        if t < 0.0 or t > duration:
            for e in range(held_from, n_entries):
                out[i, e] = 0.0
