"""Piecewise-polynomial derivatives at many times, compiled: ``MinimumSnap``'s array path and reference table.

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
def horner_table_into(coeffs: np.ndarray, breaks: np.ndarray, times: np.ndarray, held_from: int,
                      out: np.ndarray) -> None:
    """Entries 0..E-1 of the piecewise polynomials ``coeffs`` (segments, K powers, E entries) at ``times``,
    written into the columns 0..E-1 of ``out`` (n, >= E): times clamped to [0, breaks[-1]], and columns from
    ``held_from`` on zero outside it (a trajectory's derivatives, held at rest). MinimumSnap lays its
    derivatives 0..4 out as entry e = 3 q + axis: the rows of a reference table, or (n, 5, 3) reshaped."""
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
