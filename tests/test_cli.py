"""The command line end to end: run, errors, and the paper reproduction with its files."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from helpers import axes_pixels, recording_axes_boxes, shows_data
from quadcbf.cli import main
from quadcbf.scenarios import limits
from quadcbf.scenarios.library import PAPER_SCENARIOS

README = Path(__file__).resolve().parents[1] / "README.md"

PLOTS = ("trajectory_3d.png", "top_down.png", "side_view.png", "tracking_error.png", "velocity.png", "distance.png",
         "attitude.png")
METRIC_KEYS = {"scenario", "filter", "duration_s", "rmse_m", "mae_m", "min_center_distance_m", "safe_radius_m",
               "min_clearance_m", "collision", "first_collision_time_s", "final_position_error_m", "max_tilt_deg",
               "max_speed_m_s", "filter_time_us", "filter_active_fraction", "infeasible_steps",
               "max_velocity_correction_m_s", "max_thrust_correction_n", "wall_time_s", "loop_time_s",
               "real_time_factor", "min_rotor_clearance_m", "rotor_collision"}


def test_run_json_prints_the_metrics_contract_and_writes_the_flight(tmp_path):
    result = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--out", str(tmp_path), "--json"])
    assert result.exit_code == 0, result.output
    metrics = json.loads(result.output)
    assert set(metrics) >= METRIC_KEYS
    assert metrics["filter"] == "c3bf" and metrics["collision"] is False and metrics["min_clearance_m"] > 0
    assert set(metrics["filter_time_us"]) == {"mean", "p50", "p99", "max"}
    assert json.loads((tmp_path / "metrics.json").read_text()) == metrics
    assert (tmp_path / "flight.npz").stat().st_size > 0


def test_run_filter_override_collides_without_the_filter(tmp_path):
    result = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--filter", "none", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    assert "collision" in result.output and "yes" in result.output
    assert re.search(r"min rotor-disc clearance \(m\)\s+-\d\.\d{3}\n", result.output), result.output
    assert re.search(r"rotor discs touch\s+yes\n", result.output), result.output
    assert json.loads((tmp_path / "metrics.json").read_text())["first_collision_time_s"] > 0


def test_bad_scenario_is_a_clear_error_without_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration = 5.0\n[trajectory]\nkind = "hover"\nposition = [0, 0, 1]\n'
                   '[[obstacles]]\nshape = "sphere"\ncenter = [0, 0, 1]\nradius = -1.0\n')
    result = CliRunner().invoke(main, ["run", str(bad)])
    assert result.exit_code == 2
    assert "bad.toml" in result.output and "obstacles[0].radius" in result.output
    assert "Traceback" not in result.output
    missing = CliRunner().invoke(main, ["run", str(tmp_path / "nope.toml")])
    assert missing.exit_code == 2 and "not found" in missing.output
    folder = CliRunner().invoke(main, ["run", str(tmp_path)])
    assert folder.exit_code == 2 and "is a directory, not a scenario file" in folder.output
    typo = CliRunner().invoke(main, ["run", "sec6_two_sphere"])
    assert typo.exit_code == 2
    assert typo.stderr == ("error: sec6_two_sphere: scenario file not found; did you mean 'sec6_two_spheres'? "
                           "(`quadcbf scenarios` lists the shipped scenarios)\n")


def test_a_diverging_flight_is_an_error_with_exit_1(tmp_path, monkeypatch):
    """1 Hz physics and control (allowed here by lowering the loader's floor) really diverge: exit 1, no NaN."""
    monkeypatch.setattr(limits, "MIN_CONTROL_HZ", 0.5)
    path = tmp_path / "slow.toml"
    path.write_text('name = "slow"\nduration = 10.0\n[sim]\nphysics_hz = 1\ncontrol_hz = 1\n[trajectory]\n'
                    'kind = "minsnap"\nwaypoints = [[0, 0, 1], [4, 0, 1]]\nspeed = 1.0\n')
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out" / "slow"), "--json"])
    assert result.exit_code == 1, result.output
    assert re.search(r"^error: .*slow\.toml: the flight diverged at t = \d", result.stderr, re.M)
    assert "Traceback" not in result.output and "NaN" not in result.output
    assert not (tmp_path / "out").exists()  # the directories made for the flight are gone again
    kept = tmp_path / "kept"
    (kept / "old.txt").parent.mkdir()
    (kept / "old.txt").write_text("an earlier result")
    assert CliRunner().invoke(main, ["run", str(path), "--out", str(kept)]).exit_code == 1
    assert (kept / "old.txt").read_text() == "an earlier result"  # nothing that existed is touched


def test_huge_gains_are_refused_before_flying(tmp_path):
    path = tmp_path / "gain.toml"
    path.write_text('name = "gain"\nduration = 2.0\n[trajectory]\nkind = "hover"\nposition = [0, 0, 1]\n'
                    '[controller]\nk_position = 1e300\n')
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2 and "Traceback" not in result.output
    assert "gain.toml: controller.k_position: must be between 0 and 10000, got 1e+300" in result.stderr


FLIP = ('name = "flip"\nduration = 1.0\n[initial]\nattitude_rpy_deg = [179, 0, 0]\n'
        '[trajectory]\nkind = "hover"\nposition = [0, 0, 1]\n')
HOVER = 'name = "hover"\nduration = 0.5\n[trajectory]\nkind = "hover"\nposition = [0, 0, 1]\n'


def test_a_lost_mission_warns_on_stderr_and_still_exits_0(tmp_path, monkeypatch):
    """Starting upside down (179 deg roll) the vehicle falls: run (also with --json) and animate say so."""
    import quadcbf.cli
    import quadcbf.reporting.animation

    monkeypatch.setattr(quadcbf.cli, "_kernels_cached", lambda: True)  # no compile notice on stderr
    path = tmp_path / "flip.toml"
    path.write_text(FLIP)
    result = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "out"), "--json"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["max_tilt_deg"] > 90  # stdout stays pure JSON
    assert re.fullmatch(r"warning: the vehicle did not track the mission \(final position error \d+\.\d\d m > 1 m; "
                        r"max tilt 179\.0 deg > 90 deg\)\n", result.stderr), result.stderr
    monkeypatch.setattr(quadcbf.reporting.animation, "animate_flight", lambda log, out, **kw: [out])
    shown = CliRunner().invoke(main, ["animate", str(path), "--out", str(tmp_path / "anim")])
    assert shown.exit_code == 0, shown.output
    assert re.search(r"^warning: the vehicle did not track the mission \(", shown.stderr, re.M), shown.stderr
    steady = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--out", str(tmp_path / "ok")])
    assert steady.exit_code == 0 and "warning" not in steady.stderr


def test_tracking_warning_thresholds():
    from quadcbf.cli import _tracking_warning

    assert _tracking_warning({"final_position_error_m": 1.0, "max_tilt_deg": 90.0}) is None
    assert _tracking_warning({"final_position_error_m": 1.5, "max_tilt_deg": 30.0}) == (
        "warning: the vehicle did not track the mission (final position error 1.50 m > 1 m)")
    assert _tracking_warning({"final_position_error_m": 0.1, "max_tilt_deg": 95.0}) == (
        "warning: the vehicle did not track the mission (max tilt 95.0 deg > 90 deg)")


def test_a_missing_kernel_cache_is_announced_before_flying(tmp_path, monkeypatch):
    import quadcbf.cli

    path = tmp_path / "hover.toml"
    path.write_text(HOVER)
    monkeypatch.setattr(quadcbf.cli, "_kernels_cached", lambda: False)
    cold = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "a")])
    assert cold.exit_code == 0, cold.output
    assert cold.stderr == f"{quadcbf.cli.COMPILE_NOTICE}\n"
    assert "about 2 minutes" in quadcbf.cli.COMPILE_NOTICE and "about 2 minutes" in README.read_text()
    monkeypatch.setattr(quadcbf.cli, "_kernels_cached", lambda: True)
    warm = CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path / "b")])
    assert warm.exit_code == 0 and warm.stderr == ""


def test_the_kernel_cache_check_finds_the_compiled_loop(tmp_path):
    from quadcbf.cli import _kernels_cached

    path = tmp_path / "hover.toml"
    path.write_text(HOVER)
    assert CliRunner().invoke(main, ["run", str(path), "--out", str(tmp_path)]).exit_code == 0
    assert _kernels_cached()  # numba wrote the loop's index when it compiled (or it was there already)


def test_option_values_click_refuses_print_its_error_with_usage(tmp_path, no_flying):
    bad_filter = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--filter", "cbf"])
    assert bad_filter.exit_code == 2
    assert re.match(r"Usage: \S+ run \[OPTIONS\] SCENARIO\n", bad_filter.stderr)
    assert "Error: Invalid value for '--filter'" in bad_filter.stderr
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    out_file = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--out", str(a_file)])
    assert out_file.exit_code == 2 and "Error: Invalid value for '--out'" in out_file.stderr


def test_help_shows_every_command_description_whole():
    groups = [([], main), *(([name], command) for name, command in main.commands.items()
                            if isinstance(command, click.Group))]
    for path, group in groups:
        listing = CliRunner().invoke(main, [*path, "--help"]).output
        for name, command in group.commands.items():
            text = command.get_short_help_str(limit=45)
            assert not text.endswith("...") and len(text) <= 45, (*path, name)
            assert re.search(rf"^  {re.escape(name)} +{re.escape(text)}$", listing, re.M), (*path, name)


@pytest.fixture
def no_flying(monkeypatch):
    """Make any flight an error, to prove a command stopped before flying."""
    import quadcbf.paper
    import quadcbf.simulation.runner

    def refuse(*args, **kwargs):
        raise AssertionError("flew although the output directory is unusable")

    monkeypatch.setattr(quadcbf.simulation.runner, "simulate", refuse)
    monkeypatch.setattr(quadcbf.paper, "run_paper", refuse)


@pytest.mark.parametrize("command", [["run", "sec6_two_spheres"], ["animate", "sec6_two_spheres"], ["paper"]])
def test_unusable_out_is_reported_before_flying(tmp_path, no_flying, command):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    result = CliRunner().invoke(main, [*command, "--out", str(blocker / "sub")])
    assert result.exit_code == 2, result.output
    assert result.stderr.startswith(f"error: --out: cannot write to {blocker / 'sub'}: Not a directory")
    assert "Traceback" not in result.output


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes to read-only directories")
def test_read_only_out_is_reported_before_flying(tmp_path, no_flying):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    result = CliRunner().invoke(main, ["run", "sec6_two_spheres", "--out", str(locked)])
    assert result.exit_code == 2 and "error: --out: cannot write to" in result.stderr


def test_paper_filters_option(tmp_path, monkeypatch):
    import quadcbf.paper

    flown = []
    monkeypatch.setattr(quadcbf.paper, "run_paper", lambda out, names, **kw: flown.append(names) or [])
    empty = CliRunner().invoke(main, ["paper", "--out", str(tmp_path), "--filters", " , "])
    assert empty.exit_code == 2 and "error: --filters: no filter given; choose from none, c3bf" in empty.stderr
    unknown = CliRunner().invoke(main, ["paper", "--out", str(tmp_path), "--filters", "c3bf,cbf"])
    assert unknown.exit_code == 2 and "unknown filter(s) cbf;" in unknown.stderr
    twice = CliRunner().invoke(main, ["paper", "--out", str(tmp_path), "--filters", "c3bf,none,c3bf"])
    assert twice.exit_code == 0, twice.output
    assert flown == [["c3bf", "none"]]


def test_every_option_has_help_text():
    for name, command in main.commands.items():
        for param in command.params:
            if param.param_type_name == "option":
                assert param.help, f"{name} {param.opts}"


def test_readme_python_example_runs_from_another_directory(tmp_path):
    code = re.search(r"From Python:\n\n```python\n(.*?)```", README.read_text(), re.S).group(1)
    result = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, result.stderr
    assert float(result.stdout.strip()) > 0.0       # the C3BF's clearance on sec6_two_spheres
    assert (tmp_path / "flight.npz").is_file()


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    """One `quadcbf paper` run, with the axes boxes of every plot recorded as it drew them (in this process)."""
    out = tmp_path_factory.mktemp("paper")
    with recording_axes_boxes() as boxes:
        result = CliRunner().invoke(main, ["paper", "--out", str(out), "--workers", "1"])  # drawn here: recorded
    assert result.exit_code == 0, result.output
    return out, result.output, result.stderr, boxes


@pytest.fixture(scope="module")
def paper_dir(paper_run):
    return paper_run[:3]


def test_paper_progress_bar_counts_every_flight(paper_dir):
    _, _, stderr = paper_dir
    total = 3 * len(PAPER_SCENARIOS)  # none, c3bf, and c3bf with robust = "auto"
    shown = {int(n) for n in re.findall(rf"(?<!\d)(\d+)/{total}(?!\d)", stderr)}
    assert shown == set(range(total + 1)), stderr[-500:]


def test_paper_writes_every_plot_table_and_the_report(paper_dir):
    out, output, _ = paper_dir
    for name in ("report.html", "tables.md", "table_iv_tracking.csv", "table_v_safety.csv", "table_vi_timing.csv"):
        assert (out / name).stat().st_size > 0
    assert (out / "sec7_two_spheres" / "c3bf" / "animation.gif").exists()
    assert "Table V" in output and "Table VI" in output
    html = (out / "report.html").read_text()
    assert "edge case" in html.lower() and "m/s^2" in html
    assert "Rotor discs touch" in html and "With c3bf the real rotor discs would touch in" in html
    assert "with the bounding sphere clear (" in html and "sec7_two_cylinders_minsnap: rotor discs -0.0" in html


def test_every_section_vii_plot_shows_data_in_every_axes(paper_run):
    """The 56 plots of Section VII with the seed's waypoint policy and the 56 of its minimum-snap variant,
    judged by their pixels inside each axes (an empty axis fails)."""
    out, _, _, boxes = paper_run
    section7 = [s for s in PAPER_SCENARIOS if s.startswith("sec7")]
    plots = [out / s / f / p for s in section7 for f in ("none", "c3bf") for p in PLOTS]
    assert len(set(plots)) == 112
    for png in plots:
        crops = axes_pixels(png, boxes[png])
        assert crops and all(shows_data(c) for c in crops), png


def test_paper_baseline_collides_and_c3bf_keeps_the_safe_radius(paper_dir):
    out, _, _ = paper_dir
    results = json.loads((out / "results.json").read_text())["flights"]
    assert len(results) == 3 * len(PAPER_SCENARIOS)
    by = {(m["scenario"], m["filter"]): m for m in results}
    for scenario in PAPER_SCENARIOS:
        assert by[(scenario, "none")]["collision"], scenario
        if scenario.startswith("sec"):
            safe = by[(scenario, "c3bf")]
            assert not safe["collision"], scenario
            assert safe["min_center_distance_m"] > safe["safe_radius_m"], scenario
            assert safe["final_position_error_m"] < 0.1, scenario
    for scenario in ("sec7_two_cylinders_minsnap", "sec7_three_cylinders_minsnap"):  # DESIGN.md sec. 9
        assert by[(scenario, "c3bf")]["rotor_collision"] and not by[(scenario, "c3bf")]["collision"], scenario
    assert by[("edge_close_obstacle", "c3bf")]["collision"]  # the documented unavoidable case


def test_paper_adds_a_robust_auto_row_per_scenario(paper_dir):
    """Each scenario's c3bf also flies with robust = "auto" (its own row, its flight files, no plots): clear
    wherever the seed's filter is, and below 45 deg of tilt where the seed's banks to 60 (the tilt box)."""
    out, output, _ = paper_dir
    results = json.loads((out / "results.json").read_text())["flights"]
    by = {(m["scenario"], m["filter"]): m for m in results}
    for scenario in PAPER_SCENARIOS:
        robust = by[(scenario, "c3bf, robust auto")]
        assert robust["collision"] == by[(scenario, "c3bf")]["collision"], scenario
        assert robust["max_tilt_deg"] < 45.0 or scenario == "edge_close_obstacle", scenario
    seed, robust = (by[("sec7_three_cylinders_minsnap", f)]["max_tilt_deg"] for f in ("c3bf", "c3bf, robust auto"))
    assert seed > 55.0 > 45.0 > robust
    saved = json.loads((out / "sec7_two_spheres" / "c3bf-robust-auto" / "metrics.json").read_text())
    assert saved["filter"] == "c3bf, robust auto" and saved["parameters"]["safety"]["robust"] == "auto"
    assert saved["robust"]["mode"] == "auto" and saved["robust"]["disturbance_accel_m_s2"] == 0.0  # no wind
    html = (out / "report.html").read_text()
    assert "The robust rows and their margins" in html and "sec7_two_spheres: disturbance_accel 0 m/s^2" in html
    assert "c3bf, robust auto" in (out / "tables.md").read_text() and "c3bf, robust auto" in output
