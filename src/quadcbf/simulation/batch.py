"""Many flights in one compiled call: ``simulate_many(scenarios)`` flies metrics-only flights (the streamed
metrics of simulation/streamed_metrics.py) with numba's ``prange`` over the flights, on every thread numba
has (``numba.set_num_threads`` chooses how many), each flight on its own records.

Flights are grouped by the numba types of their records (a typed list holds one type); almost every
flight of a campaign shares one group. A flight that cannot be built (a bad scenario, a flight too long)
is its exception in the result and never reaches the kernel; one that diverges is its FlightDivergedError
after the kernel, which flew the others to the end. A kernel that raises (an ArithmeticError of numbers that
overflowed) loses only its group's batch: those flights are then flown one by one with fresh records, so
each gets its own result or exception. Results equal ``simulate_metrics`` flight by flight, bit for bit but
the timing metrics (tests/test_batch.py): each flight's arithmetic is the same sequential code, whichever
thread runs it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numba
import numpy as np
from numba import typed

from quadcbf.dynamics.state import STATE_SIZE
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.loop import fly_batch
from quadcbf.simulation.runner import PreparedFlight, finish, prepare, simulate_metrics


def _alone(scenario: Scenario) -> dict | Exception:
    try:
        return simulate_metrics(scenario)
    except Exception as exc:
        return exc


def _signature(value: object) -> object:
    """What decides ``value``'s numba type, cheaply: arrays by dtype, dimensions, layout (C before F, as
    numba maps the flags) and writability, tuples (the records) field by field, Python scalars by their
    class. At least as fine as ``numba.typeof`` (flights with equal signatures have equal types), at a
    fortieth of its cost per flight; anything else falls back to ``numba.typeof`` itself."""
    cls = type(value)
    if cls is float or cls is int or cls is bool:  # the records' scalars: the commonest leaves first
        return cls
    if isinstance(value, np.ndarray):
        flags = value.flags
        layout = "C" if flags.c_contiguous else "F" if flags.f_contiguous else "A"
        return value.dtype, value.ndim, layout, flags.writeable, flags.aligned
    if isinstance(value, tuple):
        return cls, tuple([_signature(v) for v in value])
    if isinstance(value, (bool, int, float, np.generic)):
        return cls
    return numba.typeof(value)


def _group_key(prep: PreparedFlight) -> tuple:
    return tuple(_signature(r) for r in (prep.inputs, prep.work, prep.buffers, prep.stats))


def _fly_group(preps: list[PreparedFlight], counter_rate: float) -> list[dict | Exception] | None:
    """The group flown in one parallel call; None if the kernel raised (the caller flies them alone)."""
    n = len(preps)
    diverged, loop_cycles = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    x_end = np.zeros((n, STATE_SIZE))
    lists = [typed.List([getattr(p, name) for p in preps]) for name in ("inputs", "work", "buffers", "stats")]
    previous = numba.get_parallel_chunksize()
    numba.set_parallel_chunksize(1)  # flights differ in length: hand them out one at a time
    start = time.perf_counter()
    try:
        fly_batch(*lists, diverged, loop_cycles, x_end)
    except Exception:
        return None
    finally:
        numba.set_parallel_chunksize(previous)
    wall = time.perf_counter() - start
    out: list[dict | Exception] = []
    for i, prep in enumerate(preps):
        try:
            out.append(finish(prep, int(diverged[i]), loop_cycles[i] / counter_rate, x_end[i], wall, counter_rate))
        except Exception as exc:
            out.append(exc)
    return out


def simulate_many(scenarios: Sequence[Scenario]) -> list[dict | Exception]:
    """Each scenario's metrics dict (``simulate_metrics``), or the exception its flight raised, in order.

    The flights fly in one compiled call per group, in parallel over numba's threads; a flight's
    ``wall_time_s`` is its group's whole call, ``loop_time_s`` its own loop."""
    out: list[dict | Exception | None] = [None] * len(scenarios)
    groups: dict[tuple, list[int]] = {}
    preps: dict[int, PreparedFlight] = {}
    for i, scenario in enumerate(scenarios):
        try:
            prep = prepare(scenario, streamed=True)
        except Exception as exc:
            out[i] = exc
            continue
        if prep is None:  # not a compiled metrics-only flight: flown with its log
            out[i] = _alone(scenario)
            continue
        preps[i] = prep
        groups.setdefault(_group_key(prep), []).append(i)
    counter_rate = cycles_per_second()
    for members in groups.values():
        results = _fly_group([preps[i] for i in members], counter_rate)
        for j, i in enumerate(members):
            out[i] = results[j] if results is not None else _alone(scenarios[i])
    return out  # type: ignore[return-value]
