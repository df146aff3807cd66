"""The compiled flight loop: reference -> nominal velocity -> safety filter -> SE(3) law -> RK4.

One function, compiled with numba, runs a whole flight with the built-in controller, filters
and the active-set QP solver; it writes every logged signal into preallocated arrays. The
control command is held (zero-order hold) over ``substeps`` physics steps.

After every tick the new state is checked (``state_is_sane``): a non-finite or diverged state stops
the flight at once, so a broken flight ends in a clear error, never in NaN metrics.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.control.allocation import thrusts_to_rotor_speeds
from quadcbf.control.geometric import REF_ACC, control_step, nominal_velocity
from quadcbf.dynamics.rigid_body import rk4_step
from quadcbf.safety.config import KIND_C3BF_ROTOR, KIND_NONE
from quadcbf.safety.kernel import rotor_filter, velocity_filter
from quadcbf.simulation.clock import cycles
from quadcbf.simulation.log import write_command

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
def fly(x0, ref_table, dt_control, substeps, veh, gains, obstacles, fp,
        state_log, command_log, barrier_log, active_log, flags_log, cycles_log):
    """Fly len(ref_table) control ticks from state x0.

    Returns (diverged tick, cycles, final state): the first tick after whose physics the state was not
    sane (-1 if none; the flight stops there, its log filled up to that tick), the cycle-counter ticks
    spent in the loop itself (the flight's own time, without numba's dispatch or cache load), and the
    state the loop ended with.
    """
    start = cycles()
    x = x0.copy()
    dt_phys = dt_control / substeps
    kv_over_m = gains[1] / veh.mass_kg
    for k in range(ref_table.shape[0]):
        t = k * dt_control
        ref = ref_table[k]
        state_log[k] = x
        v_nom = nominal_velocity(x, ref, gains)
        v_cmd = v_nom
        slack = 0.0
        if fp.kind != KIND_NONE and fp.kind != KIND_C3BF_ROTOR:
            c0 = cycles()
            v_cmd, slack = velocity_filter(x, t, v_nom, ref[REF_ACC:REF_ACC + 3], obstacles, fp, kv_over_m,
                                           barrier_log[k], active_log[k], flags_log[k])
            cycles_log[k] = cycles() - c0
        rotor_cmd, thrusts, f, M = control_step(x, ref, v_cmd, gains, veh)
        thrusts_nom = thrusts  # rebound (not mutated) by a rotor-level filter
        if fp.kind == KIND_C3BF_ROTOR:
            c0 = cycles()
            thrusts, slack = rotor_filter(x, t, thrusts, obstacles, fp, veh,
                                          barrier_log[k], active_log[k], flags_log[k])
            rotor_cmd = thrusts_to_rotor_speeds(thrusts, veh)
            cycles_log[k] = cycles() - c0
            wrench = np.ascontiguousarray(veh.allocation) @ thrusts
            f = wrench[0]
            M = wrench[1:4].copy()
        write_command(command_log[k], rotor_cmd, thrusts, f, M, v_nom, v_cmd, slack, thrusts_nom)
        for _ in range(substeps):
            x = rk4_step(x, rotor_cmd, dt_phys, veh)
        if not state_is_sane(x):
            return k, cycles() - start, x
    return -1, cycles() - start, x
