"""The campaign benchmark: one C3BF random-field campaign flown one-at-a-time, then by the campaign engine on
1 worker, on all cores and on Ray, in the same run.

Rates are flights and vehicle-steps (physics steps) per second of steady flying: the campaign's
``steady_s`` (from when its first chunk started flying, so the workers' one-off kernel load is out) and,
for the baseline, a plain loop of ``simulate()`` calls over the same, already built, Scenarios. The
per-flight overhead is the time a chunk spends outside the compiled flight loops (building and
validating the scenario, the flight's set-up, metrics, the row) over the loop time, on 1 worker, split
into its parts with a one-at-a-time simulate_metrics() pass over the same flights.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

CAMPAIGN_SEED = 2024


def campaign_spec(flights: int):
    """``flights`` C3BF flights on as many random on-path fields (the generator's defaults)."""
    from quadcbf.campaigns.spec import parse_spec

    data = {"name": "bench_campaign", "seed": CAMPAIGN_SEED,
            "base": {"name": "bench", "vehicle": {"preset": "iris", "radius": 0.2}, "safety": {"filter": "c3bf"}},
            "fields": {"count": flights, "generator": "on-path"}}
    return parse_spec(data)


def _rates(flights: int, steps: int, seconds: float) -> dict[str, float | None]:
    ok = seconds > 0
    return {"seconds": seconds, "flights_per_s": flights / seconds if ok else None,
            "steps_per_s": steps / seconds if ok else None}


def baseline(spec) -> dict[str, Any]:
    """The same flights as one-at-a-time calls (Scenarios built beforehand, not timed): simulate(), simulate()
    with flight_metrics() on each log, and simulate_metrics() (metrics without a log: a campaign flight's loop
    and set-up, one flight at a time)."""
    from quadcbf.campaigns.chunk import prepare, warm_up
    from quadcbf.scenarios.model import Scenario
    from quadcbf.simulation.metrics import flight_metrics
    from quadcbf.simulation.runner import simulate, simulate_metrics

    warm_up()
    scenarios = [sc for _, sc in prepare(spec, [spec.flight(i) for i in range(spec.n_flights)])
                 if isinstance(sc, Scenario)]
    steps = sum(int(round(sc.duration_s * sc.physics_hz)) for sc in scenarios)
    start = time.perf_counter()
    for sc in scenarios:
        simulate(sc)
    alone = time.perf_counter() - start
    start = time.perf_counter()
    for sc in scenarios:
        flight_metrics(simulate(sc))
    with_metrics = time.perf_counter() - start
    start = time.perf_counter()
    streamed_loop_s = sum(simulate_metrics(sc)["loop_time_s"] for sc in scenarios)
    metrics_only = time.perf_counter() - start
    return {"flights": len(scenarios), "steps": steps, "streamed_loop_s": streamed_loop_s,
            "simulate": _rates(len(scenarios), steps, alone),
            "simulate_and_metrics": _rates(len(scenarios), steps, with_metrics),
            "simulate_metrics": _rates(len(scenarios), steps, metrics_only)}


def _campaign(spec, folder: Path, engine: str, workers: int) -> dict[str, Any]:
    from quadcbf.campaigns.runner import run_campaign

    run = run_campaign(spec, folder, engine=engine, workers=workers, fresh=True)
    out = run.as_dict()
    out.pop("out_dir")
    return out | {"errors": run.errors}


def campaign_benchmark(flights: int, say=lambda message: None) -> tuple[dict[str, Any], list[dict[str, str]]]:
    """(results, skipped): baseline, one worker, all cores, Ray; scaling, Ray vs local, overhead."""
    skipped: list[dict[str, str]] = []
    try:
        import pyarrow  # noqa: F401
    except ImportError as exc:
        reason = f"pyarrow not importable ({exc}); install with pip install -e '.[parquet]'"
        return {"measured": False, "reason": reason}, [{"what": "campaign", "peer": None, "reason": reason}]
    cores = os.cpu_count() or 1
    spec = campaign_spec(flights)
    out: dict[str, Any] = {"measured": True, "flights": flights, "filter": "c3bf", "cores": cores}
    say(f"campaign: {flights} flights one at a time (baseline)")
    out["baseline"] = baseline(spec)
    with tempfile.TemporaryDirectory() as tmp:
        say("campaign: 1 worker")
        out["one_worker"] = _campaign(spec, Path(tmp) / "one", "local", 1)
        say(f"campaign: {cores} workers")
        out["all_cores"] = _campaign(spec, Path(tmp) / "all", "local", cores)
        out["ray"] = None
        try:
            import ray  # noqa: F401
        except ImportError as exc:
            skipped.append({"what": "campaign.ray", "peer": "ray",
                            "reason": f"ray not importable ({exc}); install with pip install -e '.[cluster]'"})
        else:
            say(f"campaign: Ray, {cores} CPUs")
            try:
                out["ray"] = _campaign(spec, Path(tmp) / "ray", "ray", cores)
            except Exception as exc:  # a Ray that cannot start here is reported, not fatal
                skipped.append({"what": "campaign.ray", "peer": "ray", "reason": f"Ray failed: {type(exc).__name__}: "
                                                                               f"{exc}"})
    one, every, on_ray = out["one_worker"], out["all_cores"], out["ray"]
    out["scaling"] = _ratio(every["flights_per_s"], one["flights_per_s"])
    out["ray_vs_local"] = _ratio(on_ray["flights_per_s"], every["flights_per_s"]) if on_ray else None
    out["overhead"] = one["overhead"]
    out["overhead_split_ms"] = overhead_split(out["baseline"], one)
    return out, skipped


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def overhead_split(base: dict[str, Any], one: dict[str, Any]) -> dict[str, float]:
    """Milliseconds per flight of a campaign flight (metrics without a log): its compiled loop, the set-up and
    metrics around it (simulate_metrics one at a time, less its loop), and the campaign's own part (the field,
    the overrides, validation, the batch's grouping, the row: the 1-worker run's chunk time less
    simulate_metrics'). Both passes fly the same flights the same way; only their timing differs."""
    n = max(base["flights"], 1)
    loop = base["streamed_loop_s"] / n
    metrics_only = base["simulate_metrics"]["seconds"] / n
    chunk = one["chunk_s"] / max(one["flown"], 1)
    return {"loop": 1e3 * loop, "simulate_setup": 1e3 * (metrics_only - loop), "campaign": 1e3 * (chunk - metrics_only)}
