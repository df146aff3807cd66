"""Where chunks fly: in this process, in a pool of local processes, or on Ray actors.

Every engine runs ``chunk.run_chunk_timed(spec, flights)`` per chunk and hands back the ChunkResults as
they finish (``run(chunks)`` is a generator), so the caller writes each part file as it arrives and never
holds more than the chunks in flight. The spec is sent once per worker (pool initializer, Ray actor
constructor). Either pool keeps each worker IN_FLIGHT_PER_WORKER chunks ahead; Ray's actors load their
kernels before the first chunk is sent, so the rate from the first chunk on is steady flying on every
worker (a Ray worker's load, some seconds per process, would otherwise overlap the others' first chunks).

Ctrl-C: ``drain()`` yields what is still coming and cancels what has not started; the pool lets its
running chunks finish (a chunk is a second or two) unless ``abandon()`` is called (a second Ctrl-C); Ray
yields what has finished and kills its actors.
Worker processes ignore SIGINT themselves, so a terminal's Ctrl-C reaches only the coordinating process.

Each worker flies its chunk with the batch kernel (``chunk.fly_many``: one compiled call, metrics without a
log) on one numba thread: the cores are shared out as processes, one per worker (``docs/benchmarks.md``,
"Batch", measures threads against processes).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import numba

from quadcbf.campaigns.chunk import ChunkResult, run_chunk_timed, warm_up
from quadcbf.campaigns.spec import CampaignSpec, Flight
from quadcbf.errors import InputError, RunError
from quadcbf.worker_processes import ignore_interrupts, process_context

ENGINES = ("local", "ray")
IN_FLIGHT_PER_WORKER = 2
"""Chunks submitted ahead per worker: enough to keep it busy, few enough to stop quickly."""


LOCAL_RAY_NICENESS = 0
"""The niceness of a local Ray instance's workers: the local pool's (Ray's default, 15, lets every other
process on the machine take the cores first; a cluster keeps its own setting)."""


class EngineError(RunError):
    """An engine failed while flying (a worker process died, a Ray task failed): exit 1."""


class EngineUnavailableError(InputError):
    """An engine cannot start (Ray missing, or a cluster that cannot be reached): an option to fix, exit 2."""


class InProcess:
    """One worker: this process (what ``--workers 1`` uses; no start-up, no pickling)."""

    workers = 1
    name = "local"

    def __init__(self, spec: CampaignSpec) -> None:
        self.spec = spec

    def __enter__(self) -> InProcess:
        self._threads = numba.get_num_threads()
        numba.set_num_threads(1)  # one worker: one core
        warm_up()
        return self

    def __exit__(self, *exc: object) -> None:
        numba.set_num_threads(self._threads)

    def run(self, chunks: Iterable[Sequence[Flight]]) -> Iterator[ChunkResult]:
        for flights in chunks:
            yield run_chunk_timed(self.spec, flights)

    def drain(self) -> Iterator[ChunkResult]:
        return iter(())

    def abandon(self) -> None:
        return None


_WORKER_SPEC: list[CampaignSpec] = []


def _init_worker(spec: CampaignSpec) -> None:
    ignore_interrupts()
    numba.set_num_threads(1)  # the pool's processes share out the cores
    _WORKER_SPEC[:] = [spec]


def _pool_task(flights: Sequence[Flight]) -> ChunkResult:
    return run_chunk_timed(_WORKER_SPEC[0], flights)


class LocalPool:
    """``workers`` local processes (concurrent.futures), each flying whole chunks."""

    name = "local"

    def __init__(self, spec: CampaignSpec, workers: int) -> None:
        self.spec, self.workers = spec, workers
        self._pool: ProcessPoolExecutor | None = None
        self._running: set[Future] = set()

    def __enter__(self) -> LocalPool:
        warm_up()  # compiles once here if the kernels are not cached yet; the workers then load them
        context = process_context(["quadcbf.campaigns.chunk"])  # imported once, in the server, for every worker
        self._pool = ProcessPoolExecutor(self.workers, mp_context=context, initializer=_init_worker,
                                         initargs=(self.spec,))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def run(self, chunks: Iterable[Sequence[Flight]]) -> Iterator[ChunkResult]:
        assert self._pool is not None
        todo = iter(chunks)
        limit = IN_FLIGHT_PER_WORKER * self.workers
        try:
            while True:
                while len(self._running) < limit:
                    flights = next(todo, None)
                    if flights is None:
                        break
                    self._running.add(self._pool.submit(_pool_task, flights))
                if not self._running:
                    return
                done, _ = wait(self._running, return_when=FIRST_COMPLETED)
                for future in done:
                    self._running.discard(future)
                    yield future.result()
        except BrokenProcessPool as exc:
            self._running.clear()
            raise EngineError(f"a worker process died ({exc})") from exc

    def drain(self) -> Iterator[ChunkResult]:
        """Cancel the chunks not started; yield the running ones as they finish."""
        for future in list(self._running):
            if future.cancel():
                self._running.discard(future)
        while self._running:
            done, _ = wait(self._running, return_when=FIRST_COMPLETED)
            for future in done:
                self._running.discard(future)
                if not future.cancelled() and future.exception() is None:
                    yield future.result()

    def abandon(self) -> None:
        """Stop now: terminate the workers, losing the chunks they are flying."""
        if self._pool is None:
            return
        processes = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        self._running.clear()
        self._pool = None


class _RayWorker:
    """A Ray actor: one worker process (one CPU, one numba thread) holding the spec, its flight kernels
    loaded in the constructor, so that no worker's one-off load falls among the chunks being flown."""

    def __init__(self, spec: CampaignSpec) -> None:
        numba.set_num_threads(1)
        self.spec = spec
        self.warmup_s = warm_up()

    def ready(self) -> float:
        """The seconds its warm-up took (the engine waits for every worker's before the first chunk)."""
        return self.warmup_s

    def fly(self, flights: Sequence[Flight]) -> ChunkResult:
        return run_chunk_timed(self.spec, flights)


def import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise EngineUnavailableError("--engine ray needs Ray: pip install 'quadcbf[cluster]' "
                                f"(ray is not importable: {exc})") from None
    return ray


class RayEngine:
    """Chunks on Ray: one actor per CPU (``_RayWorker``) on a running cluster (``address``, or "auto"), or on a
    Ray instance started here with ``workers`` CPUs. A Ray session the caller already started
    (``ray.init``) is used as it is. Every actor has loaded its kernels before the first chunk is sent;
    each is kept IN_FLIGHT_PER_WORKER chunks ahead, as the local pool's workers are."""

    name = "ray"

    def __init__(self, spec: CampaignSpec, workers: int, address: str | None = None) -> None:
        self.spec, self.address = spec, address
        self.workers = workers
        self._ray: Any = None
        self._started = False
        self._actors: list[Any] = []
        self._running: dict[Any, int] = {}  # chunk's ObjectRef -> the actor flying it

    def __enter__(self) -> RayEngine:
        import logging

        ray = self._ray = import_ray()
        if not ray.is_initialized():
            if self.address is None:
                warm_up()  # a local instance shares this machine's kernel cache: compile once, here
            local = {"num_cpus": self.workers, "_system_config": {"worker_niceness": LOCAL_RAY_NICENESS}}
            try:
                ray.init(address=self.address, include_dashboard=False, log_to_driver=False,
                         logging_level=logging.WARNING, **({} if self.address else local))
            except Exception as exc:  # ConnectionError, RuntimeError, ValueError, depending on the failure
                where = f"--address {self.address}" if self.address else "a local instance"
                raise EngineUnavailableError(f"cannot start or reach Ray ({where}): {type(exc).__name__}: "
                                             f"{exc}") from exc
            self._started = True
        self.workers = max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        worker = ray.remote(num_cpus=1, max_restarts=0, max_task_retries=0)(_RayWorker)
        spec_ref = ray.put(self.spec)
        self._actors = [worker.remote(spec_ref) for _ in range(self.workers)]
        for ref in [actor.ready.remote() for actor in self._actors]:
            self._get(ref)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._running:
            self.abandon()
        self._kill_actors()
        if self._started:
            self._ray.shutdown()

    def _get(self, ref: Any) -> Any:
        try:
            return self._ray.get(ref)
        except self._ray.exceptions.RayError as exc:
            raise EngineError(f"a Ray task failed: {type(exc).__name__}: {exc}") from exc

    def _submit(self, flights: Sequence[Flight]) -> None:
        """The chunk to the actor with the fewest chunks in flight."""
        load = [0] * len(self._actors)
        for a in self._running.values():
            load[a] += 1
        a = load.index(min(load))
        self._running[self._actors[a].fly.remote(list(flights))] = a

    def run(self, chunks: Iterable[Sequence[Flight]]) -> Iterator[ChunkResult]:
        todo = iter(chunks)
        limit = IN_FLIGHT_PER_WORKER * len(self._actors)
        while True:
            while len(self._running) < limit:
                flights = next(todo, None)
                if flights is None:
                    break
                self._submit(flights)
            if not self._running:
                return
            ready, _ = self._ray.wait(list(self._running), num_returns=1)
            for ref in ready:
                del self._running[ref]
                yield self._get(ref)

    def drain(self) -> Iterator[ChunkResult]:
        """Yield what has already finished; stop the rest (Ray cannot tell pending from running)."""
        if self._running:
            ready, _ = self._ray.wait(list(self._running), num_returns=len(self._running), timeout=0)
            for ref in ready:
                del self._running[ref]
                yield self._get(ref)
        self.abandon()

    def abandon(self) -> None:
        """Stop now: the actors are killed with the chunks they hold (an actor's queued chunk cannot be
        cancelled alone)."""
        self._running.clear()
        self._kill_actors()

    def _kill_actors(self) -> None:
        for actor in self._actors:
            with contextlib.suppress(Exception):  # already dead, or the session is gone
                self._ray.kill(actor)
        self._actors = []


def make_engine(kind: str, spec: CampaignSpec, workers: int | None = None, address: str | None = None):
    """The engine for ``--engine kind``: local with 1 worker runs in this process."""
    workers = workers or os.cpu_count() or 1
    if kind == "ray":
        return RayEngine(spec, workers, address)
    if kind != "local":
        raise ValueError(f"unknown engine {kind!r}; choose from {', '.join(ENGINES)}")
    return InProcess(spec) if workers == 1 else LocalPool(spec, workers)
