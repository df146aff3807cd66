"""Run a campaign into its folder: resume what is there, fly the rest on an engine, merge, record.

    run = run_campaign(load_spec("random_fields"), Path("campaigns/random_fields"), workers=2)

Rerunning the same spec into the same folder flies only the flights no part file holds, and the merged
flights.parquet is then exactly what one uninterrupted run writes (timing columns aside); ``fresh``
starts over; a folder holding a campaign of another spec is refused (CampaignError). Ctrl-C keeps every
finished chunk, merges, and returns with ``interrupted`` set.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from quadcbf.campaigns import results
from quadcbf.campaigns.chunk import ChunkResult
from quadcbf.campaigns.engines import make_engine
from quadcbf.campaigns.progress import Progress
from quadcbf.campaigns.provenance import provenance
from quadcbf.campaigns.spec import CampaignSpec, Flight
from quadcbf.errors import InputError

MAX_CHUNK = 50
"""Flights per chunk at most: about a second of flying, the most a kill or Ctrl-C loses per worker."""
CHUNKS_PER_WORKER = 4
FLIGHT_ORDER = "flight = (field * replicates + replicate) * n_grid + grid_point"


class CampaignError(InputError):
    """The campaign cannot run in this folder (another spec's results are there, it is locked): exit 2."""


@dataclass
class CampaignRun:
    """What one run did. ``steady_s`` is the time from when flying became steady (progress.py) to the
    last chunk's arrival (the engine's shut-down, a Ray instance's some seconds, left out), the
    denominator of ``flights_per_s``; ``chunk_s`` and ``loop_s`` sum the chunks' worker time and the
    compiled flight loops in it, so (chunk_s - loop_s) / loop_s is the per-flight overhead."""

    out_dir: Path
    n_flights: int
    done_before: int
    flown: int
    errors: int
    interrupted: bool
    engine: str
    workers: int
    wall_s: float
    steady_s: float
    warmup_s: float
    chunk_s: float
    loop_s: float
    steps: int

    @property
    def flights_per_s(self) -> float | None:
        return self.flown / self.steady_s if self.steady_s > 0 and self.flown else None

    @property
    def steps_per_s(self) -> float | None:
        return self.steps / self.steady_s if self.steady_s > 0 and self.steps else None

    @property
    def overhead(self) -> float | None:
        return (self.chunk_s - self.loop_s) / self.loop_s if self.loop_s > 0 else None

    def as_dict(self) -> dict[str, Any]:
        out = {k: (str(v) if isinstance(v, Path) else v) for k, v in self.__dict__.items()}
        return out | {"flights_per_s": self.flights_per_s, "steps_per_s": self.steps_per_s, "overhead": self.overhead}


def chunk_size(todo: int, workers: int, requested: int | None = None) -> int:
    """Flights per chunk: ``requested``, or enough chunks for CHUNKS_PER_WORKER per worker, at most MAX_CHUNK."""
    if requested:
        return requested
    return max(1, min(MAX_CHUNK, math.ceil(todo / (CHUNKS_PER_WORKER * max(workers, 1)))))


def chunks(spec: CampaignSpec, todo: list[int], size: int) -> Iterator[list[Flight]]:
    for start in range(0, len(todo), size):
        yield [spec.flight(i) for i in todo[start:start + size]]


def _new_record(spec: CampaignSpec) -> dict[str, Any]:
    return {"schema": results.RECORD_SCHEMA, "name": spec.name, "description": spec.description,
            "fingerprint": spec.fingerprint(), "spec": spec.resolved(),
            "spec_file": str(spec.source) if spec.source else None, "base": spec.base_ref,
            "scenario_source": str(spec.scenario_source) if spec.scenario_source else None,
            "n_grid": spec.n_grid, "n_fields": spec.n_fields, "replicates": spec.replicates,
            "n_flights": spec.n_flights, "flight_order": FLIGHT_ORDER, "grid": spec.grid,
            "status": "new", "runs": []}


def open_folder(spec: CampaignSpec, out_dir: Path, fresh: bool) -> dict[str, Any]:
    """The folder's campaign.json record (new, or the one there for the same spec); CampaignError if
    another spec's campaign is there (unless ``fresh``, which clears it first)."""
    if fresh:
        results.clear(out_dir)
    record = results.read_record(out_dir)
    if record is None:
        if results.part_paths(out_dir):
            raise CampaignError(f"--out: {out_dir} has part files but no {results.RECORD_FILE}; rerun with --fresh "
                                "to start over")
        record = _new_record(spec)
    elif record.get("fingerprint") != spec.fingerprint():
        raise CampaignError(
            f"--out: {out_dir} holds campaign {record.get('name')!r} of a different spec (fingerprint "
            f"{str(record.get('fingerprint'))[:12]}, this spec {spec.fingerprint()[:12]}); rerun with --fresh to "
            "start over there, or choose another --out")
    results.remove_stale_temporaries(out_dir)
    return record


def run_campaign(spec: CampaignSpec, out_dir: Path, *, engine: str = "local", workers: int | None = None,
                 address: str | None = None, fresh: bool = False, chunk: int | None = None,
                 progress: bool = False, command: list[str] | None = None) -> CampaignRun:
    """Fly what is left of ``spec`` into ``out_dir`` (module docstring); returns what this run did."""
    start = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    lock = results.DirectoryLock(out_dir)
    if not lock.acquire():
        raise CampaignError(f"--out: {out_dir} is in use by another running campaign")
    try:
        return _run_locked(spec, out_dir, engine, workers, address, fresh, chunk, progress, command, start)
    finally:
        lock.release()


def _run_locked(spec: CampaignSpec, out_dir: Path, engine: str, workers: int | None, address: str | None,
                fresh: bool, chunk: int | None, progress: bool, command: list[str] | None,
                start: float) -> CampaignRun:
    record = open_folder(spec, out_dir, fresh)
    done = results.done_flights(out_dir)
    todo = [i for i in range(spec.n_flights) if i not in done]
    runner = make_engine(engine, spec, workers, address)
    entry: dict[str, Any] = {"provenance": provenance(command), "engine": engine, "address": address,
                             "workers": runner.workers, "flights_before": len(done), "status": "running"}
    record["runs"].append(entry)
    record["status"] = "running"
    results.write_record(out_dir, record)
    writer = results.PartWriter(out_dir, results.known_kinds(out_dir))
    stats = {"flown": 0, "errors": 0, "chunk_s": 0.0, "loop_s": 0.0, "steps": 0, "warmup_s": 0.0}
    interrupted = False
    steady_since: float | None = None
    last_arrival = 0.0
    bar: Progress | None = None

    def keep(result: ChunkResult) -> None:
        nonlocal steady_since, last_arrival
        writer.write(result.rows)
        now = last_arrival = time.perf_counter()
        steady_since = now - result.wall_s if steady_since is None else steady_since
        stats["flown"] += len(result.rows)
        stats["errors"] += sum(r["status"] != "ok" for r in result.rows)
        stats["chunk_s"] += result.wall_s
        stats["loop_s"] += result.loop_s
        stats["steps"] += result.steps
        stats["warmup_s"] = max(stats["warmup_s"], result.warmup_s)
        if bar is not None:
            bar.update(result, now)

    warm_start = time.perf_counter()
    try:
        with runner:
            stats["warmup_s"] = time.perf_counter() - warm_start
            bar = Progress(spec.n_flights, len(done), enabled=progress) if todo else None
            size = chunk_size(len(todo), runner.workers, chunk)
            try:
                for result in runner.run(chunks(spec, todo, size)):
                    keep(result)
            except KeyboardInterrupt:
                interrupted = True
                try:
                    for result in runner.drain():
                        keep(result)
                except KeyboardInterrupt:
                    runner.abandon()
    except BaseException:
        entry["status"] = "interrupted" if interrupted else "failed"
        record["status"] = entry["status"]
        results.write_record(out_dir, record)
        raise
    finally:
        if bar is not None:
            bar.close()
    end = time.perf_counter()
    merged = results.merge_parts(out_dir) if (done or stats["flown"]) else None
    finished = len(done) + stats["flown"]
    entry.update({"status": "interrupted" if interrupted else "complete", "flown": stats["flown"],
                  "errors": stats["errors"], "wall_s": end - start, "warmup_s": stats["warmup_s"],
                  "chunk_s": stats["chunk_s"], "loop_s": stats["loop_s"], "steps": stats["steps"],
                  "chunk_size": size})
    record.update({"status": "complete" if finished == spec.n_flights else "interrupted",
                   "flights_done": finished, "flights_file": merged.name if merged else None})
    results.write_record(out_dir, record)
    steady = last_arrival - steady_since if steady_since is not None else 0.0
    return CampaignRun(out_dir, spec.n_flights, len(done), stats["flown"], stats["errors"], interrupted, runner.name,
                       runner.workers, end - start, steady, stats["warmup_s"], stats["chunk_s"], stats["loop_s"],
                       stats["steps"])
