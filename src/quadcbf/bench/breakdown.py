"""Per-tick cost breakdown of the closed loop: each part of a control tick timed alone in a compiled loop
over the logged inputs of the benchmark mission (C3BF, 3 spheres, 500 Hz), in ns per control tick, with an
estimate of its floating-point operations beside it.

FLOP_ESTIMATES were counted by hand from the kernels' sources (docs/benchmarks.md, "Physical limit"): each
add, subtract, multiply, divide or fused multiply-add counts 1 (an FMA 2), a sqrt 1, a trigonometric or
exponential call 20; loops at their trip counts for this mission (3 obstacles + the ground row, 1 physics
step per tick, the perfect estimator, no wind). ``other`` is the rest of the measured tick: guidance,
nominal velocity, integral, known obstacles, the divergence check, the loop's own bookkeeping.
"""

from __future__ import annotations

import numpy as np

from quadcbf.bench.cases import mission_scenario
from quadcbf.bench.tick_kernels import (
    controller_cycles,
    dynamics_cycles,
    logging_cycles,
    qp_cycles,
    rows_cycles,
    world_cycles,
)
from quadcbf.bench.timing import summarize
from quadcbf.control.geometric import REF_ACC
from quadcbf.dynamics.rigid_body import rk4_scratch
from quadcbf.dynamics.state import STATE_SIZE
from quadcbf.safety.qp import qp_workspace
from quadcbf.safety.rows import velocity_rows
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.log import CMD_ROTOR_SPEEDS, CMD_V_CMD, CMD_V_NOM
from quadcbf.simulation.runner import prepare, simulate

FLOP_ESTIMATES = {
    "dynamics": 900,  # RK4: 4 x state_derivative_into (~150: thrusts, drag R^T v, R f, R hat(w), J w, w x J w,
    # J^-1) + 3 stage sums (22 x 2) + the final sum (22 x 5) + orthonormalize (~60)
    "controller": 550,  # F_d with drag feed-forward (~110), flatness attitude and its rates (~250), e_R, e_W,
    # R^T Rd W_d and its derivative (~80), moments (~50), allocation and sqrt per rotor (~40)
    "rows": 520,  # per sphere ~130 (relative state, cone h and gradient with its sqrt, projection, row) x 3,
    # + the ground row (~30)
    "qp": 200,  # active-set projection, 3 variables, 4 rows + box: ~2 iterations of a small KKT solve
    "estimator_disturbances": 0,  # perfect estimator (a copy), no wind, no pushes, no delay: memory only
    "logging": 0,  # 71 stores a tick (state, estimate, wind, command row)
}
PARTS = ("dynamics", "controller", "rows", "qp", "estimator_disturbances", "logging")


def _ns(fn, n: int, repeats: int, per_tick: float, rate: float) -> dict:
    fn(1)  # load / compile and warm up
    samples = [fn(n)[0] / rate / n * per_tick * 1e9 for _ in range(repeats)]
    return summarize(samples, "ns/tick")


def tick_breakdown(flight_s: float, calls: int, repeats: int) -> dict:
    """ns per control tick of every part (PARTS), the whole compiled tick, and the flop estimates."""
    scenario = mission_scenario(flight_s)
    log = simulate(scenario, "c3bf")
    prep = prepare(scenario)
    inp, work = prep.inputs, prep.work
    rate = cycles_per_second()
    states, estimates, refs, cmds = log.state, log.estimate, log.reference, log.command
    rotor = np.ascontiguousarray(cmds[:, CMD_ROTOR_SPEEDS:CMD_ROTOR_SPEEDS + 4])
    v_cmd = np.ascontiguousarray(cmds[:, CMD_V_CMD:CMD_V_CMD + 3])
    v_nom = np.ascontiguousarray(cmds[:, CMD_V_NOM:CMD_V_NOM + 3])
    kv_over_m = scenario.gains.k_velocity / inp.vehicle.mass_kg
    fp = inp.filter
    built = [velocity_rows(estimates[k], log.time_s[k], refs[k, REF_ACC:REF_ACC + 3], inp.obstacles, fp, kv_over_m)
             for k in range(len(states))]
    Gs = np.ascontiguousarray(np.stack([g for g, _, _, _ in built]))
    bs = np.ascontiguousarray(np.stack([b for _, b, _, _ in built]))
    lo, hi = np.full(3, -fp.v_max_m_s), np.full(3, fp.v_max_m_s)
    substeps, dt = inp.substeps, inp.dt_control_s / inp.substeps
    gust, x_hat, force, torque = np.zeros(3), np.zeros(22), np.zeros(3), np.zeros(3)
    logs = (np.zeros((256, 22)), np.zeros((256, 22)), np.zeros((256, cmds.shape[1])), np.zeros((256, 3)))
    rk4 = (np.zeros(STATE_SIZE), rk4_scratch(), np.zeros(4))
    rows = velocity_rows(estimates[0], 0.0, refs[0, REF_ACC:REF_ACC + 3], inp.obstacles, fp, kv_over_m)
    qp = (np.zeros(3), qp_workspace(Gs.shape[1], 3))
    timers = {
        "dynamics": (lambda n: dynamics_cycles(states, rotor, dt, inp.plant, work.forcing, *rk4, n), substeps),
        "controller": (lambda n: controller_cycles(estimates, refs, v_cmd, inp.gains, inp.vehicle, np.zeros(4),
                                                   np.zeros(4), n), 1.0),
        "rows": (lambda n: rows_cycles(estimates, refs, inp.obstacles, fp, kv_over_m, *rows, n), 1.0),
        "qp": (lambda n: qp_cycles(v_nom, Gs, bs, lo, hi, fp.slack_weight, *qp, n), 1.0),
        "estimator_disturbances": (lambda n: world_cycles(
            states, work.estimator[0], inp.estimator, work.turbulence, inp.turbulence, inp.wind_seed,
            inp.wind_mean_world, inp.ground_z_m, inp.pushes, dt, gust, x_hat, force, torque, work.delay,
            inp.delay_steps, substeps, inp.x0[18:22], n), 1.0),
        "logging": (lambda n: logging_cycles(states, cmds, *logs, n), 1.0),
    }
    parts = {name: _ns(fn, calls, repeats, per_tick, rate) for name, (fn, per_tick) in timers.items()}
    loops = [simulate(scenario, "c3bf").meta["loop_time_s"] / len(states) * 1e9 for _ in range(repeats)]
    tick = summarize(loops, "ns/tick")
    other = tick["median"] - sum(p["median"] for p in parts.values())
    flops = sum(FLOP_ESTIMATES.values())
    return {"flight_s": flight_s, "calls": calls, "parts": parts, "tick": tick, "other_ns": other,
            "flops": dict(FLOP_ESTIMATES), "flops_per_tick": flops,
            "gflops_achieved": flops / tick["median"]}
