"""Reproduce the seed paper: every scenario with each filter, tables, seven plots per flight, report.

Results are written as they finish (each flight's data, metrics and plots, and results.json
rewritten atomically after every flight), so an interrupted campaign keeps what it completed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import Future
from dataclasses import replace
from pathlib import Path

import numpy as np

from quadcbf.atomic_files import write_json_atomic, write_text_atomic
from quadcbf.control.gains import ControllerGains
from quadcbf.output_paths import safe_folder_name
from quadcbf.scenarios.library import PAPER_SCENARIOS
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.waypoints import WaypointMission
from quadcbf.vehicle import GRAVITY_M_S2

DEFAULT_FILTERS = ("none", "c3bf")
ROBUST_SUFFIX = ", robust auto"
"""The report's extra row per scenario and filter: the same flight with ``[safety] robust = "auto"``."""


def robust_variant(scenario: Scenario) -> Scenario:
    """The scenario with the robust settings derived from its own imperfections (docs/safety.md)."""
    return replace(scenario, safety=replace(scenario.safety, robust="auto"))


def robust_filters(scenario: Scenario, filters: Sequence[str]) -> list[str]:
    """The filters a scenario also flies with robust = "auto": every filter but none, where the file itself
    leaves robust off (a file with robust settings already has its row)."""
    return [f for f in filters if f != "none"] if scenario.safety.robust == "off" else []


def robust_settings_text(robust: dict) -> str:
    """The bounds robust = "auto" chose for one flight (the log's meta "robust"), with where each came from."""
    sources = robust.get("sources", {})

    def bound(key: str, label: str, unit: str) -> str:
        live = {"position_error_m": "live_position_error", "velocity_error_m_s": "live_velocity_error"}.get(key)
        if live and robust.get(live):
            return f"{label} live (the estimator's 3 sigma, every tick)"
        why = f" ({sources[key]})" if key in sources else ""
        return f"{label} {robust[key]:.3g} {unit}{why}"

    center, error = robust["gain_center"], robust["gain_error"]  # safety/robust.gain_bounds
    lo, hi = (center - error, center + error) if error > 0 else (1.0, 1.0)
    return "; ".join([bound("disturbance_accel_m_s2", "disturbance_accel", "m/s^2"),
                      f"vertical {robust['disturbance_vertical_m_s2']:.3g} m/s^2",
                      f"thrust gain in [{lo:.3g}, {hi:.3g}]",
                      bound("position_error_m", "position_error", "m"),
                      bound("velocity_error_m_s", "velocity_error", "m/s"),
                      bound("latency_s", "latency", "s"), bound("obstacle_error_m", "obstacle_error", "m")])


def robust_note(settings: dict[str, dict]) -> str:
    """The report's note on the robust rows: per scenario, the margins robust = "auto" used."""
    from quadcbf.safety.tilt import TILT_LIMIT_DEG

    lines = "; ".join(f"{name}: {robust_settings_text(robust)}" for name, robust in settings.items())
    return (f'The rows named ", robust auto" fly the same scenario with [safety] robust = "auto": every bound the '
            f"file leaves out is derived from its own wind, plant, sensing and motor lag (docs/safety.md), the "
            f"collision cone is speed-normalised, and the command (velocity level) or the attitude (rotor level) "
            f"is kept within {TILT_LIMIT_DEG:g} deg of tilt. The margins used: {lines}.")


def flight_count(scenarios: Sequence[Scenario], filters: Sequence[str], robust: bool = True) -> int:
    """How many flights run_paper flies: every scenario x filter, and the robust rows."""
    return sum(len(filters) + (len(robust_filters(sc, filters)) if robust else 0) for sc in scenarios)


def edge_case_note(scenario: Scenario, metrics_by_filter: dict[str, dict]) -> str:
    """Why the edge case collides: the deceleration needed against what the rotors can give."""
    ob = scenario.obstacles[0]
    speed = float(np.linalg.norm(scenario.initial_velocity_m_s))
    safe_radius = ob.radius_m + scenario.vehicle_radius_m
    gap = float(np.linalg.norm(ob.center_m - scenario.initial_position_m)) - safe_radius
    needed = speed**2 / (2.0 * gap)
    thrust_acc = 4 * scenario.vehicle.max_rotor_thrust_n / scenario.vehicle.mass_kg
    available = float(np.sqrt(max(thrust_acc**2 - GRAVITY_M_S2**2, 0.0)))
    outcome = "; ".join(
        f"{name}: {'collision' if m['collision'] else 'no collision'}, min clearance {m['min_clearance_m']:.2f} m"
        for name, m in metrics_by_filter.items())
    return (f"The vehicle starts {gap:.2f} m from the safe radius ({safe_radius:.2f} m) of the sphere, moving "
            f"towards it at {speed:.1f} m/s. Stopping in that distance needs v^2/(2 d) = {needed:.1f} m/s^2 of "
            f"deceleration; with all four rotors at full thrust the {scenario.vehicle.name} can give at most "
            f"{available:.1f} m/s^2 horizontally while holding its weight, before the attitude has even turned. "
            f"The state is outside the recoverable set, so no safety filter can prevent the collision. "
            f"Outcome per filter: {outcome}.")


def flown_note(scenarios: Sequence[Scenario], controller: str | None) -> str:
    """What the report's flights used as nominal and as controller."""
    kinds = {"waypoints": [], "time": [], "path": []}
    for sc in scenarios:
        kind = "waypoints" if isinstance(sc.trajectory, WaypointMission) else sc.progress.mode
        kinds[kind].append(sc.name)
    parts = []
    if kinds["waypoints"]:
        parts.append(f"the seed's waypoint policy (v_nom = sat(0.8 (w - p), 1.5 m/s), a_d = 0; tracking error against "
                     f"the straight path) in {', '.join(kinds['waypoints'])}")
    if kinds["time"]:
        parts.append(f"a minimum-snap reference on the flight's clock in {', '.join(kinds['time'])}")
    if kinds["path"]:
        parts.append(f"a minimum-snap reference with path progress (it waits for the vehicle) in "
                     f"{', '.join(kinds['path'])}")
    law = ("the seed's own controller, the Pegasus example's law (controller preset 'pegasus-example': "
           "k_x = 10, k_v = 8.5, K_i = 1.5, k_R = 3.5, k_Omega = 0.5, no moment or drag feed-forward)"
           if controller == "pegasus-example" else
           "the full geometric law of Lee et al. with flatness and drag feed-forward (controller preset 'lee')")
    return f"Nominal: {'; '.join(parts)}. Controller: {law}."


def paper_scenarios(names: Sequence[str | Path | Scenario] | None = None, controller: str | None = None,
                    overrides: dict | None = None) -> list[Scenario]:
    """The scenarios a comparison flies: the paper's (default), or shipped names, TOML paths and Scenario
    objects; ``overrides`` (dotted keys, as ``--set``) applied to each file before it is validated."""
    from quadcbf.scenarios.overrides import load_with_overrides

    chosen = list(PAPER_SCENARIOS) if names is None else list(names)
    scenarios = [n if isinstance(n, Scenario) else load_with_overrides(n, overrides) for n in chosen]
    if controller is not None:
        scenarios = [replace(sc, gains=ControllerGains.preset(controller, sc.vehicle)) for sc in scenarios]
    return scenarios


def results_document(results: list[dict], scenarios: Sequence[Scenario], provenance: dict) -> dict:
    """What results.json holds: the run's provenance, each scenario's parameters, one metrics object per flight."""
    from quadcbf.scenarios.parameters import scenario_parameters

    return {"provenance": provenance, "scenarios": {sc.name: scenario_parameters(sc) for sc in scenarios},
            "flights": results}


def run_paper(out_dir: str | Path, filters: Sequence[str] = DEFAULT_FILTERS, plots: bool = True,
              video: bool = True, progress: Callable[[str], None] | None = None,
              controller: str | None = None, scenarios: Sequence[str | Path | Scenario] | None = None,
              overrides: dict | None = None, formats: Sequence[str] = ("png",), dpi: int | None = None,
              titles: str = "full", command: list[str] | None = None, robust: bool = True,
              workers: int | None = None) -> list[dict]:
    """Fly every scenario with every filter; write results, tables, plots and report.html.

    ``robust``: also fly each filter but none with robust = "auto" (robust_filters), as table rows named
    "<filter>, robust auto" (their flight files are written, without plots or animation); the plain rows are
    the seed's filter, unchanged.

    ``scenarios``: the paper's by default, or names, paths and Scenario objects (``paper_scenarios``). A
    filter named twice is flown once (the first mention keeps its place). ``controller``: a [controller]
    preset flown in every scenario instead of the files' own (None: as the files say, the "lee" law). The
    flights of one scenario are plotted on shared axes; every flight (the baseline too) is animated with
    ``video``. ``formats``, ``dpi``, ``titles``: as for ``plot_flights`` (the report always gets PNGs).
    ``workers``: processes that draw the plots and animations while the next flights fly (reporting/render_pool.py;
    None: one per core, 1: drawn here, in turn); the files are the same for any number.
    ``progress(label)`` is called as each flight starts, and once more before waiting for the last drawings.
    Returns the metrics of every flight.
    """
    from quadcbf.campaigns.provenance import provenance
    from quadcbf.reporting.flight_files import ANIMATION_FILES, remove_files, save_flight
    from quadcbf.reporting.html_report import write_report
    from quadcbf.reporting.plots import DPI
    from quadcbf.reporting.render_pool import RenderPool, draw_animation, draw_plots
    from quadcbf.reporting.tables import tables_markdown, write_table_csvs

    filters = list(dict.fromkeys(filters))
    out = Path(out_dir)
    flown_scenarios = paper_scenarios(scenarios, controller, overrides)
    prov = provenance(command)
    formats = tuple(dict.fromkeys(("png", *formats)))
    flights, results, edge, robust_settings = [], [], {}, {}
    drawings: list[tuple[list[dict], str, Future]] = []  # (the flights' records, their key, the drawing)
    with RenderPool(workers) as pool:
        for scenario in flown_scenarios:
            logs, dirs = [], []
            for name in filters:
                if progress:
                    progress(f"{scenario.name} / {name}")
                log = simulate(scenario, name)
                folder = out / safe_folder_name(scenario.name) / safe_folder_name(name)
                record = save_flight(log, folder, plots=False, video=False, provenance=prov)
                results.append(record.pop("metrics"))
                flights.append(record)
                logs.append(log)
                dirs.append(folder)
                write_json_atomic(out / "results.json", results_document(results, flown_scenarios, prov))
                if scenario.name == "edge_close_obstacle":
                    edge[name] = results[-1]
                if video:
                    remove_files(folder, ANIMATION_FILES)
                    drawings.append(([record], "animation", pool.submit(draw_animation, log, folder / "animation.gif")))
            if plots:
                drawings.append((flights[-len(logs):], "plots",
                                 pool.submit(draw_plots, logs, dirs, dpi or DPI, formats, titles)))
            for name in robust_filters(scenario, filters) if robust else ():
                label = name + ROBUST_SUFFIX
                if progress:
                    progress(f"{scenario.name} / {label}")
                log = simulate(robust_variant(scenario), name)
                log.meta["filter"] = label
                folder = out / safe_folder_name(scenario.name) / safe_folder_name(f"{name}-robust-auto")
                record = save_flight(log, folder, plots=False, video=False, provenance=prov)
                results.append(record.pop("metrics"))
                flights.append(record)
                robust_settings[scenario.name] = log.meta["robust"]
                write_json_atomic(out / "results.json", results_document(results, flown_scenarios, prov))
        if progress and pool.workers > 1 and drawings:
            progress("drawing the plots and animations")
        for records, key, drawing in drawings:
            drawn = drawing.result()
            for record, value in zip(records, drawn if key == "plots" else [drawn], strict=True):
                record[key] = value
    notes = {"What was flown": flown_note(flown_scenarios, controller)}
    if robust_settings:
        notes["The robust rows and their margins"] = robust_note(robust_settings)
    edge_scenario = next((s for s in flown_scenarios if s.name == "edge_close_obstacle"), None)
    if edge_scenario is not None and edge and edge_scenario.obstacles:
        notes["The edge case: why the collision is unavoidable"] = edge_case_note(edge_scenario, edge)
    write_text_atomic(out / "tables.md", tables_markdown(results))
    write_table_csvs(results, out)
    write_report(out, results, flights, notes, provenance=prov,
                 parameters=results_document([], flown_scenarios, prov)["scenarios"])
    return results
