"""The compiled flight loop: sensing -> reference -> nominal velocity -> safety filter -> SE(3) law ->
delay -> RK4 on the true vehicle with wind and pushes (the tick's parts: simulation/tick.py).

One function, compiled with numba, runs a whole flight with the built-in controller, filters
and the active-set QP solver; it writes every logged signal into preallocated arrays, or, for a
metrics-only flight (``stats.enabled``), into one-row buffers reused every tick while the metrics
accumulate in ``stats`` (simulation/flight_stats.py). The control command is held (zero-order hold)
over ``substeps`` physics steps.

After every tick the new state is checked (``state_is_sane``): a non-finite or diverged state stops
the flight at once, so a broken flight ends in a clear error, never in NaN metrics.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from quadcbf.control.allocation import thrusts_to_rotor_speeds_into
from quadcbf.control.geometric import REF_ACC, control_step_into
from quadcbf.dynamics.rigid_body import rk4_step_into
from quadcbf.safety.config import KIND_C3BF_ROTOR, KIND_NONE
from quadcbf.safety.kernel import rotor_filter_into, velocity_filter_into
from quadcbf.simulation.borrow import borrow
from quadcbf.simulation.clock import cycles
from quadcbf.simulation.flight_stats import accumulate, finish, stats_start
from quadcbf.simulation.tick import finish_command, sense_and_guide_into, step_forcing

DIVERGED_SPEED_M_S = 1e3
"""A speed no multirotor reaches (Mach 3): above it the integration has diverged."""
DIVERGED_BODY_RATE_RAD_S = 1e4
"""About 1600 rev/s, some 300 times a racing quadrotor's flip rate."""


@njit(cache=True)
def state_is_sane(x) -> bool:
    """Every entry finite, speed <= DIVERGED_SPEED_M_S and body rate <= DIVERGED_BODY_RATE_RAD_S."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    speed2 = x[3] * x[3] + x[4] * x[4] + x[5] * x[5]
    rate2 = x[15] * x[15] + x[16] * x[16] + x[17] * x[17]
    return speed2 <= DIVERGED_SPEED_M_S**2 and rate2 <= DIVERGED_BODY_RATE_RAD_S**2


@njit(cache=True)
def _clear_outcome(log):
    """A metrics-only flight's one buffer row of the filter's outcome, zeroed for the next tick."""
    for i in range(log.active.shape[1]):
        log.active[0, i] = False
    for i in range(log.flags.shape[1]):
        log.flags[0, i] = 0.0
    log.cycles[0] = 0


@njit(cache=True)
def fly(inp, work, log, stats):
    """Fly stats.n_ticks control ticks from inp.x0 (simulation/tick.py has the tick's sequence).

    Returns (diverged tick, cycles, final state): the first tick after whose physics the state was not
    sane (-1 if none; the flight stops there, its log filled up to that tick), the cycle-counter ticks
    spent in the loop itself (the flight's own time, without numba's dispatch or cache load), and the
    state the loop ended with. With ``stats.enabled`` the buffers have one row and the metrics
    accumulate in ``stats`` (closed by flight_stats.finish when the flight ends without diverging).
    """
    start = cycles()
    x_owned = inp.x0.copy()  # the one array the loop returns: its own, not borrowed
    x = borrow(x_owned)
    inp, work, log, stats = borrow(inp), borrow(work), borrow(log), borrow(stats)
    fp = inp.filter
    dt_phys = inp.dt_control_s / inp.substeps
    kv_over_m = inp.gains.k_velocity / inp.vehicle.mass_kg
    streamed = stats.enabled
    filtered = fp.kind != KIND_NONE
    if streamed:
        stats_start(stats)
    for k in range(stats.n_ticks):
        r = 0 if streamed else k
        if streamed:
            _clear_outcome(log)
            stats.cnt[-1] = k
        t = k * inp.dt_control_s
        sigma = sense_and_guide_into(inp, log, k, x, work.turbulence, work.gust, work.estimator, work.x_hat,
                                     work.known, work.guide, work.v_nom)
        x_hat, ref = work.x_hat, log.reference[r]
        v_cmd = work.v_nom
        slack = 0.0
        if fp.kind != KIND_NONE and fp.kind != KIND_C3BF_ROTOR:
            c0 = cycles()
            v_cmd, slack = velocity_filter_into(x_hat, t, work.v_nom, ref[REF_ACC:REF_ACC + 3], inp.obstacles,
                                                work.known, fp, kv_over_m, log.barrier[r], log.active[r],
                                                log.flags[r], work.velocity_filter)
            log.cycles[r] = cycles() - c0
        rotor_cmd, thrusts = work.rotor_cmd, work.thrusts
        f, M = control_step_into(x_hat, ref, v_cmd, inp.gains, inp.vehicle, rotor_cmd, thrusts)
        thrusts_nom = thrusts  # rebound (not mutated) by a rotor-level filter
        if fp.kind == KIND_C3BF_ROTOR:
            c0 = cycles()
            thrusts, slack = rotor_filter_into(x_hat, t, thrusts, inp.obstacles, work.known, fp, inp.vehicle,
                                               log.barrier[r], log.active[r], log.flags[r], work.rotor_filter)
            thrusts_to_rotor_speeds_into(thrusts, inp.vehicle, rotor_cmd)
            log.cycles[r] = cycles() - c0
            wrench = np.ascontiguousarray(inp.vehicle.allocation) @ thrusts
            f = wrench[0]
            M = (wrench[1], wrench[2], wrench[3])
        finish_command(log.command[r], work.guide, work.x_hat, work.v_nom, work.delay, inp.dt_control_s, inp.gains,
                       inp.vehicle.mass_kg, k, rotor_cmd, thrusts, f, M, v_cmd, slack, thrusts_nom, sigma)
        if streamed:
            accumulate(stats, k, log, r, filtered)
        for j in range(inp.substeps):
            cmd = step_forcing(inp.pushes, inp.dt_control_s, inp.substeps, inp.delay_steps, inp.x0, work.forcing,
                               work.delay, log.wind[r], k, j)
            rk4_step_into(x, cmd, dt_phys, inp.plant, work.forcing, work.rk4, work.rotor_target)
        if not state_is_sane(x):
            return k, cycles() - start, x_owned
    if streamed:
        finish(stats)
    return -1, cycles() - start, x_owned


@njit(parallel=True, cache=True)
def fly_batch(inputs, works, buffers, stats, diverged, loop_cycles, x_end):
    """``loop.fly`` of every flight of the typed lists, in parallel over the flights; its three results into
    diverged (n,), loop_cycles (n,) and x_end (n, 22)."""
    for i in prange(len(inputs)):
        k = np.int64(i)  # prange's index is unsigned; the typed lists take a signed one (no implicit cast)
        d, c, x = fly(inputs[k], works[k], buffers[k], stats[k])
        diverged[k] = d
        loop_cycles[k] = c
        for a in range(x.shape[0]):
            x_end[k, a] = x[a]
