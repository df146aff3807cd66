"""The same flight loop in Python, with a plug-in safety filter and physics back-end.

Used for any solver that is not compiled (OSQP), a user's own filter, or another physics
engine. It calls the compiled controller kernels, so with the built-in filter and back-end it
reproduces the compiled loop (tests check this to round-off).
"""

from __future__ import annotations

import time

import numpy as np

from quadcbf.control.allocation import thrusts_to_rotor_speeds
from quadcbf.control.geometric import REF_ACC, control_step, nominal_velocity
from quadcbf.dynamics.backend import EmbeddedBackend, PhysicsBackend
from quadcbf.dynamics.rigid_body import rk4_step
from quadcbf.safety.filters import SafetyFilter
from quadcbf.simulation.log import write_command
from quadcbf.simulation.loop import state_is_sane
from quadcbf.vehicle import VehicleArrays


def warm_up(x0: np.ndarray, ref_table: np.ndarray, dt_phys: float, veh: VehicleArrays, gains: np.ndarray,
            backend: PhysicsBackend, command_row: np.ndarray) -> None:
    """Call each compiled kernel of the loop once, outside the timed flight (their first call loads them).

    The kernels are pure functions, so this changes nothing; the filter and a foreign back-end are not
    called (they may keep state).
    """
    v_nom = nominal_velocity(x0, ref_table[0], gains)
    rotor_cmd, thrusts, f, M = control_step(x0, ref_table[0], v_nom, gains, veh)
    thrusts_to_rotor_speeds(thrusts, veh)
    write_command(command_row, rotor_cmd, thrusts, f, np.asarray(M), v_nom, v_nom, 0.0, thrusts)
    state_is_sane(x0)
    if isinstance(backend, EmbeddedBackend):
        rk4_step(x0, rotor_cmd, dt_phys, veh)


def fly_plugins(x0: np.ndarray, ref_table: np.ndarray, dt_control: float, substeps: int, veh: VehicleArrays,
                gains: np.ndarray, safety_filter: SafetyFilter | None, backend: PhysicsBackend,
                state_log, command_log, barrier_log, active_log,
                flags_log) -> tuple[np.ndarray, int, float, np.ndarray]:
    """Fly like ``loop.fly``; returns (filter time per tick in us, diverged tick or -1, loop seconds, final state).

    The loop seconds are timed after ``warm_up``, so they leave out the compiled kernels' one-off load;
    a filter's own first call (OSQP's set-up, say) is part of the flight.
    """
    time_us = np.zeros(ref_table.shape[0])
    dt_phys = dt_control / substeps
    warm_up(x0, ref_table, dt_phys, veh, gains, backend, np.zeros_like(command_log[0]))
    start_loop = time.perf_counter()
    backend.reset(x0)
    x = backend.state
    for k in range(ref_table.shape[0]):
        t = k * dt_control
        ref = ref_table[k]
        state_log[k] = x
        v_nom = nominal_velocity(x, ref, gains)
        v_cmd, slack, outcome = v_nom, 0.0, None
        if safety_filter is not None and not safety_filter.rotor_level:
            start = time.perf_counter()
            v_cmd, outcome = safety_filter(t, x, v_nom, ref[REF_ACC:REF_ACC + 3])
            time_us[k] = (time.perf_counter() - start) * 1e6
        rotor_cmd, thrusts, f, M = control_step(x, ref, np.asarray(v_cmd, dtype=float), gains, veh)
        thrusts_nom = thrusts.copy()  # a filter may edit its input in place
        if safety_filter is not None and safety_filter.rotor_level:
            start = time.perf_counter()
            thrusts, outcome = safety_filter(t, x, thrusts, ref[REF_ACC:REF_ACC + 3])
            time_us[k] = (time.perf_counter() - start) * 1e6
            thrusts = np.asarray(thrusts, dtype=float)
            rotor_cmd = thrusts_to_rotor_speeds(thrusts, veh)
            wrench = veh.allocation @ thrusts
            f, M = wrench[0], wrench[1:4]
        if outcome is not None:
            barrier_log[k], active_log[k], flags_log[k], slack = (outcome.barrier, outcome.active,
                                                                  outcome.flags, outcome.slack)
        write_command(command_log[k], rotor_cmd, thrusts, f, np.asarray(M), v_nom, np.asarray(v_cmd, dtype=float),
                      slack, thrusts_nom)
        for _ in range(substeps):
            x = backend.step(rotor_cmd, dt_phys)
        x = np.asarray(x, dtype=float)
        if not state_is_sane(x):
            return time_us, k, time.perf_counter() - start_loop, x
    return time_us, -1, time.perf_counter() - start_loop, x
