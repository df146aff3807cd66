"""The plots and animations of ``quadcbf paper``, drawn in worker processes while the next flights fly.

Drawing (matplotlib) takes most of the command's time, some 30 times a flight's own, and each scenario's
plots and each flight's animation are independent of the others: with ``workers`` > 1 they are drawn by
that many processes, with 1 here, in turn, as they are submitted. A worker gets the flight log itself
(pickled: the same arrays to the bit), so the files do not depend on the number of workers (tested). A
drawing's error (an OutputError for a full disk) is raised by ``result()``, as it would have been here.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from pathlib import Path
from typing import Any

from quadcbf.simulation.log import FlightLog
from quadcbf.worker_processes import ignore_interrupts, process_context

PRELOAD = ["quadcbf.reporting.plots", "quadcbf.reporting.animation"]


def draw_plots(logs: Sequence[FlightLog], dirs: Sequence[Path], dpi: int, formats: Sequence[str],
               titles: str) -> list[dict[str, str]]:
    """The seven plots of each flight of one scenario, on shared axes; {plot name: path} per flight."""
    from quadcbf.reporting.flight_files import PLOT_FILES, remove_files
    from quadcbf.reporting.plots import plot_flights

    for folder in dirs:
        remove_files(folder, PLOT_FILES)
    drawn = plot_flights(logs, dirs, dpi, formats, titles)
    return [{name: str(path) for name, path in paths.items()} for paths in drawn]


def draw_animation(log: FlightLog, gif: Path) -> list[str] | None:
    """The flight's animation (a GIF, and an MP4 with ffmpeg); the paths written."""
    from quadcbf.reporting.animation import animate_flight

    paths = animate_flight(log, gif)
    return [str(p) for p in paths] if paths else None


def default_workers() -> int:
    """One drawing process per core."""
    return os.cpu_count() or 1


class RenderPool:
    """``submit(draw, *args)`` -> a Future of the drawing's result; ``workers`` processes, or 1: in this one."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = default_workers() if workers is None else workers
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        self._pool: ProcessPoolExecutor | None = None

    def __enter__(self) -> RenderPool:
        if self.workers > 1:
            self._pool = ProcessPoolExecutor(self.workers, mp_context=process_context(PRELOAD),
                                             initializer=ignore_interrupts)
        return self

    def __exit__(self, exc_type: object, *rest: object) -> None:
        if self._pool is not None:  # after an error or Ctrl-C: no drawing not yet started is started
            self._pool.shutdown(wait=True, cancel_futures=exc_type is not None)

    def submit(self, draw: Callable[..., Any], *args: Any) -> Future:
        if self._pool is not None:
            return self._pool.submit(draw, *args)
        done: Future = Future()
        done.set_result(draw(*args))  # an error is raised here and now, as drawing in turn always did
        return done
