"""The batch benchmark: many C3BF flights of the closed-loop mission (3 obstacles, 500 Hz) through
``campaigns.chunk.fly_many``, on one thread, on every thread (numba prange over the flights) and on one
process per core (each a one-thread fly_many over its share), in the same run.

Vehicle-steps are physics steps of one vehicle; rates are per second of wall time of the whole call (records
built, flown, metrics made), and, for the threads, of the compiled parallel call alone (``kernel``). Over
``rounds`` rounds the 1-thread and all-thread passes alternate, and each speed-up is the median of the rounds'
own ratios: a ratio of two passes a second apart, not of passes the machine's other work may have slowed
unequally (this 2-core machine's speed changes for minutes at a time).
"""

from __future__ import annotations

import multiprocessing
import os
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from quadcbf.bench.cases import mission_scenario


def _worker_init() -> None:
    import numba

    numba.set_num_threads(1)
    from quadcbf.campaigns.chunk import fly_many

    fly_many([mission_scenario(0.05)])  # load the kernels before the timed work


def _fly_share(scenarios: list) -> int:
    from quadcbf.campaigns.chunk import fly_many

    return sum(isinstance(r, dict) for r in fly_many(scenarios))


def _threads(scenarios: list, threads: int) -> dict[str, Any]:
    import numba

    from quadcbf.campaigns.chunk import fly_many
    from quadcbf.simulation import batch

    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    kernel: list[float] = []
    original = batch.fly_batch

    def timed(*args):
        start = time.perf_counter()
        original(*args)
        kernel.append(time.perf_counter() - start)

    batch.fly_batch = timed
    try:
        start = time.perf_counter()
        results = fly_many(scenarios)
        wall = time.perf_counter() - start
    finally:
        batch.fly_batch = original
        numba.set_num_threads(previous)
    assert all(isinstance(r, dict) for r in results)
    return {"threads": threads, "wall_s": wall, "kernel_s": sum(kernel)}


def _processes(scenarios: list, workers: int, rounds: int) -> dict[str, Any]:
    context = multiprocessing.get_context("spawn")
    shares = [scenarios[i::workers] for i in range(workers)]
    walls = []
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init) as pool:
        list(pool.map(_fly_share, [[mission_scenario(0.05)]] * workers))  # every worker started and warm
        for _ in range(rounds):
            start = time.perf_counter()
            flown = sum(pool.map(_fly_share, shares))
            walls.append(time.perf_counter() - start)
            assert flown == len(scenarios)
    return {"processes": workers, "wall_s": statistics.median(walls), "walls_s": walls}


def _median_pass(passes: list[dict[str, Any]]) -> dict[str, Any]:
    """One entry for the rounds' passes: the median wall and kernel seconds (and every pass's)."""
    return {"threads": passes[0]["threads"], "wall_s": statistics.median(p["wall_s"] for p in passes),
            "kernel_s": statistics.median(p["kernel_s"] for p in passes), "walls_s": [p["wall_s"] for p in passes]}


def batch_benchmark(flights: int, flight_s: float, processes: bool = True, rounds: int = 1) -> dict[str, Any]:
    """Vehicle-steps/s of ``flights`` C3BF mission flights of ``flight_s`` each: 1 thread, all threads, all
    processes (unless ``processes`` is False: quick mode, where starting them would dominate), and the ratios
    to the 1-thread figure, over ``rounds`` alternating rounds (module docstring)."""
    from quadcbf.campaigns.chunk import warm_up

    warm_up()
    cores = os.cpu_count() or 1
    scenarios = [mission_scenario(flight_s) for _ in range(flights)]
    steps = sum(int(round(sc.duration_s * sc.physics_hz)) for sc in scenarios)
    ones, everys = [], []
    for _ in range(rounds):
        ones.append(_threads(scenarios, 1))
        everys.append(_threads(scenarios, cores))
    one, every = _median_pass(ones), _median_pass(everys)
    procs = _processes(scenarios, cores, rounds) if processes else None
    for entry in (one, every, procs):
        if entry is not None:
            entry["vehicle_steps_per_s"] = steps / entry["wall_s"]
    for entry in (one, every):
        entry["kernel_vehicle_steps_per_s"] = steps / entry["kernel_s"]
    best = None if procs is None else "threads (prange)" if every["wall_s"] <= procs["wall_s"] else "processes"
    pairs = list(zip(ones, everys, strict=True))
    return {"flights": flights, "flight_s": flight_s, "steps": steps, "cores": cores, "rounds": rounds,
            "one_thread": one, "all_threads": every, "all_processes": procs,
            "threads_speedup": statistics.median(o["wall_s"] / e["wall_s"] for o, e in pairs),
            "processes_speedup": one["wall_s"] / procs["wall_s"] if procs else None,
            "kernel_speedup": statistics.median(o["kernel_s"] / e["kernel_s"] for o, e in pairs),
            "faster": best}
