"""The files of one flight: flight.npz, metrics.json and, on request, the six plots and an animation.

``quadcbf run`` writes one flight with this and ``quadcbf paper`` writes each of its flights with it,
so a flight directory looks the same whichever command made it. A directory always describes one
flight: the plots and animation files an earlier flight left there are removed when this one does not
write them (any other file is left alone).
"""

from __future__ import annotations

from pathlib import Path

from quadcbf.atomic_files import write_json_atomic
from quadcbf.reporting.plots import PLOT_NAMES
from quadcbf.simulation.log import FlightLog
from quadcbf.simulation.metrics import flight_metrics

PLOT_FILES = tuple(f"{name}.png" for name in PLOT_NAMES)
ANIMATION_FILES = ("animation.gif", "animation.mp4")


def _remove_stale(out_dir: Path, names: tuple[str, ...], written: set[Path]) -> None:
    """Delete the files ``names`` in out_dir that this flight did not write (files only, never a folder)."""
    for name in names:
        path = out_dir / name
        if path not in written and (path.is_symlink() or path.is_file()):
            path.unlink(missing_ok=True)


def save_flight(log: FlightLog, out_dir: Path, plots: bool = True, video: bool = False) -> dict:
    """Write the flight's files into out_dir; return {scenario, filter, dir, plots, [animation], metrics}.

    Plots (the six PNGs) and animation files (animation.gif, .mp4) of an earlier flight that this call
    does not rewrite are removed, so the directory never mixes two flights."""
    out_dir = Path(out_dir)
    metrics = flight_metrics(log)  # before writing anything: a log without honest metrics leaves no files
    out_dir.mkdir(parents=True, exist_ok=True)
    if not plots:
        _remove_stale(out_dir, PLOT_FILES, set())
    if not video:
        _remove_stale(out_dir, ANIMATION_FILES, set())
    log.save(out_dir / "flight.npz")
    write_json_atomic(out_dir / "metrics.json", metrics)
    record: dict = {"scenario": metrics["scenario"], "filter": metrics["filter"], "dir": str(out_dir), "plots": {}}
    if plots:
        from quadcbf.reporting.plots import plot_flight

        record["plots"] = {k: str(v) for k, v in plot_flight(log, out_dir).items()}
    if video:
        from quadcbf.reporting.animation import animate_flight

        paths = animate_flight(log, out_dir / "animation.gif")
        _remove_stale(out_dir, ANIMATION_FILES, {Path(p) for p in paths})  # an .mp4 when ffmpeg is gone
        record["animation"] = str(paths[0]) if paths else None
    return record | {"metrics": metrics}
