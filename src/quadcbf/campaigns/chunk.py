"""Fly a chunk of a campaign's flights and return their rows: the one function every engine runs.

    run_chunk(spec, flights) -> rows                       # what a worker does with a task
    run_chunk_timed(spec, flights) -> ChunkResult          # the same, with its timing, for the engines

A chunk is built in three steps: ``prepare`` (each flight's inputs and validated Scenario, or its
ScenarioError), ``fly_many`` (Scenarios -> metrics dicts, or the exception a flight raised, in order: the
batch kernel of simulation/batch.py, metrics without a log) and ``flight_row``. Every
failure of one flight (validation, divergence, a metric refusing a non-finite log) is that flight's row
with status "error"; nothing a flight does stops the chunk.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from quadcbf.campaigns.columns import flight_row
from quadcbf.campaigns.flights import FlightInputs, build_scenario, draws, scenario_data
from quadcbf.campaigns.seeding import flight_seed
from quadcbf.campaigns.spec import CampaignSpec, Flight
from quadcbf.safety.config import SafetyConfig
from quadcbf.safety.obstacles import sphere
from quadcbf.scenarios.model import Scenario
from quadcbf.scenarios.validation import ScenarioError
from quadcbf.simulation.batch import simulate_many
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import FlightDivergedError, simulate
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import iris

_WARM: list[float] = []
"""Seconds the first warm_up() of this process took (empty until it ran)."""


class ChunkResult(NamedTuple):
    """A chunk's rows and how long it took in the worker: ``wall_s`` the whole chunk (set-up, flights,
    metrics, rows), ``loop_s`` the compiled flight loops within it, ``warmup_s`` the kernel load that
    preceded it in a fresh worker (0 once warm), ``steps`` the physics steps flown."""

    rows: list[dict[str, Any]]
    wall_s: float
    loop_s: float
    warmup_s: float
    steps: int


def warm_up() -> float:
    """Load (or compile) the flight kernels in this process with one short flight; seconds it took the
    first time, 0 afterwards. Engines call it before a worker's first chunk so rates exclude it.

    It then moves everything alive (the modules, numba's kernels and types: some 150,000 objects) out of
    the cyclic garbage collector's reach with ``gc.freeze()``: they live as long as the process, and each
    full collection during the flights would otherwise walk them all again (about 0.1 s, measured, the
    first chunk's largest cost outside its loops). What they reference is still freed by reference counts."""
    if _WARM:
        return 0.0
    start = time.perf_counter()
    trajectory = MinimumSnap(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]), speed_m_s=1.0)
    scenario = Scenario(name="warm-up", duration_s=0.05, vehicle=iris(), vehicle_radius_m=0.2, trajectory=trajectory,
                        initial_position_m=np.array([0.0, 0.0, 1.0]), obstacles=(sphere((2.0, 0.0, 1.0), 0.3),),
                        safety=SafetyConfig(filter="c3bf"))
    flight_metrics(simulate(scenario))
    simulate_many([scenario])  # the batch kernel (prange over flights) too
    gc.collect()
    gc.freeze()
    _WARM.append(time.perf_counter() - start)
    return _WARM[0]


def prepare(spec: CampaignSpec, flights: Sequence[Flight]) -> list[tuple[FlightInputs, Scenario | Exception]]:
    """Each flight's inputs and Scenario, or the exception that building it raised (its data is then {})."""
    grid = spec.grid
    out: list[tuple[FlightInputs, Scenario | Exception]] = []
    for flight in flights:
        point = grid[flight.grid_point]
        drawn = draws(spec, flight.field, flight.replicate)
        seed = flight_seed(spec.seed, flight.field, flight.replicate)
        data: dict[str, Any] = {}
        try:
            data = scenario_data(spec, point, flight.field, drawn, seed, f"{spec.name}-{flight.index}")
            scenario: Scenario | Exception = build_scenario(spec, FlightInputs(point, drawn, seed, data))
        except Exception as exc:  # the loader's ScenarioError, or an override that cannot be applied
            scenario = exc
        out.append((FlightInputs(point, drawn, seed, data), scenario))
    return out


def fly_many(scenarios: Sequence[Scenario]) -> list[dict[str, Any] | Exception]:
    """Fly the scenarios and return, in order, each one's metrics dict, or the exception its flight raised
    (without losing the others).

    The batch kernel (simulation/batch.py): metrics-only flights, no per-tick log, in one compiled call with
    numba's prange over the flights on numba's threads (``numba.set_num_threads``). Each dict is what
    ``flight_metrics(simulate(scenario))`` returns, bit for bit but the timing metrics.
    """
    return simulate_many(scenarios)


def error_text(exc: BaseException) -> str:
    """A flight's error as one line: the loader's and the runner's messages as they are, others typed."""
    text = str(exc) if isinstance(exc, (ScenarioError, FlightDivergedError)) else f"{type(exc).__name__}: {exc}"
    return " ".join(text.split())


def run_chunk_timed(spec: CampaignSpec, flights: Sequence[Flight]) -> ChunkResult:
    """Fly ``flights`` (module docstring); rows in the order given."""
    warmup = warm_up()
    start = time.perf_counter()
    prepared = prepare(spec, flights)
    ready = [sc for _, sc in prepared if isinstance(sc, Scenario)]
    flown = iter(fly_many(ready))
    rows, loop_s, steps = [], 0.0, 0
    for flight, (inputs, scenario) in zip(flights, prepared, strict=True):
        result = next(flown) if isinstance(scenario, Scenario) else scenario
        if isinstance(result, Exception):
            rows.append(flight_row(flight, inputs.seed, inputs.swept, inputs.drawn, None, error_text(result)))
            continue
        loop_s += float(result.get("loop_time_s", 0.0))
        steps += int(round(scenario.duration_s * scenario.physics_hz))
        rows.append(flight_row(flight, inputs.seed, inputs.swept, inputs.drawn, result, None))
    return ChunkResult(rows, time.perf_counter() - start, loop_s, warmup, steps)


def run_chunk(spec: CampaignSpec, flights: Sequence[Flight]) -> list[dict[str, Any]]:
    """The rows of ``flights`` (one dict per flight, columns.py), flown in this process."""
    return run_chunk_timed(spec, flights).rows
