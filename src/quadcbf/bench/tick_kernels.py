"""Compiled timing loops of each part of a control tick, for the benchmark's per-tick cost breakdown
(bench/breakdown.py). Each replays the logged inputs of a real flight through one part, n times, and returns
(cycle-counter ticks, checksum); the checksum keeps the work live."""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.control.geometric import REF_ACC, control_step_into
from quadcbf.disturbances.dryden import turbulence_airspeed, turbulence_step
from quadcbf.disturbances.pushes import push_forcing_into
from quadcbf.dynamics.rigid_body import RK4_SCRATCH_ROWS, rk4_step_into
from quadcbf.safety.qp import qp_workspace, solve_projection_qp_into
from quadcbf.safety.rows import velocity_rows, velocity_rows_into
from quadcbf.sensing.delay import delay_command, delay_push
from quadcbf.sensing.estimator import estimator_tick
from quadcbf.simulation.clock import cycles
from quadcbf.simulation.log import write_command


@njit(cache=True)
def dynamics_cycles(states, rotor_cmds, dt, plant, forcing, n):
    """n RK4 steps (one physics step each) from the logged states with the logged rotor commands, in place on
    preallocated scratch as the flight loop steps."""
    acc = 0.0
    x = np.empty(states.shape[1])
    scratch, target = np.empty((RK4_SCRATCH_ROWS, states.shape[1])), np.empty(4)
    start = cycles()
    for i in range(n):
        k = i % states.shape[0]
        x[:] = states[k]
        rk4_step_into(x, rotor_cmds[k], dt, plant, forcing, scratch, target)
        acc += x[2]
    return cycles() - start, acc


@njit(cache=True)
def controller_cycles(estimates, refs, v_cmds, gains, veh, n):
    """n SE(3) control steps (reference -> rotor commands) on the logged estimates."""
    acc = 0.0
    rotor, thrusts = np.empty(4), np.empty(4)
    start = cycles()
    for i in range(n):
        k = i % estimates.shape[0]
        f, _ = control_step_into(estimates[k], refs[k], v_cmds[k], gains, veh, rotor, thrusts)
        acc += rotor[0] + f
    return cycles() - start, acc


@njit(cache=True)
def rows_cycles(estimates, refs, obstacles, fp, kv_over_m, n):
    """n builds of the velocity filter's barrier rows."""
    acc = 0.0
    G, b, h, inside = velocity_rows(estimates[0], 0.0, refs[0, REF_ACC:REF_ACC + 3], obstacles, fp, kv_over_m)
    start = cycles()
    for i in range(n):
        k = i % estimates.shape[0]
        velocity_rows_into(estimates[k], 0.0, refs[k, REF_ACC:REF_ACC + 3], obstacles, fp, kv_over_m, G, b, h, inside)
        acc += b[0] + G[0, 0] + h[0]
    return cycles() - start, acc


@njit(cache=True)
def qp_cycles(v_noms, Gs, bs, lo, hi, slack_weight, n):
    """n QP solves on rows built beforehand (Gs (K, r, 3), bs (K, r))."""
    acc = 0.0
    u = np.empty(v_noms.shape[1])
    floats, flags, indices = qp_workspace(Gs.shape[1], v_noms.shape[1])
    start = cycles()
    for i in range(n):
        k = i % v_noms.shape[0]
        _, slack = solve_projection_qp_into(v_noms[k], Gs[k], bs[k], lo, hi, slack_weight, u, floats, flags, indices)
        acc += u[0] + slack
    return cycles() - start, acc


@njit(cache=True)
def world_cycles(states, ws, est_params, turb_state, turb_params, seed, mean_wind, ground_z, pushes, dt, gust,
                 x_hat, force, torque, delay, delay_steps, substeps, hover, n):
    """n ticks of the imperfect world: the estimator, the Dryden gust, the pushes and the delay line."""
    acc = 0.0
    start = cycles()
    for i in range(n):
        k = i % states.shape[0]
        x = states[k]
        turbulence_step(turb_state, turb_params, seed, k, turbulence_airspeed(mean_wind, x[3:6]), x[2] - ground_z,
                        mean_wind, gust)
        estimator_tick(ws, est_params, k, x, x_hat)
        for j in range(substeps):
            step = k * substeps + j
            push_forcing_into(pushes, step * dt, (step + 1) * dt, force, torque)
            acc += delay_command(delay, step, delay_steps, substeps, hover)[0]
        delay_push(delay, k, x[18:22])
        acc += x_hat[0] + gust[0]
    return cycles() - start, acc


@njit(cache=True)
def logging_cycles(states, commands, state_log, estimate_log, command_log, wind_log, n):
    """n ticks of the per-tick log: state, estimate, wind and the command row written at tick k's rows."""
    start = cycles()
    rows = state_log.shape[0]
    for i in range(n):
        k = i % states.shape[0]
        r = i % rows
        state_log[r] = states[k]
        estimate_log[r] = states[k]
        for a in range(3):
            wind_log[r, a] = states[k, 3 + a]
        c = commands[k]
        write_command(command_log[r], c[0:4], c[4:8], c[8], c[9:12], c[12:15], c[15:18], c[18], c[19:23])
    return cycles() - start, state_log[0, 0] + command_log[0, 0]
