"""The files of one flight: flight.npz, metrics.json and, on request, the seven plots and an animation.

``quadcbf run`` writes one flight with this and ``quadcbf paper`` writes each of its flights with it,
so a flight directory looks the same whichever command made it. Each call replaces only what it
writes itself: flight.npz and metrics.json always, the plots (in every format) when it plots, the
animation when it animates. Files another command wrote there (an animation by ``quadcbf animate``,
plots by ``quadcbf plot``) are left alone, and so is any other file.

metrics.json holds the flight's metrics (docs/metrics.md) and, beside them, ``provenance`` (versions,
git commit, machine, date, command line) and ``parameters`` (the scenario's, scenarios/parameters.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from quadcbf.atomic_files import write_json_atomic
from quadcbf.reporting.plots import DPI, FORMATS, PLOT_NAMES
from quadcbf.simulation.log import FlightLog
from quadcbf.simulation.metrics import flight_metrics

PLOT_FILES = tuple(f"{name}.{fmt}" for name in PLOT_NAMES for fmt in FORMATS)
ANIMATION_FILES = ("animation.gif", "animation.mp4")
DATA_FILES = ("flight.npz", "metrics.json")


def remove_files(out_dir: Path, names: Sequence[str]) -> None:
    """Delete the files ``names`` in out_dir (files and links only, never a folder)."""
    for name in names:
        path = out_dir / name
        if path.is_symlink() or path.is_file():
            path.unlink(missing_ok=True)


def metrics_record(log: FlightLog, metrics: dict, provenance: dict | None = None) -> dict:
    """What metrics.json holds: the metrics, the bounds the robust settings used (the log's meta "robust"), the
    run's provenance and the scenario's parameters."""
    from quadcbf.campaigns.provenance import provenance as current

    return metrics | {"robust": log.meta.get("robust"),
                      "provenance": provenance if provenance is not None else current(),
                      "parameters": log.meta.get("parameters")}


def save_flight(log: FlightLog, out_dir: Path, plots: bool = True, video: bool = False, *,
                formats: Sequence[str] = ("png",), dpi: int = DPI, titles: str = "full",
                provenance: dict | None = None) -> dict:
    """Write the flight's files into out_dir; return {scenario, filter, dir, plots, [animation], metrics}.

    Only what this call writes is replaced (module docstring); an OutputError (a full disk) leaves the
    files this call completed before it. ``formats``, ``dpi``, ``titles``: as for ``plot_flight``."""
    out_dir = Path(out_dir)
    metrics = flight_metrics(log)  # before writing anything: a log without honest metrics leaves no files
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_files(out_dir, DATA_FILES + (PLOT_FILES if plots else ()) + (ANIMATION_FILES if video else ()))
    log.save(out_dir / "flight.npz")
    write_json_atomic(out_dir / "metrics.json", metrics_record(log, metrics, provenance))
    record: dict = {"scenario": metrics["scenario"], "filter": metrics["filter"], "dir": str(out_dir), "plots": {}}
    if plots:
        from quadcbf.reporting.plots import plot_flight

        record["plots"] = {k: str(v) for k, v in plot_flight(log, out_dir, dpi, formats, titles).items()}
    if video:
        from quadcbf.reporting.animation import animate_flight

        paths = animate_flight(log, out_dir / "animation.gif")
        record["animation"] = [str(p) for p in paths] if paths else None
    return record | {"metrics": metrics}
