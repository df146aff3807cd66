"""Campaign statistics and report: the Wilson interval against its definition, closed forms, scipy and its
exact coverage; group statistics against numpy; the report files read back."""

from __future__ import annotations

import csv
import math
import re

import numpy as np
import pytest
from scipy import stats

from quadcbf.campaigns import results
from quadcbf.campaigns.columns import flight_row
from quadcbf.campaigns.report import campaign_report, replay_command
from quadcbf.campaigns.runner import run_campaign
from quadcbf.campaigns.spec import parse_spec
from quadcbf.campaigns.statistics import Z95, group_statistics, summarize, wilson_interval

pytest.importorskip("pyarrow")


@pytest.mark.parametrize("n", [1, 7, 50, 400])
def test_the_wilson_bounds_solve_the_score_equation(n):
    """Each bound p0 inside (0, 1) satisfies |p_hat - p0| = z sqrt(p0 (1 - p0) / n): the definition."""
    for k in range(n + 1):
        low, high = wilson_interval(k, n)
        p_hat = k / n
        assert 0.0 <= low <= p_hat <= high <= 1.0
        for p0 in (low, high):
            if 0.0 < p0 < 1.0:
                assert abs(p_hat - p0) == pytest.approx(Z95 * math.sqrt(p0 * (1 - p0) / n), rel=1e-9, abs=1e-15)


def test_wilson_closed_forms_at_zero_and_all_successes():
    """Solving the score equation at p_hat = 0 gives [0, z^2 / (n + z^2)]; at p_hat = 1, [n / (n + z^2), 1]."""
    z2 = Z95**2
    for n in (1, 10, 50, 1000):
        assert wilson_interval(0, n) == (0.0, pytest.approx(z2 / (n + z2), rel=1e-12))
        assert wilson_interval(n, n) == (pytest.approx(n / (n + z2), rel=1e-12), 1.0)
    assert wilson_interval(0, 50)[1] == pytest.approx(0.0713, abs=5e-5)  # "0 of 50": below 7.1 % at 95 %
    assert wilson_interval(0, 0) == (None, None)
    with pytest.raises(ValueError):
        wilson_interval(5, 4)


def test_wilson_matches_scipy():
    for k, n in ((0, 20), (3, 20), (10, 20), (17, 40), (250, 1000), (999, 1000)):
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        assert wilson_interval(k, n) == (pytest.approx(ci.low, abs=1e-12), pytest.approx(ci.high, abs=1e-12))


def test_wilson_exact_coverage_is_near_95_percent():
    """Coverage computed exactly (sum of binomial probabilities of the k whose interval holds p)."""
    n = 60
    bounds = np.array([wilson_interval(k, n) for k in range(n + 1)])
    ps = np.linspace(0.1, 0.9, 161)
    coverage = np.array([stats.binom.pmf(np.arange(n + 1), n, p)[(bounds[:, 0] <= p) & (p <= bounds[:, 1])].sum()
                         for p in ps])
    assert 0.94 < coverage.mean() < 0.96 and coverage.min() > 0.90


def _row(i, group, collision, clearance, final, status="ok", **extra):
    metrics = None if status != "ok" else {"collision": collision, "min_clearance_m": clearance,
                                            "final_position_error_m": final, "max_tilt_deg": 10.0 + i,
                                            "filter_time_us": {"p50": 1.0 + i, "p99": 5.0 + i},
                                            "infeasible_steps": i % 3, **extra}
    return flight_row((i, group, i, 0), 1, {"safety.kappa": [0.5, 2.0][group]}, {}, metrics,
                      None if status == "ok" else "boom")


def test_group_statistics_against_numpy():
    rng = np.random.default_rng(4)
    clearance = rng.normal(0.1, 0.1, 40)
    final = rng.uniform(0.0, 0.6, 40)
    rows = [_row(i, 0, bool(clearance[i] < 0), float(clearance[i]), float(final[i])) for i in range(40)]
    rows += [_row(40, 0, None, None, None, status="error")]
    out = group_statistics(rows, list(rows[0]))
    k = int(np.sum(clearance < 0))
    assert out["n"] == 40 and out["errors"] == 1 and out["collisions"] == k
    assert out["collision_rate"] == k / 40
    assert (out["collision_ci_low"], out["collision_ci_high"]) == wilson_interval(k, 40)
    assert out["goal_rate"] == np.mean(final < 0.3)
    assert out["min_clearance_m_min"] == clearance.min()
    assert out["min_clearance_m_p5"] == pytest.approx(np.percentile(clearance, 5), abs=1e-15)
    assert out["min_clearance_m_p50"] == pytest.approx(np.median(clearance), abs=1e-15)
    assert out["max_tilt_deg_max"] == 49.0 and out["flipped_flights"] == 0
    assert out["filter_time_us_p50"] == np.median(1.0 + np.arange(40))
    assert out["filter_time_us_p99"] == np.median(5.0 + np.arange(40))
    assert out["infeasible_flights"] == sum(i % 3 > 0 for i in range(40))
    assert "min_rotor_clearance_m_min" not in out and "rotor_collision_rate" not in out


def test_the_goal_is_a_final_error_below_0_3_m_and_new_metrics_join_when_present():
    rows = [_row(0, 1, True, -0.2, 0.299, min_rotor_clearance_m=-0.01, rotor_collision=True, collision_with=[1]),
            _row(1, 1, True, 0.3, 0.301, min_rotor_clearance_m=0.05, rotor_collision=False,
                 collision_with=["ground"]),
            _row(2, 1, True, -0.1, 0.5, min_rotor_clearance_m=0.05, rotor_collision=False,
                 collision_with=["0", "ground"]),
            _row(3, 1, False, 0.2, 0.1, min_rotor_clearance_m=0.05, rotor_collision=False, collision_with=[])]
    out = group_statistics(rows, list(rows[0]))
    assert out["collision_rate"] == 0.75 and out["goal_rate"] == 0.5
    assert out["obstacle_collision_rate"] == 0.5 and out["ground_collision_rate"] == 0.5  # flight 2 in both
    assert (out["ground_collision_ci_low"], out["ground_collision_ci_high"]) == wilson_interval(2, 4)
    assert out["min_rotor_clearance_m_min"] == -0.01 and out["rotor_collision_rate"] == 0.25
    assert (out["rotor_collision_ci_low"], out["rotor_collision_ci_high"]) == wilson_interval(1, 4)


def test_summarize_groups_by_grid_point():
    rows = [_row(i, i % 2, i % 4 == 0, 0.1, 0.1) for i in range(8)]
    table = results.rows_table(rows)
    summary = summarize(table, ["safety.kappa"])
    assert [(s["grid_point"], s["safety.kappa"], s["n"], s["collisions"]) for s in summary] == [
        (0, 0.5, 4, 2), (1, 2.0, 4, 0)]


@pytest.fixture(scope="module")
def reported(tmp_path_factory):
    out = tmp_path_factory.mktemp("reported")
    spec = parse_spec({"name": "rep", "seed": 2, "base": {"name": "b", "vehicle": {"radius": 0.2}},
                       "sweep": {"safety.filter": ["none", "c3bf"], "safety.kappa": [0.5, 2.0]},
                       "fields": {"count": 3, "generator": "on-path"}})
    run_campaign(spec, out, workers=1)
    return out, campaign_report(out)


def test_the_report_files_hold_the_summary(reported):
    out, report = reported
    assert [(s["safety.filter"], s["safety.kappa"], s["n"]) for s in report.summary] == [
        ("none", 0.5, 3), ("none", 2.0, 3), ("c3bf", 0.5, 3), ("c3bf", 2.0, 3)]
    with open(out / "summary.csv", newline="") as fh:
        back = list(csv.DictReader(fh))
    for row, s in zip(back, report.summary, strict=True):
        assert float(row["collision_rate"]) == s["collision_rate"]
        assert float(row["min_clearance_m_p5"]) == s["min_clearance_m_p5"]  # repr: every digit
        assert float(row["collision_ci_high"]) == s["collision_ci_high"]
    md = (out / "summary.md").read_text()
    assert md.count("\n| ") == 5 and "collision % [95 % CI]" in md
    assert "100.0 [43.9, 100.0]" in report.text  # 3 of 3 collisions without a filter: Wilson [3 / (3 + z^2), 1]


def test_the_html_report_is_self_contained_with_plots_and_replay_commands(reported):
    out, _ = reported
    html = (out / "report.html").read_text()
    assert len(re.findall(r"src='data:image/png;base64,", html)) == 3  # two swept keys' rates, the clearance CDF
    assert not re.search(r"(src|href)=['\"](https?:|//|[^'\"d#])", html)  # nothing outside the file
    assert replay_command(out, 0).split(" --replay")[0] in html and "--replay" in html
    assert "Worst flights" in html and "Provenance" in html and "<script" not in html


def test_a_rare_rate_is_never_printed_as_zero_or_one_hundred():
    from quadcbf.campaigns.report import percent_text

    assert percent_text(1 / 2500) == "0.04"  # one collision in the 10,000-flight study's 2,500 per filter
    assert percent_text(2499 / 2500) == "99.96"
    assert percent_text(0.0) == "0.0" and percent_text(1.0) == "100.0" and percent_text(3 / 50) == "6.0"
    assert percent_text(0.0714) == "7.1"  # the usual one decimal
    assert percent_text(1e-9) == "0.0000"  # at most four decimals
