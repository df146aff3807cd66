"""Compiled timing loops of each part of a control tick, for the benchmark's per-tick cost breakdown
(bench/breakdown.py). Each replays the logged inputs of a real flight through one part, n times, and returns
(cycle-counter ticks, checksum); the checksum keeps the work live. Each works on its arguments borrowed
(simulation/borrow.py), scratch arrays included, as the flight loop does: the caller allocates them."""

from __future__ import annotations

from numba import njit

from quadcbf.control.geometric import REF_ACC, control_step_into
from quadcbf.disturbances.dryden import turbulence_airspeed, turbulence_step
from quadcbf.disturbances.pushes import push_forcing_into
from quadcbf.dynamics.rigid_body import rk4_step_into
from quadcbf.safety.qp import solve_projection_qp_into
from quadcbf.safety.rows import velocity_rows_into
from quadcbf.sensing.delay import delay_command, delay_push
from quadcbf.sensing.estimator import estimator_tick
from quadcbf.simulation.borrow import borrow
from quadcbf.simulation.clock import cycles
from quadcbf.simulation.log import write_command


@njit(cache=True)
def dynamics_cycles(states, rotor_cmds, dt, plant, forcing, x, scratch, target, n):
    """n RK4 steps (one physics step each) from the logged states with the logged rotor commands, in place on
    the scratch (x (22,), scratch (RK4_SCRATCH_ROWS, 22), target (4,)) as the flight loop steps."""
    states, rotor_cmds, plant, forcing = borrow(states), borrow(rotor_cmds), borrow(plant), borrow(forcing)
    x, scratch, target = borrow(x), borrow(scratch), borrow(target)
    acc = 0.0
    start = cycles()
    for i in range(n):
        k = i % states.shape[0]
        x[:] = states[k]
        rk4_step_into(x, rotor_cmds[k], dt, plant, forcing, scratch, target)
        acc += x[2]
    return cycles() - start, acc


@njit(cache=True)
def controller_cycles(estimates, refs, v_cmds, gains, veh, rotor, thrusts, n):
    """n SE(3) control steps (reference -> rotor commands (4,) and thrusts (4,)) on the logged estimates."""
    estimates, refs, v_cmds, veh = borrow(estimates), borrow(refs), borrow(v_cmds), borrow(veh)
    rotor, thrusts = borrow(rotor), borrow(thrusts)
    acc = 0.0
    start = cycles()
    for i in range(n):
        k = i % estimates.shape[0]
        f, _ = control_step_into(estimates[k], refs[k], v_cmds[k], gains, veh, rotor, thrusts)
        acc += rotor[0] + f
    return cycles() - start, acc


@njit(cache=True)
def rows_cycles(estimates, refs, obstacles, fp, kv_over_m, G, b, h, inside, n):
    """n builds of the velocity filter's barrier rows into G, b, h, inside (as rows.velocity_rows returns them)."""
    estimates, refs, obstacles, fp = borrow(estimates), borrow(refs), borrow(obstacles), borrow(fp)
    G, b, h, inside = borrow(G), borrow(b), borrow(h), borrow(inside)
    acc = 0.0
    start = cycles()
    for i in range(n):
        k = i % estimates.shape[0]
        velocity_rows_into(estimates[k], 0.0, refs[k, REF_ACC:REF_ACC + 3], obstacles, fp, kv_over_m, G, b, h, inside)
        acc += b[0] + G[0, 0] + h[0]
    return cycles() - start, acc


@njit(cache=True)
def qp_cycles(v_noms, Gs, bs, lo, hi, slack_weight, u, work, n):
    """n QP solves on rows built beforehand (Gs (K, r, 3), bs (K, r)) into u, on a qp.qp_workspace."""
    v_noms, Gs, bs, lo, hi, u, work = borrow(v_noms), borrow(Gs), borrow(bs), borrow(lo), borrow(hi), borrow(u), \
        borrow(work)
    acc = 0.0
    start = cycles()
    for i in range(n):
        k = i % v_noms.shape[0]
        _, slack = solve_projection_qp_into(v_noms[k], Gs[k], bs[k], lo, hi, slack_weight, u, work)
        acc += u[0] + slack
    return cycles() - start, acc


@njit(cache=True)
def world_cycles(states, ws, est_params, turb_state, turb_params, seed, mean_wind, ground_z, pushes, dt, gust,
                 x_hat, force, torque, delay, delay_steps, substeps, hover, n):
    """n ticks of the imperfect world: the estimator, the Dryden gust, the pushes and the delay line."""
    states, est_params, turb_state, turb_params = borrow(states), borrow(est_params), borrow(turb_state), \
        borrow(turb_params)
    mean_wind, pushes, gust, x_hat, force, torque = borrow(mean_wind), borrow(pushes), borrow(gust), borrow(x_hat), \
        borrow(force), borrow(torque)
    delay, hover = borrow(delay), borrow(hover)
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
    states, commands, state_log, estimate_log = borrow(states), borrow(commands), borrow(state_log), \
        borrow(estimate_log)
    command_log, wind_log = borrow(command_log), borrow(wind_log)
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
