"""The benchmark's own compiled timing loops, apart from the Python that drives them, so that editing the
benchmark keeps numba's cache (kernel_cache.py hashes only the modules kernels import).

Each loop works on borrowed arrays (simulation/borrow.py), as the flight loop does, so that a filter call
here costs what it costs there; a loop borrows only its own arguments, which its caller keeps alive."""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.safety.kernel import N_FLAGS, velocity_filter_into, velocity_work
from quadcbf.safety.rows import velocity_rows, velocity_rows_into
from quadcbf.sensing.estimator import estimator_reset, estimator_tick
from quadcbf.simulation.borrow import borrow
from quadcbf.simulation.clock import cycles


@njit(cache=True)
def filter_loop(states, v_nom, a_d, obstacles, fp, kv_over_m, n_calls):
    """n_calls compiled filter calls cycling over the states; returns a checksum (keeps the work live)."""
    m = obstacles.shape[0]
    work = velocity_work(m, fp)  # once, as the flight loop does
    return _filter_calls(states, v_nom, a_d, obstacles, fp, kv_over_m, np.zeros(m), np.zeros(m, dtype=np.bool_),
                         np.zeros(N_FLAGS), np.ones(m, dtype=np.bool_), work, n_calls)


@njit(cache=True)
def _filter_calls(states, v_nom, a_d, obstacles, fp, kv_over_m, h, active, flags, known, work, n_calls):
    states, v_nom, a_d, obstacles, fp = borrow(states), borrow(v_nom), borrow(a_d), borrow(obstacles), borrow(fp)
    h, active, flags, known, work = borrow(h), borrow(active), borrow(flags), borrow(known), borrow(work)
    acc = 0.0
    for i in range(n_calls):
        k = i % states.shape[0]
        u, slack = velocity_filter_into(states[k], 0.0, v_nom[k], a_d[k], obstacles, known, fp, kv_over_m, h, active,
                                        flags, work)
        acc += u[0] + u[1] + u[2] + slack
    return acc


@njit(cache=True)
def rows_loop(states, a_d, obstacles, fp, kv_over_m, n_calls):
    """n_calls compiled row builds alone (no QP), for the split of the filter's time."""
    G, b, h, inside = velocity_rows(states[0], 0.0, a_d[0], obstacles, fp, kv_over_m)  # the arrays, once
    return _row_builds(states, a_d, obstacles, fp, kv_over_m, G, b, h, inside, n_calls)


@njit(cache=True)
def _row_builds(states, a_d, obstacles, fp, kv_over_m, G, b, h, inside, n_calls):
    states, a_d, obstacles, fp = borrow(states), borrow(a_d), borrow(obstacles), borrow(fp)
    G, b, h, inside = borrow(G), borrow(b), borrow(h), borrow(inside)
    acc = 0.0
    for i in range(n_calls):
        k = i % states.shape[0]
        velocity_rows_into(states[k], 0.0, a_d[k], obstacles, fp, kv_over_m, G, b, h, inside)
        acc += b[0] + G[0, 0] + h[0]
    return acc


@njit(cache=True)
def estimator_ticks(states, params, ws, out):
    """Cycle-counter ticks spent in estimator_tick over every row of states."""
    estimator_reset(ws, params, states[0])
    start = cycles()
    for k in range(states.shape[0]):
        estimator_tick(ws, params, k, states[k], out)
    return cycles() - start
