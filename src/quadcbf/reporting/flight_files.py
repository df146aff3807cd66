"""The files of one flight: flight.npz, metrics.json and, on request, the six plots and an animation.

``quadcbf run`` writes one flight with this and ``quadcbf paper`` writes each of its flights with it,
so a flight directory looks the same whichever command made it.
"""

from __future__ import annotations

from pathlib import Path

from quadcbf.atomic_files import write_json_atomic
from quadcbf.simulation.log import FlightLog
from quadcbf.simulation.metrics import flight_metrics


def save_flight(log: FlightLog, out_dir: Path, plots: bool = True, video: bool = False) -> dict:
    """Write the flight's files into out_dir; return {scenario, filter, dir, plots, [animation], metrics}."""
    out_dir = Path(out_dir)
    metrics = flight_metrics(log)  # before writing anything: a log without honest metrics leaves no files
    out_dir.mkdir(parents=True, exist_ok=True)
    log.save(out_dir / "flight.npz")
    write_json_atomic(out_dir / "metrics.json", metrics)
    record: dict = {"scenario": metrics["scenario"], "filter": metrics["filter"], "dir": str(out_dir), "plots": {}}
    if plots:
        from quadcbf.reporting.plots import plot_flight

        record["plots"] = {k: str(v) for k, v in plot_flight(log, out_dir).items()}
    if video:
        from quadcbf.reporting.animation import animate_flight

        paths = animate_flight(log, out_dir / "animation.gif")
        record["animation"] = str(paths[0]) if paths else None
    return record | {"metrics": metrics}
