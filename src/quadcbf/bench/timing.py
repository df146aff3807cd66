"""Timing helpers: repeated wall-clock measurements summarised as median and spread."""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence

import numpy as np


def summarize(samples: Sequence[float], unit: str) -> dict:
    """Median, min, max and quartiles of positive samples, in ``unit`` (JSON-ready)."""
    arr = np.asarray(samples, dtype=float)
    if arr.size == 0 or not np.all(np.isfinite(arr)):
        raise ValueError(f"need finite samples, got {list(samples)}")
    q1, median, q3 = np.percentile(arr, [25, 50, 75])
    return {"median": float(median), "min": float(arr.min()), "max": float(arr.max()),
            "q1": float(q1), "q3": float(q3), "n": int(arr.size), "unit": unit}


def scaled(stats: dict, factor: float, unit: str) -> dict:
    """The same statistics multiplied by a positive factor, in a new unit."""
    out = {k: (v * factor if k in ("median", "min", "max", "q1", "q3") else v) for k, v in stats.items()}
    out["unit"] = unit
    return out


def inverted(stats: dict, numerator: float, unit: str) -> dict:
    """numerator / value for every statistic (e.g. wall time -> real-time factor); min and max swap."""
    out = dict(stats)
    out.update({"median": numerator / stats["median"], "min": numerator / stats["max"],
                "max": numerator / stats["min"], "q1": numerator / stats["q3"], "q3": numerator / stats["q1"],
                "unit": unit})
    return out


def time_calls(fn: Callable[[], object], number: int, repeats: int) -> list[float]:
    """Seconds per call of ``fn``: ``repeats`` samples, each the mean of ``number`` calls (GC off)."""
    samples = []
    enabled = gc.isenabled()
    gc.disable()
    try:
        for _ in range(repeats):
            start = time.perf_counter()
            for _ in range(number):
                fn()
            samples.append((time.perf_counter() - start) / number)
    finally:
        if enabled:
            gc.enable()
    return samples


def time_once(fn: Callable[[], object]) -> tuple[float, object]:
    """(seconds, result) of one call."""
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result
