"""The quadcbf command line: run one scenario, reproduce the paper, animate, benchmark."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from quadcbf.safety.config import FILTERS, SOLVERS


def _load(scenario: str):
    from quadcbf.scenarios.library import resolve_scenario
    from quadcbf.scenarios.loader import ScenarioError, load_scenario

    try:
        return load_scenario(resolve_scenario(scenario))
    except ScenarioError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(2)


def _summary(metrics: dict) -> str:
    rows = [("scenario", metrics["scenario"]), ("filter", metrics["filter"]),
            ("RMSE x/y/z (m)", " / ".join(f"{v:.3f}" for v in metrics["rmse_m"])),
            ("MAE (m)", f"{metrics['mae_m']:.3f}"),
            ("final position error (m)", f"{metrics['final_position_error_m']:.3f}")]
    if metrics["min_clearance_m"] is not None:
        rows += [("min centre distance / safe radius (m)",
                  f"{metrics['min_center_distance_m']:.3f} / {metrics['safe_radius_m']:.3f}"),
                 ("min clearance (m)", f"{metrics['min_clearance_m']:.3f}"),
                 ("collision", "yes" if metrics["collision"] else "no")]
    if metrics["filter_time_us"]:
        t = metrics["filter_time_us"]
        rows.append(("filter time mean / p99 / max (us)", f"{t['mean']:.1f} / {t['p99']:.1f} / {t['max']:.1f}"))
        rows.append(("infeasible steps", str(metrics["infeasible_steps"])))
    rows += [("max tilt (deg)", f"{metrics['max_tilt_deg']:.1f}"),
             ("max speed (m/s)", f"{metrics['max_speed_m_s']:.2f}"),
             ("real-time factor", f"{metrics['real_time_factor']:.0f}x")]
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


@click.group()
@click.version_option(package_name="quadcbf")
def main() -> None:
    """Safe quadrotor flight: Iris dynamics, SE(3) control, minimum-snap, C3BF safety filters."""


@main.command()
@click.argument("scenario")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Directory for flight.npz and metrics.json (default runs/<scenario>/<filter>).")
@click.option("--filter", "filter_name", type=click.Choice(FILTERS), default=None,
              help="Override the scenario's [safety] filter.")
@click.option("--solver", type=click.Choice(SOLVERS), default=None, help="Override the QP solver.")
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON on stdout.")
@click.option("--plots", is_flag=True, help="Also write the six plots of the flight.")
@click.option("--video", is_flag=True, help="Also write an animation (GIF, and MP4 when ffmpeg exists).")
def run(scenario: str, out_dir: Path | None, filter_name: str | None, solver: str | None, as_json: bool,
        plots: bool, video: bool) -> None:
    """Fly SCENARIO (a TOML file or a shipped scenario name) and report its metrics."""
    from quadcbf.paper import save_flight
    from quadcbf.simulation.runner import simulate

    sc = _load(scenario)
    log = simulate(sc, filter_name, solver)
    out_dir = out_dir or Path("runs") / sc.name / log.meta["filter"]
    record = save_flight(log, out_dir, plots=plots, video=video)
    metrics = record["metrics"]
    if as_json:
        click.echo(json.dumps(metrics, indent=2))
    else:
        click.echo(_summary(metrics))
        click.echo(f"written to {out_dir}")


@main.command()
@click.argument("scenario")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None)
@click.option("--filter", "filter_name", type=click.Choice(FILTERS), default=None)
def animate(scenario: str, out_dir: Path | None, filter_name: str | None) -> None:
    """Write an animation of SCENARIO's flight (GIF, and MP4 when an ffmpeg writer exists)."""
    from quadcbf.reporting.animation import animate_flight
    from quadcbf.simulation.runner import simulate

    sc = _load(scenario)
    log = simulate(sc, filter_name)
    out_dir = out_dir or Path("runs") / sc.name / log.meta["filter"]
    for path in animate_flight(log, out_dir / "animation.gif"):
        click.echo(f"wrote {path}")


@main.command()
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("paper_out"),
              show_default=True)
@click.option("--filters", default="none,c3bf", show_default=True,
              help=f"Comma-separated filters from: {', '.join(FILTERS)}.")
@click.option("--no-video", is_flag=True, help="Skip the animations.")
def paper(out_dir: Path, filters: str, no_video: bool) -> None:
    """Reproduce the seed paper: all scenarios x filters, Tables IV-VI, six plots per flight, report.html."""
    import time

    from tqdm import tqdm

    from quadcbf.paper import run_paper
    from quadcbf.reporting.tables import format_terminal_tables
    from quadcbf.scenarios.library import PAPER_SCENARIOS

    names = [f.strip() for f in filters.split(",") if f.strip()]
    unknown = [f for f in names if f not in FILTERS]
    if unknown or not names:
        click.echo(f"error: --filters: unknown filter(s) {unknown}; choose from {', '.join(FILTERS)}", err=True)
        sys.exit(2)
    start = time.perf_counter()
    with tqdm(total=len(PAPER_SCENARIOS) * len(names), unit="flight", file=sys.stderr) as bar:
        started = [0]

        def progress(label: str) -> None:
            """Called as each flight starts: the previous one has finished."""
            bar.update(1 if started[0] else 0)
            started[0] += 1
            bar.set_description(label)

        results = run_paper(out_dir, names, video=not no_video, progress=progress)
        bar.update(bar.total - bar.n)
    click.echo(format_terminal_tables(results))
    click.echo(f"\nwrote {out_dir}/report.html, results.json, tables.md and CSVs "
               f"in {time.perf_counter() - start:.1f} s")


@main.command()
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object.")
@click.option("--quick", is_flag=True, help="Few repeats, short flights: a smoke test.")
def bench(as_json: bool, quick: bool) -> None:
    """Benchmarks: closed loop, filter call per solver, minimum-snap, paper; peers side by side."""
    from quadcbf.bench.suite import format_table, run_benchmarks

    def paper_command() -> None:
        import tempfile

        from quadcbf.paper import run_paper

        with tempfile.TemporaryDirectory() as tmp:
            run_paper(tmp)

    results = run_benchmarks(quick=quick, paper_command=None if quick else paper_command)
    click.echo(json.dumps(results, indent=2) if as_json else format_table(results))


@main.command("scenarios")
def list_scenarios() -> None:
    """List the shipped scenarios."""
    from quadcbf.scenarios.library import shipped_scenarios
    from quadcbf.scenarios.loader import load_scenario

    for name, path in shipped_scenarios().items():
        click.echo(f"{name:24s} {load_scenario(path).description}")


if __name__ == "__main__":
    main()
