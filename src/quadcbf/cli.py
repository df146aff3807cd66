"""The quadcbf command line: run one scenario, reproduce the paper, animate, benchmark.

Exit codes, the same for every command (README, "Exit codes"; quadcbf/errors.py maps exceptions to them):

- 0: done.
- 1: a failure while flying or writing: a flight that diverged (FlightDivergedError), a result that
  could not be written (a full disk, a permission, a path too long: OutputError).
- 2: bad input or options, refused before anything flies: a scenario file, an option value, an output
  folder that cannot be created or written.
- 130: interrupted (Ctrl-C); files completed before it are kept, temporary ones removed.

Errors go to stderr as one line without a traceback: a scenario file's as ``error: file: key: reason``,
an option's as ``error: --option: reason``, a diverged flight as ``error: file: the flight diverged at
...``, a failed write as ``error: path: reason``; an option value click itself refuses (an unknown
``--filter`` or ``--solver``, ``--out`` naming a file) as click's ``Error: Invalid value for ...`` after
the command's usage line. Names quoted in a message (a scenario name, a path) have their control
characters escaped, so a message is always one line.

A flight that flies but loses its mission (final position error above 1 m, or tilted past 90 deg)
still exits 0, with a one-line ``warning: ...`` on stderr after its metrics. A flight big enough to
take long or much memory is announced on stderr before it flies (``note: ...``).
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import click

from quadcbf.cli_options import FlightBar, command_line, overrides, parse_formats, plot_options, set_option
from quadcbf.cli_options import summary_text as _summary
from quadcbf.control.gains import CONTROLLER_PRESETS
from quadcbf.errors import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED, OutputError, exit_code, one_line, os_reason
from quadcbf.safety.config import FILTERS, SOLVERS

LOST_POSITION_ERROR_M = 1.0
"""A final position error above this means the vehicle did not track the mission."""
LOST_TILT_DEG = 90.0
"""So does tilting past this (upside down), at any time of the flight."""
COMPILE_NOTICE = ("compiling the flight kernels once (about 2 minutes; cached afterwards; `quadcbf kernels status` "
                  "says whether prebuilt ones fit this machine)")


def _fail(message: str, code: int = EXIT_BAD_INPUT) -> NoReturn:
    click.echo(f"error: {one_line(message)}", err=True)
    sys.exit(code)


def _message(exc: BaseException) -> str:
    """The one-line text of an error the command line reports (see errors.exit_code)."""
    if isinstance(exc, OSError) and not isinstance(exc, OutputError):
        reason = os_reason(exc)
        return f"{os.fsdecode(exc.filename)}: {reason}" if exc.filename is not None else reason
    return str(exc) or type(exc).__name__


def _quiet_stdout() -> None:
    """After a broken pipe on stdout (``quadcbf scenarios | head -1``): send the rest to /dev/null, so
    the interpreter's final flush does not print a second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


class Commands(click.Group):
    """The command group: every command's failures become one line and the documented exit code."""

    def invoke(self, ctx: click.Context):
        ctx.meta["quadcbf.argv"] = ["quadcbf", *getattr(ctx, "_protected_args", []), *ctx.args]  # provenance
        try:
            return super().invoke(ctx)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException):
            raise
        except KeyboardInterrupt:
            _fail("interrupted", EXIT_INTERRUPTED)
        except BrokenPipeError:
            _quiet_stdout()
            sys.exit(EXIT_FAILURE)
        except Exception as exc:
            code = exit_code(exc)
            if code is None:
                raise  # a bug: the traceback is what a report needs
            _fail(_message(exc), code)


def _load(scenario: str, sets: tuple[str, ...] = ()):
    from quadcbf.cli_options import load

    return load(scenario, sets)  # ScenarioError: exit 2, by Commands


def _prepare_out(out_dir: Path, given: bool = True) -> Path | None:
    """Create the output directory and prove it writable, before any flight (exit 2 if not).

    Returns the outermost directory this created (None if it existed), for ``_output_folder`` to
    remove again, if still empty, when the command fails. ``given``: the user named it with --out
    (the message then says so)."""
    from quadcbf.atomic_files import probe_writable

    label = "--out: " if given else ""
    try:
        if out_dir.exists() and not out_dir.is_dir():
            _fail(f"{label}{out_dir} is a file, not a directory")
        missing = [d for d in (out_dir, *out_dir.parents) if not d.exists()]
        out_dir.mkdir(parents=True, exist_ok=True)
        probe_writable(out_dir)
    except OSError as exc:
        culprit = f" ({os.fsdecode(exc.filename)})" if exc.filename and Path(os.fsdecode(exc.filename)) != out_dir \
            else ""
        _fail(f"{label}cannot write to {out_dir}: {os_reason(exc)}{culprit}")
    return missing[-1] if missing else None


def _remove_empty(out_dir: Path, created: Path | None) -> None:
    """Remove out_dir and its parents up to ``created`` while they are empty (nothing was written)."""
    if created is None:
        return
    for d in (out_dir, *out_dir.parents):
        try:
            d.rmdir()  # only succeeds on an empty directory
        except OSError:
            return
        if d == created:
            return


@contextmanager
def _output_folder(out_dir: Path, given: bool = True) -> Iterator[Path]:
    """``_prepare_out``, and on any failure of the command (a diverged flight, a failed write, Ctrl-C)
    the folders it made are removed again while they are empty."""
    created = _prepare_out(out_dir, given)
    try:
        yield out_dir
    except BaseException:
        _remove_empty(out_dir, created)
        raise


def _kernels_cached() -> bool:
    """Whether numba's on-disk cache holds the flight loop (its index file exists): a cheap file check."""
    from quadcbf.simulation import loop

    try:  # where numba itself caches the loop (beside the source, or NUMBA_CACHE_DIR, or a user cache)
        return Path(loop.fly._cache._cache_file._index_path).is_file()
    except AttributeError:  # another numba version: the usual place, beside the source
        return any((Path(loop.__file__).parent / "__pycache__").glob("loop.fly-*.nbi"))


def _compile_notice() -> None:
    """Before a process's first flight: say so on stderr if the flight kernels still have to compile."""
    if not _kernels_cached():
        click.echo(COMPILE_NOTICE, err=True)


def _tracking_warning(metrics: dict) -> str | None:
    """A one-line warning when the numbers show that the vehicle lost the mission, else None."""
    signs = []
    if metrics["final_position_error_m"] > LOST_POSITION_ERROR_M:
        signs.append(f"final position error {metrics['final_position_error_m']:.2f} m > {LOST_POSITION_ERROR_M:g} m")
    if metrics["max_tilt_deg"] > LOST_TILT_DEG:
        signs.append(f"max tilt {metrics['max_tilt_deg']:.1f} deg > {LOST_TILT_DEG:g} deg")
    if not signs:
        return None
    return f"warning: the vehicle did not track the mission ({'; '.join(signs)})"


def _warn_if_lost(metrics: dict) -> None:
    warning = _tracking_warning(metrics)
    if warning:
        click.echo(warning, err=True)


def _announce_size(scenario) -> None:
    """Before a large flight: its estimated memory and time on stderr (scenarios/limits.py)."""
    from quadcbf.scenarios.limits import flight_size, size_notice

    notice = size_notice(flight_size(scenario.duration_s, scenario.control_hz, scenario.physics_hz,
                                      len(scenario.obstacles)))
    if notice:
        click.echo(f"note: {notice}", err=True)


def _fly(scenario, filter_name: str | None = None, solver: str | None = None):
    """simulate(), after the notices a user should see first (compilation, a large flight)."""
    from quadcbf.simulation.runner import simulate

    _announce_size(scenario)
    _compile_notice()
    return simulate(scenario, filter_name, solver)


def _ffmpeg_note() -> None:
    """After writing animations: say on stderr when no MP4 could be written."""
    from quadcbf.reporting.animation import ffmpeg_available

    if not ffmpeg_available():
        click.echo("note: no ffmpeg found, so no MP4 was written (the GIF is complete); install ffmpeg for an MP4",
                   err=True)


@click.group(cls=Commands)
@click.version_option(package_name="quadcbf")
def main() -> None:
    """Safe quadrotor flight: Iris dynamics, SE(3) control, minimum-snap, C3BF safety filters."""


@main.command(short_help="Fly one scenario and report its metrics.")
@click.argument("scenario")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Directory for flight.npz and metrics.json (default runs/<scenario>/<filter>).")
@click.option("--filter", "filter_name", type=click.Choice(FILTERS), default=None,
              help="Override the scenario's [safety] filter.")
@click.option("--solver", type=click.Choice(SOLVERS), default=None, help="Override the QP solver.")
@click.option("--json", "as_json", is_flag=True, help="Print the metrics as JSON on stdout.")
@click.option("--plots", is_flag=True, help="Also write the seven plots of the flight.")
@click.option("--video", is_flag=True, help="Also write an animation (GIF, and MP4 when ffmpeg exists).")
@set_option
@plot_options
def run(scenario: str, out_dir: Path | None, filter_name: str | None, solver: str | None, as_json: bool,
        plots: bool, video: bool, sets: tuple[str, ...], formats: str, dpi: int, titles: str) -> None:
    """Fly SCENARIO (a TOML file or a shipped scenario name) and report its metrics.

    Writes flight.npz (the full log: `quadcbf plot` and `quadcbf animate` replay it) and metrics.json
    (metrics, provenance, the scenario's parameters); only these, and the plots or the animation when
    asked for, are replaced: other files in the folder are kept."""
    import time

    from quadcbf.campaigns.provenance import provenance
    from quadcbf.output_paths import default_run_dir
    from quadcbf.reporting.flight_files import save_flight

    start = time.perf_counter()
    fmts = parse_formats(formats)
    sc = _load(scenario, sets)
    given = out_dir is not None
    out_dir = out_dir or default_run_dir(sc.name, filter_name or sc.safety.filter)
    with _output_folder(out_dir, given):
        log = _fly(sc, filter_name, solver)
        record = save_flight(log, out_dir, plots=plots, video=video, formats=fmts, dpi=dpi, titles=titles,
                             provenance=provenance(command_line()))
    metrics = record["metrics"]
    if as_json:
        click.echo(json.dumps(json.loads((out_dir / "metrics.json").read_text()), indent=2, allow_nan=False))
    else:
        click.echo(_summary(metrics))
        click.echo(f"written to {one_line(str(out_dir))} (command wall time {time.perf_counter() - start:.1f} s)")
    if video:
        _ffmpeg_note()
    _warn_if_lost(metrics)


@main.command(short_help="Animate a scenario's flight or a saved one.")
@click.argument("source", metavar="SCENARIO_OR_FLIGHT")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Directory for animation.gif (and .mp4) (default runs/<scenario>/<filter>, or a saved "
                   "flight's own folder).")
@click.option("--filter", "filter_name", type=click.Choice(FILTERS), default=None,
              help="Override the scenario's [safety] filter.")
@click.option("--view", type=click.Choice(("top", "side")), default="top", show_default=True,
              help="Top-down, or the side view (along-track distance vs height).")
@click.option("--speed", type=click.FloatRange(min=0.01, max=100.0), default=1.0, show_default=True,
              help="Playback speed against real time (a long flight is sped up further to fit 600 frames).")
@set_option
def animate(source: str, out_dir: Path | None, filter_name: str | None, view: str, speed: float,
            sets: tuple[str, ...]) -> None:
    """Animate SCENARIO_OR_FLIGHT: fly a scenario (TOML file or shipped name), or replay a saved
    flight.npz without flying it again (GIF, and MP4 when ffmpeg is installed)."""
    from quadcbf.cli_replay import load_flight, replayed
    from quadcbf.output_paths import default_run_dir
    from quadcbf.reporting.animation import animate_flight
    from quadcbf.simulation.metrics import flight_metrics

    saved = replayed(source)
    if saved is not None:
        if filter_name or sets:
            _fail("--filter/--set: a saved flight is replayed as it flew; fly the scenario to change it")
        log = load_flight(saved)
        out_dir, given = out_dir or saved.parent, True
        with _output_folder(out_dir, given):
            metrics = flight_metrics(log)
            paths = animate_flight(log, out_dir / "animation.gif", speed=speed, view=view)
    else:
        sc = _load(source, sets)
        given = out_dir is not None
        out_dir = out_dir or default_run_dir(sc.name, filter_name or sc.safety.filter)
        with _output_folder(out_dir, given):
            log = _fly(sc, filter_name)
            metrics = flight_metrics(log)  # before writing: a flight without finite metrics leaves nothing
            paths = animate_flight(log, out_dir / "animation.gif", speed=speed, view=view)
    for path in paths:
        click.echo(f"wrote {one_line(str(path))}")
    _ffmpeg_note()
    _warn_if_lost(metrics)


@main.command(short_help="Reproduce the seed paper's tables and plots.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False, path_type=Path), default=Path("paper_out"),
              show_default=True, help="Directory for report.html, results.json, the tables and one folder per flight.")
@click.option("--filters", default="none,c3bf", show_default=True,
              help=f"Comma-separated filters from: {', '.join(FILTERS)}.")
@click.option("--scenarios", "scenario_list", default=None, metavar="NAME_OR_PATH,...",
              help="Comma-separated scenarios (shipped names or TOML files) instead of the paper's.")
@click.option("--no-video", is_flag=True, help="Skip the animations.")
@click.option("--no-robust", is_flag=True,
              help="Skip the rows flown with [safety] robust = \"auto\" (one per scenario and filter but none).")
@click.option("--controller", type=click.Choice(tuple(CONTROLLER_PRESETS)), default=None,
              help="Fly every scenario with this [controller] preset: 'lee' (the full geometric law, the "
                   "scenarios' default) or 'pegasus-example' (the law the seed flew: K_i = 1.5, no moment "
                   "feed-forward).")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Processes that draw the plots and animations while the next flights fly (default: the number "
                   "of cores; 1: drawn in this process). The files are the same for any number.")
@set_option
@plot_options
def paper(out_dir: Path, filters: str, scenario_list: str | None, no_video: bool, no_robust: bool,
          controller: str | None, workers: int | None, sets: tuple[str, ...], formats: str, dpi: int,
          titles: str) -> None:
    """Reproduce the seed paper: all scenarios x filters, Tables IV-VI, seven plots per flight, report.html."""
    import time

    from quadcbf.paper import flight_count, paper_scenarios, run_paper
    from quadcbf.reporting.tables import format_terminal_tables

    start = time.perf_counter()
    names = list(dict.fromkeys(f.strip() for f in filters.split(",") if f.strip()))  # duplicates flown once
    unknown = [f for f in names if f not in FILTERS]
    if not names:
        _fail(f"--filters: no filter given; choose from {', '.join(FILTERS)}")
    if unknown:
        _fail(f"--filters: unknown filter(s) {', '.join(unknown)}; choose from {', '.join(FILTERS)}")
    fmts = parse_formats(formats)
    chosen = None
    if scenario_list is not None:
        chosen = list(dict.fromkeys(n.strip() for n in scenario_list.split(",") if n.strip()))
        if not chosen:
            _fail("--scenarios: no scenario given (shipped names, see `quadcbf scenarios`, or TOML files)")
    changes = overrides(sets)
    scenarios = paper_scenarios(chosen, controller, changes) if (chosen or changes) else None  # refused before flying
    with _output_folder(out_dir):  # kept if any flight finished (results.json is written per flight)
        _compile_notice()
        bar = FlightBar(flight_count(scenarios or paper_scenarios(), names, not no_robust))
        try:
            results = run_paper(out_dir, names, video=not no_video, progress=bar.start, controller=None
                                if scenarios else controller, scenarios=scenarios, formats=fmts, dpi=dpi,
                                titles=titles, command=command_line(), robust=not no_robust, workers=workers)
        finally:
            bar.close()
    click.echo(format_terminal_tables(results))
    if not no_video:
        _ffmpeg_note()
    click.echo(f"\nwrote {out_dir}/report.html, results.json, tables.md and CSVs; command wall time "
               f"{time.perf_counter() - start:.1f} s (with the one-off kernel compile or load)")


@main.command(short_help="Benchmark flights, filters, min-snap, peers.")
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

    _compile_notice()
    results = run_benchmarks(quick=quick, paper_command=None if quick else paper_command)
    click.echo(json.dumps(results, indent=2) if as_json else format_table(results))


@main.command("export-mjcf", short_help="Write a scenario's MuJoCo model (MJCF).")
@click.argument("scenario")
@click.option("--out", "out_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="The MJCF file to write (default <scenario name>.xml).")
@click.option("--contacts/--no-contacts", default=None,
              help="Colliding geoms (default: the scenario's [sim] contacts).")
def export_mjcf(scenario: str, out_path: Path | None, contacts: bool | None) -> None:
    """Write SCENARIO's vehicle, obstacles and ground as an MJCF model for MuJoCo (no MuJoCo needed)."""
    from quadcbf.atomic_files import write_text_atomic
    from quadcbf.integrations.mjcf import scenario_mjcf

    sc = _load(scenario)
    path = out_path or Path(f"{sc.name}.xml")
    write_text_atomic(path, scenario_mjcf(sc, contacts))
    click.echo(f"wrote {one_line(str(path))}")


@main.command("scenarios", short_help="List shipped scenarios, or print one's path.")
@click.option("--path", "path_of", default=None, metavar="NAME",
              help="Print where the shipped scenario NAME's TOML file lives (to copy it and edit).")
def list_scenarios(path_of: str | None) -> None:
    """List the shipped scenarios (or, with --path NAME, print one's file)."""
    from quadcbf.scenarios.library import missing_hint, shipped_scenarios
    from quadcbf.scenarios.loader import load_scenario

    shipped = shipped_scenarios()
    if path_of is not None:
        if path_of not in shipped:
            _fail(f"--path: {path_of}: no shipped scenario of that name{missing_hint(path_of)}")
        click.echo(str(shipped[path_of]))
        return
    width = max(len(name) for name in shipped)
    for name, path in shipped.items():
        click.echo(f"{name:{width}s}  {load_scenario(path).description}")


from quadcbf.cli_campaign import campaign, campaign_report_command  # noqa: E402  (needs the helpers above)
from quadcbf.cli_kernels import kernels  # noqa: E402  (the command group above must exist first)
from quadcbf.cli_replay import plot_command  # noqa: E402  (the command group above must exist first)

main.add_command(plot_command)
main.add_command(campaign)
main.add_command(campaign_report_command)
main.add_command(kernels)

if __name__ == "__main__":
    main()
