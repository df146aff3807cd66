"""The command line end to end: run, errors, and the paper reproduction with its files."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from quadcbf.cli import main
from quadcbf.scenarios.library import PAPER_SCENARIOS

PLOTS = ("trajectory_3d.png", "top_down.png", "tracking_error.png", "velocity.png", "distance.png", "attitude.png")
METRIC_KEYS = {"scenario", "filter", "duration_s", "rmse_m", "mae_m", "min_center_distance_m", "safe_radius_m",
               "min_clearance_m", "collision", "first_collision_time_s", "final_position_error_m", "max_tilt_deg",
               "max_speed_m_s", "filter_time_us", "filter_active_fraction", "infeasible_steps",
               "max_velocity_correction_m_s"}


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


@pytest.fixture(scope="module")
def paper_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    result = CliRunner().invoke(main, ["paper", "--out", str(out)])
    assert result.exit_code == 0, result.output
    return out, result.output, result.stderr


def test_paper_progress_bar_counts_every_flight(paper_dir):
    _, _, stderr = paper_dir
    total = 2 * len(PAPER_SCENARIOS)
    counts = [f"{n}/{total}" for n in range(total + 1)]
    assert all(c in stderr for c in counts), stderr[-500:]


def test_paper_writes_every_plot_table_and_the_report(paper_dir):
    out, output, _ = paper_dir
    section7 = [s for s in PAPER_SCENARIOS if s.startswith("sec7")]
    plots = [out / s / f / p for s in section7 for f in ("none", "c3bf") for p in PLOTS]
    assert len(plots) == 48 and all(p.stat().st_size > 5000 for p in plots)
    for name in ("report.html", "tables.md", "table_iv_tracking.csv", "table_v_safety.csv", "table_vi_timing.csv"):
        assert (out / name).stat().st_size > 0
    assert (out / "sec7_two_spheres" / "c3bf" / "animation.gif").exists()
    assert "Table V" in output and "Table VI" in output
    html = (out / "report.html").read_text()
    assert "edge case" in html.lower() and "m/s^2" in html


def test_paper_baseline_collides_and_c3bf_keeps_the_safe_radius(paper_dir):
    out, _, _ = paper_dir
    results = json.loads((out / "results.json").read_text())
    assert len(results) == 2 * len(PAPER_SCENARIOS)
    by = {(m["scenario"], m["filter"]): m for m in results}
    for scenario in PAPER_SCENARIOS:
        assert by[(scenario, "none")]["collision"], scenario
        if scenario.startswith("sec"):
            safe = by[(scenario, "c3bf")]
            assert not safe["collision"], scenario
            assert safe["min_center_distance_m"] > safe["safe_radius_m"], scenario
            assert safe["final_position_error_m"] < 0.1, scenario
    assert by[("edge_close_obstacle", "c3bf")]["collision"]  # the documented unavoidable case
