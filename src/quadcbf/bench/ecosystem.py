"""Benchmarks of the integrations: Navigate env steps per second (one env, a vector env of 64, with and
without the shield) beside RotorPy's Gymnasium quadrotor env at the same simulated time per step, and one
MuJoCo physics step beside ours.

``ecosystem_benchmark(quick, say)`` returns (results, skipped). RotorPy's env (rotorpy.learning.QuadrotorEnv)
needs torch, roma, torchdiffeq and stable-baselines3 (extra ``[bench-rl]``); without them the row is skipped
with the reason, and RotorPy's ``Multirotor.step`` over the same 0.02 s in its velocity-command mode (the
physics and control its env step runs for one vehicle, without the env's reward and bookkeeping) is
measured instead, labelled a proxy.
Targets: one env >= 20x RotorPy's, the shielded vector env of 64 >= 200,000 control ticks/s.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from quadcbf.bench import peers
from quadcbf.bench.timing import summarize

VEC_ENVS = 64
ACTION_REPEAT = 10
STEP_S = ACTION_REPEAT / 500.0  # simulated time per env step
SINGLE_TARGET_RATIO = 20.0
VEC_TARGET_TICKS_S = 200_000.0


def _rate(fn, seconds: float, repeats: int, per_call: float) -> dict:
    """Calls of fn per second x per_call, as a summary over ``repeats`` windows of ``seconds``."""
    rates = []
    for _ in range(repeats):
        n, start = 0, time.perf_counter()
        while (elapsed := time.perf_counter() - start) < seconds:
            fn()
            n += 1
        rates.append(n * per_call / elapsed)
    return summarize(rates, "1/s")


def _single_env(shield: str | None, seconds: float, repeats: int) -> dict:
    import gymnasium as gym

    import quadcbf.envs  # noqa: F401

    env = gym.make("quadcbf/Navigate-v0", shield=shield)
    env.reset(seed=0)
    action = np.zeros(3, dtype=np.float32)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    step()
    return _rate(step, seconds, repeats, 1.0)


def _vector_env(shield: str | None, seconds: float, repeats: int, threads: bool = False) -> dict:
    import gymnasium as gym

    import quadcbf.envs  # noqa: F401

    env = gym.make_vec("quadcbf/Navigate-v0", num_envs=VEC_ENVS, vectorization_mode="vector_entry_point",
                       shield=shield, threads=threads)
    env.reset(seed=0)
    actions = np.zeros((VEC_ENVS, 3), dtype=np.float32)
    env.step(actions)
    return _rate(lambda: env.step(actions), seconds, repeats, float(VEC_ENVS))


def _rotorpy_env(seconds: float, repeats: int) -> dict:
    """RotorPy's own Gymnasium env, one vehicle, velocity commands, 0.02 s per step (sim_rate 50 Hz)."""
    from rotorpy.learning.quadrotor_environments import QuadrotorEnv

    init = {"x": np.zeros((1, 3)), "v": np.zeros((1, 3)), "q": np.array([[0.0, 0.0, 0.0, 1.0]]),
            "w": np.zeros((1, 3)), "wind": np.zeros((1, 3)), "rotor_speeds": np.full((1, 4), 1788.53)}
    env = QuadrotorEnv(1, init, control_mode="cmd_vel", sim_rate=round(1.0 / STEP_S), max_time=1e6)
    env.reset()
    action = np.zeros((1, 3))
    return _rate(lambda: env.step(action), seconds, repeats, 1.0)


def _rotorpy_proxy(seconds: float, repeats: int) -> dict:
    """RotorPy's Multirotor.step over 0.02 s with a commanded velocity (its env step's physics and control)."""
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    vehicle = Multirotor(quad_params, control_abstraction="cmd_vel")
    state0 = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
              "wind": np.zeros(3), "rotor_speeds": np.full(4, 1788.53)}
    holder = {"state": dict(state0)}
    control = {"cmd_v": np.zeros(3), "cmd_motor_speeds": np.zeros(4), "cmd_thrust": 0.0, "cmd_moment": np.zeros(3),
               "cmd_q": np.array([0.0, 0.0, 0.0, 1.0]), "cmd_w": np.zeros(3), "cmd_acc": np.zeros(3),
               "cmd_motor_thrusts": np.zeros(4)}

    def step() -> None:
        holder["state"] = vehicle.step(holder["state"], control, STEP_S)
    step()
    return _rate(step, seconds, repeats, 1.0)


def _per_step_us(fn, number: int, repeats: int) -> dict:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        samples.append((time.perf_counter() - start) / number * 1e6)
    return summarize(samples, "us")


def _physics_steps(number: int, repeats: int) -> dict:
    """One physics step (2 ms, hover command) of each engine, through the PhysicsBackend interface."""
    from quadcbf.dynamics.backend import EmbeddedBackend
    from quadcbf.integrations.mujoco_backend import MujocoBackend
    from quadcbf.scenarios.loader import load_scenario
    from quadcbf.simulation.runner import simulate

    scenario = load_scenario("sec6_two_spheres")
    x0 = np.zeros(22)
    x0[0:3], x0[6:15] = (0.0, 0.0, 1.0), np.eye(3).reshape(9)
    w = scenario.true_vehicle.hover_rotor_speeds_rad_s
    x0[18:22] = w
    out: dict[str, Any] = {}
    embedded = EmbeddedBackend(scenario.true_vehicle)
    embedded.reset(x0)
    embedded.step(w, 0.002)
    out["embedded_backend_us"] = _per_step_us(lambda: embedded.step(w, 0.002), number, repeats)
    mj = MujocoBackend.for_scenario(scenario)
    mj.reset(x0)
    out["mujoco_backend_us"] = _per_step_us(lambda: mj.step(w, 0.002), number, repeats)
    import mujoco

    out["mj_step_us"] = _per_step_us(lambda: mujoco.mj_step(mj.model, mj.data), number, repeats)
    log = simulate(scenario, "none")
    out["compiled_tick_us"] = log.meta["loop_time_s"] / len(log.time_s) * 1e6  # the whole tick, in the njit loop
    flights = []
    for _ in range(max(1, repeats // 3)):
        start = time.perf_counter()
        simulate(scenario, "none", backend="mujoco")
        flights.append(time.perf_counter() - start)
    out["mujoco_flight_s"] = summarize(flights, "s")
    out["flight_sim_s"] = scenario.duration_s
    return out


def ecosystem_benchmark(quick: bool, say=lambda message: None) -> tuple[dict, list[dict]]:
    """The env and MuJoCo rows, and the skipped ones with their reasons (module docstring)."""
    seconds, repeats = (0.5, 2) if quick else (3.0, 5)
    out: dict[str, Any] = {"step_s": STEP_S, "action_repeat": ACTION_REPEAT, "vec_envs": VEC_ENVS, "env": {}}
    skipped: list[dict] = []

    def attempt(what: str, peer: str | None, fn):
        """fn(), or None and a skip record: a missing peer with the suite's reason (peers.load), anything else
        (an extra not installed, RotorPy's env without torch) with its exception, not charged to a peer."""
        reason = peers.load(peer)[1] if peer else None
        if reason is None:
            try:
                return fn()
            except Exception as exc:  # a missing engine or part of a peer is a skipped row, never a failed run
                reason, peer = f"{type(exc).__name__}: {exc}", None
        skipped.append({"what": what, "peer": peer, "reason": reason})
        say(f"skipped {what}: {reason}")
        return None

    for shield in (None, "c3bf"):
        key = "shield" if shield else "no_shield"
        say(f"env: one Navigate env, {key}")
        out["env"][f"single_{key}"] = attempt(f"env.single_{key}", None,
                                              lambda s=shield: _single_env(s, seconds, repeats))
        say(f"env: vector env of {VEC_ENVS}, {key}")
        out["env"][f"vec_{key}"] = attempt(f"env.vec_{key}", None,
                                           lambda s=shield: _vector_env(s, seconds, repeats))
    say(f"env: vector env of {VEC_ENVS}, shield, numba threads")
    out["env"]["vec_shield_threads"] = attempt("env.vec_shield_threads", None,
                                               lambda: _vector_env("c3bf", seconds, repeats, threads=True))
    say("env: RotorPy's Gymnasium env")
    out["env"]["rotorpy_env"] = attempt("env.rotorpy_env", "rotorpy", lambda: _rotorpy_env(seconds, repeats))
    out["env"]["rotorpy_proxy"] = None
    if out["env"]["rotorpy_env"] is None:
        say("env: RotorPy Multirotor.step proxy")
        out["env"]["rotorpy_proxy"] = attempt("env.rotorpy_proxy", "rotorpy",
                                              lambda: _rotorpy_proxy(seconds, repeats))
    say("physics: one step, embedded and MuJoCo")
    out["physics"] = attempt("physics.mujoco", None, lambda: _physics_steps(200 if quick else 5000, repeats))
    out["targets"] = ecosystem_targets(out)
    return out, skipped


def _median(entry: dict | None) -> float | None:
    return None if entry is None else float(entry["median"])


def ecosystem_targets(out: dict) -> list[dict]:
    env = out["env"]
    single = _median(env.get("single_no_shield"))
    peer = _median(env.get("rotorpy_env")) or _median(env.get("rotorpy_proxy"))
    peer_name = "RotorPy env" if env.get("rotorpy_env") else "RotorPy Multirotor.step proxy"
    ratio = single / peer if single and peer else None
    vec = max(_median(env.get("vec_shield")) or 0.0, _median(env.get("vec_shield_threads")) or 0.0) or None
    ticks = vec * out["action_repeat"] if vec else None
    return [{"name": f"one env >= {SINGLE_TARGET_RATIO:g}x {peer_name} (env steps/s)", "value": ratio,
             "target": SINGLE_TARGET_RATIO, "met": None if ratio is None else ratio >= SINGLE_TARGET_RATIO},
            {"name": f"vector env of {out['vec_envs']} with shield >= {VEC_TARGET_TICKS_S:,.0f} control ticks/s",
             "value": ticks, "target": VEC_TARGET_TICKS_S,
             "met": None if ticks is None else ticks >= VEC_TARGET_TICKS_S}]


def _n(x: float | None) -> str:
    return "-" if x is None else f"{x:,.0f}" if abs(x) >= 100 else f"{x:.3g}"


def format_ecosystem(results: dict) -> list[str]:
    """Markdown lines of the ecosystem section (empty when it was not run)."""
    out = results.get("ecosystem")
    if not out:
        return []
    env = out["env"]
    lines = [f"### Gymnasium env steps per second ({out['step_s']:g} s simulated per step, "
             f"{out['action_repeat']} control ticks)", "", "| env | env steps/s | control ticks/s |", "|---|---|---|"]
    labels = (("single_no_shield", "quadcbf Navigate, one env, no shield"),
              ("single_shield", "quadcbf Navigate, one env, C3BF shield"),
              ("vec_no_shield", f"quadcbf Navigate, vector env of {out['vec_envs']}, no shield"),
              ("vec_shield", f"quadcbf Navigate, vector env of {out['vec_envs']}, C3BF shield"),
              ("vec_shield_threads", f"quadcbf Navigate, vector env of {out['vec_envs']}, C3BF shield, threads=True"),
              ("rotorpy_env", "RotorPy QuadrotorEnv, one env (cmd_vel)"),
              ("rotorpy_proxy", "RotorPy Multirotor.step, 0.02 s, cmd_vel (proxy: its env could not run)"))
    for key, label in labels:
        m = _median(env.get(key))
        ticks = m * out["action_repeat"] if m is not None and key.startswith(("single", "vec")) else None
        lines.append(f"| {label} | {_n(m)} | {_n(ticks)} |")
    phys = out.get("physics")
    if phys:
        lines += ["", "### One physics step (2 ms), embedded and MuJoCo", "", "| engine | us per step |", "|---|---|",
                  f"| embedded RK4, through the PhysicsBackend interface | "
                  f"{_n(_median(phys['embedded_backend_us']))} |",
                  f"| MuJoCo RK4 (generated MJCF), through the PhysicsBackend interface | "
                  f"{_n(_median(phys['mujoco_backend_us']))} |",
                  f"| MuJoCo mj_step alone | {_n(_median(phys['mj_step_us']))} |",
                  f"| quadcbf compiled loop, a whole tick (control + physics) | {_n(phys['compiled_tick_us'])} |",
                  "", f"A {phys['flight_sim_s']:g} s flight on MuJoCo (Python loop): "
                  f"{_n(_median(phys['mujoco_flight_s']))} s."]
    closed = (results.get("closed_loop") or {}).get("ours", {}).get("c3bf")
    vec = _median(env.get("vec_shield"))
    if closed and vec:
        loop_ticks = closed["real_time_factor"]["median"] * results["closed_loop"]["rate_hz"]
        lines += ["", f"Same run, for scale: the C3BF closed loop (one flight, compiled) ran {_n(loop_ticks)} ticks/s; "
                      f"the shielded vector env {vec * out['action_repeat'] / loop_ticks:.2f}x that."]
    lines += ["", "| target | value | met |", "|---|---|---|"]
    lines += [f"| {t['name']} | {_n(t['value'])} | {'-' if t['met'] is None else 'yes' if t['met'] else 'NO'} |"
              for t in out["targets"]]
    return [*lines, ""]
