"""A peer of the JAX/MuJoCo generation: crazyflow (utiasDSL) physics steps/s on the CPU, one world and
batches, beside our compiled loop (one vehicle, no filter and C3BF) and our batch kernel, in the same run.

What one step is, on each side (state these, not just the rates, when quoting a ratio):

- crazyflow 0.4: ``Sim(dynamics="first_principles", control="state", integrator="rk4")`` with every
  controller stage at the physics rate (500 Hz): the Mellinger cascade (state -> attitude -> force/torque ->
  rotor RPM), the rotor-command clip, one RK4 step of its first-principles model (rigid body with quaternion,
  first-order nonlinear rotor dynamics, quadratic thrust and torque curves, linear body drag, propeller
  gyroscopic torque) and the floor clip, in float32 (JAX's default; ``float64`` in full mode too), for its
  Crazyflie 2.1 (cf21B_500; its first-principles model has no larger vehicle), a constant hover setpoint.
  No trajectory, obstacles, filter or per-step log. MuJoCo (MJX) holds the scene but is not stepped.
- ours: one tick of the compiled closed loop, Iris, float64: minimum-snap reference, SE(3) controller and
  allocation, RK4 of the rigid body with motor lag and body drag, the per-tick log; with C3BF also the
  barrier rows of 3 spheres and the ground and the QP. The batch is ``fly_many`` on 64 mission flights, no
  filter and C3BF (bench/batch.py's timing), 1 thread and all threads (numba prange); its flights keep no
  per-tick log but make their metrics in the kernel.

crazyflow is run in a child process (``python -P`` on this file: no script directory on its path): it must
set ``SCIPY_ARRAY_API=1`` before scipy is imported (ours already was), and it keeps JAX out of this process.
Its jit compile is timed apart and kept out of the rates: the first two ``step(n)`` calls of each batch size
both trace and compile (the second sees a pytree that differs from the freshly built data's: observed with
0.4.0), so both are warm-up.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

PEER = "crazyflow"
RATE_HZ = 500
DRONE = "cf21B_500"
OUR_BATCH_FLIGHTS = 64
FILTERS = ("none", "c3bf")
WARM_CALLS = 2  # step(n) calls that trace and compile (module docstring)
FULL = {"worlds": (1, 64, 1024), "steps_per_call": 500, "repeats": 5, "dtypes": ("float32", "float64"),
        "flight_s": 5.0, "flight_repeats": 3, "batch_flight_s": 2.0, "timeout_s": 900.0}
QUICK = {"worlds": (1, 64), "steps_per_call": 100, "repeats": 2, "dtypes": ("float32",),
         "flight_s": 1.0, "flight_repeats": 2, "batch_flight_s": 0.5, "timeout_s": 300.0}


def _child(config: dict) -> dict:
    """In the child process: build a crazyflow Sim per batch size, time its WARM_CALLS warm-up step(n) calls
    and then ``repeats`` more; returns raw wall times (the parent summarises them)."""
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    start = time.perf_counter()
    import jax

    if config["dtype"] == "float64":
        jax.config.update("jax_enable_x64", True)
    import crazyflow
    import numpy as np
    from crazyflow import Control, Drone, Dynamics, Sim
    from crazyflow.sim.integration import Integrator

    out: dict[str, Any] = {"import_s": time.perf_counter() - start, "crazyflow": crazyflow.__version__,
                           "jax": jax.__version__, "device": str(jax.devices()[0]), "worlds": {}}
    k = int(config["steps_per_call"])
    for n in config["worlds"]:
        t0 = time.perf_counter()
        sim = Sim(n_worlds=n, n_drones=1, drone=Drone(DRONE), dynamics=Dynamics.first_principles,
                  control=Control.state, integrator=Integrator.rk4, freq=RATE_HZ, state_freq=RATE_HZ,
                  attitude_freq=RATE_HZ, body_rate_freq=RATE_HZ, force_torque_freq=RATE_HZ)
        build = time.perf_counter() - t0
        setpoint = np.zeros((n, 1, 16))
        setpoint[..., 2], setpoint[..., 12] = 1.0, 1.0  # hover at 1 m, identity quaternion (x, y, z, w)
        sim.state_control(setpoint)
        walls = []
        for _ in range(int(config["repeats"]) + WARM_CALLS):
            t0 = time.perf_counter()
            sim.step(k)
            jax.block_until_ready(sim.data)
            walls.append(time.perf_counter() - t0)
        z = np.asarray(sim.data.states.pos[..., 2])
        out["worlds"][str(n)] = {"build_s": build, "warm_up_s": walls[:WARM_CALLS],
                                 "walls_s": walls[WARM_CALLS:],
                                 "steps_done": int(np.asarray(sim.data.core.steps).ravel()[0]),
                                 "z_m": [float(z.min()), float(z.max())],
                                 "dtype": str(sim.data.states.pos.dtype)}
    return out


def run_child(worlds: tuple[int, ...], steps_per_call: int, repeats: int, dtype: str, timeout_s: float) -> dict:
    """The child's results, or RuntimeError with the end of its stderr."""
    config = {"worlds": list(worlds), "steps_per_call": steps_per_call, "repeats": repeats, "dtype": dtype}
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "SCIPY_ARRAY_API": "1"}
    command = [sys.executable, "-P", os.path.abspath(__file__), json.dumps(config)]
    with tempfile.TemporaryDirectory(prefix="quadcbf-crazyflow-") as cwd:  # MuJoCo writes MUJOCO_LOG.TXT there
        proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s, env=env, cwd=cwd,
                              check=False)
    lines = [line for line in proc.stdout.splitlines() if line.startswith("{")]
    if proc.returncode != 0 or not lines:
        tail = " | ".join(proc.stderr.strip().splitlines()[-3:])
        raise RuntimeError(f"crazyflow child exited {proc.returncode}: {tail or 'no output'}")
    return json.loads(lines[-1])


def _peer_rates(child: dict, steps_per_call: int) -> dict:
    import numpy as np

    from quadcbf.bench.timing import summarize

    out: dict[str, Any] = {key: child[key] for key in ("import_s", "crazyflow", "jax", "device")}
    out["worlds"] = {}
    for n, entry in child["worlds"].items():
        rates = [int(n) * steps_per_call / wall for wall in entry["walls_s"]]
        steady = float(np.median(entry["walls_s"]))
        out["worlds"][n] = {"vehicle_steps_per_s": summarize(rates, "1/s"), "dtype": entry["dtype"],
                            "build_s": entry["build_s"], "warm_up_s": sum(entry["warm_up_s"]),
                            "jit_s": max(sum(entry["warm_up_s"]) - WARM_CALLS * steady, 0.0),
                            "steps_done": entry["steps_done"], "z_m": entry["z_m"]}
    return out


def _ours(plan: dict, say: Callable[[str], None]) -> dict:
    """Our comparable figures: the compiled loop of one vehicle, and fly_many on 64 mission flights on 1 and on
    all numba threads (bench/batch.py), each without a filter and with C3BF."""
    from dataclasses import replace

    from quadcbf.bench import ours
    from quadcbf.bench.batch import _threads
    from quadcbf.bench.cases import mission_scenario
    from quadcbf.campaigns.chunk import warm_up
    from quadcbf.safety.config import SafetyConfig

    out: dict[str, Any] = {"single": {}}
    for name in FILTERS:
        say(f"crazyflow peer: ours, one vehicle, filter {name}")
        ours.closed_loop(name, 0.1, 1)  # numba's compile or cache load, kept out of the figures
        loop = ours.closed_loop(name, plan["flight_s"], plan["flight_repeats"])["loop_real_time_factor"]
        out["single"][name] = {k: (v * RATE_HZ if k in ("median", "min", "max", "q1", "q3") else v)
                               for k, v in loop.items()} | {"unit": "1/s"}
    warm_up()
    cores = os.cpu_count() or 1
    batch: dict[str, Any] = {"flights": OUR_BATCH_FLIGHTS, "flight_s": plan["batch_flight_s"], "cores": cores}
    for name in FILTERS:
        say(f"crazyflow peer: ours, fly_many on {OUR_BATCH_FLIGHTS} flights, filter {name}")
        scenario = replace(mission_scenario(plan["batch_flight_s"]), safety=SafetyConfig(filter=name))
        steps = OUR_BATCH_FLIGHTS * int(round(scenario.duration_s * scenario.physics_hz))
        batch[name] = {}
        for key, threads in (("one_thread", 1), ("all_threads", cores)):
            timed = _threads([scenario] * OUR_BATCH_FLIGHTS, threads)
            batch[name][key] = {"wall": steps / timed["wall_s"], "kernel": steps / timed["kernel_s"]}
    out["batch"] = batch
    return out


def crazyflow_benchmark(quick: bool, say: Callable[[str], None] = lambda message: None) -> tuple[dict, list[dict]]:
    """(results, skipped): crazyflow's rates per batch size and dtype beside ours, or why it was not run."""
    from quadcbf.bench import peers

    plan = QUICK if quick else FULL
    out: dict[str, Any] = {"measured": False, "reason": None, "rate_hz": RATE_HZ, "drone": DRONE,
                           "steps_per_call": plan["steps_per_call"], "repeats": plan["repeats"],
                           "worlds": list(plan["worlds"]), "peer": {}, "ours": None}
    reason = peers.load(PEER)[1]
    try:
        if reason is None:
            for dtype in plan["dtypes"]:
                say(f"crazyflow peer: {dtype}, worlds {', '.join(map(str, plan['worlds']))} (child process)")
                child = run_child(plan["worlds"], plan["steps_per_call"], plan["repeats"], dtype, plan["timeout_s"])
                out["peer"][dtype] = _peer_rates(child, plan["steps_per_call"])
    except (RuntimeError, subprocess.TimeoutExpired, ValueError, KeyError) as exc:
        reason = f"crazyflow failed: {type(exc).__name__}: {exc}"
    if reason is not None:
        say(f"skipped crazyflow: {reason}")
        out["reason"] = reason
        return out, [{"what": "crazyflow", "peer": PEER, "reason": reason}]
    out["ours"] = _ours(plan, say)
    out["measured"] = True
    return out, []


if __name__ == "__main__":  # the child process (run_child)
    print(json.dumps(_child(json.loads(sys.argv[1]))), flush=True)
