"""The campaign commands (``quadcbf campaign``, ``quadcbf campaign-report``), registered on the group in cli.py."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import click

from quadcbf.errors import EXIT_FAILURE, EXIT_INTERRUPTED

# --- campaigns (quadcbf.campaigns; docs/campaigns.md) -------------------------------------------------------
# Exit codes as for every command (the group maps errors.InputError to 2, RunError and OSError to 1): 0 done
# (flights that failed are rows with status "error", and a warning), 1 a failure while flying or writing (a
# worker died, a part file could not be written), 2 bad input or options (a spec's one-line error, another
# spec's results in --out, Ray missing or unreachable), 130 interrupted (Ctrl-C; what finished is kept).

ENGINE_CHOICES = ("local", "ray")


def _cli():
    """quadcbf.cli, imported when a command runs (it imports this module to register the commands)."""
    import quadcbf.cli

    return quadcbf.cli


def _need_pyarrow() -> None:
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        _cli()._fail("campaigns need pyarrow for their Parquet results: pip install 'quadcbf[parquet]'")


def _campaign_spec(spec: str):
    """A spec file or shipped name, or a campaign folder (its recorded spec); the one-line error otherwise.
    A folder wins over a shipped spec of the same name, with a warning saying so and how to get the other."""
    from quadcbf.campaigns.library import load_spec, shipped_specs
    from quadcbf.campaigns.replay import recorded_spec

    if not Path(spec).is_dir():
        return load_spec(spec)  # ScenarioError: exit 2, by the command group
    try:
        recorded = recorded_spec(Path(spec))
    except FileNotFoundError as err:  # a folder without campaign.json: an input to fix
        _cli()._fail(str(err))
    name = spec.removesuffix(".toml")
    if name in shipped_specs() and Path(spec).name == spec:
        click.echo(f"warning: {spec} is a campaign folder here: continuing the campaign recorded in "
                   f"{Path(spec) / 'campaign.json'}, not the shipped spec {name!r} (run from another directory, or "
                   f"give the spec's file, {shipped_specs()[name]}, for that one)", err=True)
    return recorded


def _list_specs() -> None:
    from quadcbf.campaigns.library import load_spec, shipped_specs

    for name, path in shipped_specs().items():
        spec = load_spec(path)
        click.echo(f"{name:20s} {spec.n_flights:>7,} flights  {spec.description}")


def _replay(folder: str, row: int, plots: bool, as_json: bool) -> None:
    from quadcbf.campaigns.replay import recorded_spec, replay
    from quadcbf.scenarios.validation import ScenarioError

    if not Path(folder).is_dir():
        _cli()._fail(f"--replay: {folder} is not a campaign folder (give the folder a campaign wrote, not its spec)")
    try:
        recorded_spec(Path(folder)).flight(row)
    except FileNotFoundError as err:
        _cli()._fail(str(err))
    except IndexError as err:
        _cli()._fail(f"--replay: {err}")
    _cli()._compile_notice()
    try:
        result = replay(Path(folder), row, plots)
    except ScenarioError as err:  # the flight itself fails validation (a row with status "error"): while flying
        _cli()._fail(str(err), code=EXIT_FAILURE)
    metrics = result.record["metrics"]
    if as_json:
        click.echo(json.dumps({"dir": str(result.out_dir), "mismatches": result.mismatches, "metrics": metrics},
                              indent=2, allow_nan=False))
    else:
        click.echo(_cli()._summary(metrics))
        click.echo(f"written to {result.out_dir}")
        if result.mismatches == []:
            click.echo("the metrics match the campaign's row (timing aside)")
    if result.mismatches:
        click.echo(f"warning: the replay differs from the campaign's row in {', '.join(result.mismatches)}", err=True)


@click.command("campaign", short_help="Fly a campaign: sweeps x fields, all cores.")
@click.argument("spec", required=False)
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Results folder (default campaigns/<name>; a campaign folder given as SPEC is its own).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes (local) or CPUs of a local Ray instance (default: the number of cores).")
@click.option("--engine", type=click.Choice(ENGINE_CHOICES), default="local", show_default=True,
              help="Where the flights run: local processes, or Ray tasks.")
@click.option("--address", default=None, help="With --engine ray: a running cluster's address, or 'auto'.")
@click.option("--fresh", is_flag=True, help="Discard the campaign results in --out and start over.")
@click.option("--json", "as_json", is_flag=True, help="Print the run and its summary as JSON on stdout.")
@click.option("--list", "list_specs", is_flag=True, help="List the shipped campaign specs.")
@click.option("--replay", type=click.IntRange(min=0), default=None, metavar="ROW",
              help="Re-fly flight ROW of the campaign folder SPEC, with its full log.")
@click.option("--plots", is_flag=True, help="With --replay: also write the seven plots and the animation.")
@click.option("--chunk-size", type=click.IntRange(min=1), default=None,
              help="Flights per task (default: 4 tasks per worker, at most 50 flights each).")
def campaign(spec: str | None, out_dir: Path | None, workers: int | None, engine: str, address: str | None,
             fresh: bool, as_json: bool, list_specs: bool, replay: int | None, plots: bool,
             chunk_size: int | None) -> None:
    """Fly the campaign SPEC (a spec file, a shipped spec name, or a campaign folder to resume), then report.

    Rerunning the same command resumes: only flights not yet in the folder fly. Results: flights.parquet
    (one row per flight), campaign.json, summary.csv/.md and report.html in the folder.
    """
    if list_specs:
        if spec is not None:
            _cli()._fail("--list: takes no SPEC")
        _list_specs()
        return
    if spec is None:
        _cli()._fail("SPEC: give a spec file, a shipped spec name (`quadcbf campaign --list`) or a campaign folder")
    if plots and replay is None:
        _cli()._fail("--plots: only with --replay ROW")
    if address is not None and engine != "ray":
        _cli()._fail("--address: only with --engine ray")
    _need_pyarrow()
    if replay is not None:
        if fresh or engine != "local" or out_dir is not None:
            _cli()._fail("--replay: re-flies one flight in this process; --fresh, --engine and --out do not apply")
        _replay(spec, replay, plots, as_json)
        return
    from quadcbf.campaigns.engines import import_ray
    from quadcbf.campaigns.report import campaign_report
    from quadcbf.campaigns.runner import run_campaign

    if engine == "ray":
        import_ray()  # EngineUnavailableError (exit 2) before anything else when Ray is missing
    sc = _campaign_spec(spec)
    if out_dir is None:
        out_dir = Path(spec) if Path(spec).is_dir() else Path("campaigns") / sc.name
    _cli()._prepare_out(out_dir, given=True)
    _cli()._compile_notice()
    resume = "rerun the same command to resume"
    try:  # CampaignError (2), EngineUnavailableError (2), EngineError (1), OutputError (1): by the command group
        run = run_campaign(sc, out_dir, engine=engine, workers=workers, address=address, fresh=fresh,
                           chunk=chunk_size, progress=True, command=sys.argv)
    except KeyboardInterrupt:
        _cli()._fail(f"interrupted: the finished flights are in {out_dir}; {resume}", code=EXIT_INTERRUPTED)
    if run.interrupted:
        done = run.done_before + run.flown
        _cli()._fail(f"interrupted: {done:,} of {run.n_flights:,} flights are in {out_dir}; {resume}",
                     code=EXIT_INTERRUPTED)
    report = campaign_report(out_dir) if run.done_before + run.flown else None
    if as_json:
        click.echo(json.dumps({"run": run.as_dict(), "summary": report.summary if report else [],
                               "files": {k: str(v) for k, v in (report.paths if report else {}).items()}},
                              indent=2, allow_nan=False))
    else:
        if report:
            click.echo(report.text)
        rate = f", {run.flights_per_s:.1f} flights/s" if run.flights_per_s else ""
        click.echo(f"flew {run.flown:,} flights ({run.done_before:,} already done) in {run.wall_s:.1f} s{rate} "
                   f"on {run.engine} x {run.workers}; wrote {out_dir}/flights.parquet, summary.csv, summary.md, "
                   "report.html")
    errors = sum(s["errors"] for s in report.summary) if report else 0
    if errors:
        click.echo(f"warning: {errors:,} flights failed (status \"error\"): their messages are in the error column "
                   f"of {out_dir}/flights.parquet and in report.html", err=True)


@click.command("campaign-report", short_help="Summarise a campaign folder's flights.")
@click.argument("folder", type=click.Path(file_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
def campaign_report_command(folder: Path, as_json: bool) -> None:
    """Summarise the campaign in FOLDER: per group n, collision and goal rates with 95 % intervals,
    clearances, tilt, filter times; writes summary.csv, summary.md and report.html there."""
    _need_pyarrow()
    from quadcbf.campaigns.report import campaign_report

    try:
        report = campaign_report(folder)
    except FileNotFoundError as err:  # no results there: an input to fix, not a failed write
        _cli()._fail(str(err))
    click.echo(json.dumps(report.summary, indent=2, allow_nan=False) if as_json else report.text)


