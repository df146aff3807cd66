"""The benchmark suite: quick runs return numbers of the documented structure; no timing assertions."""

from __future__ import annotations

import importlib.util
import json
import math
import sys

import pytest

from quadcbf.bench import peers, suite
from quadcbf.bench.report import format_table
from quadcbf.bench.suite import run_benchmarks
from quadcbf.bench.timing import inverted, summarize

PEERS = ("rotorpy", "cvxpy", "daqp", "quadprog", "crazyflow")
BLOCKED = (*PEERS, "ray")  # the quick run without extras also runs its campaign without Ray
TARGET_KEYS = {"closed_loop_c3bf_rtf", "closed_loop_c3bf_vs_rotorpy", "filter_3_us", "filter_3_vs_cvxpy",
               "minsnap_10_ms", "minsnap_10_vs_rotorpy", "paper_s", "campaign_scaling", "campaign_overhead",
               "campaign_ray_vs_local", "imperfect_loop_ratio", "robust_filter_ratio", "speed_c3bf_rtf",
               "speed_c3bf_vs_rotorpy", "speed_none_rtf", "speed_filter_3_us", "speed_filter_8_us", "batch_steps_per_s",
               "batch_scaling", "first_flight_s"}
PEER_TARGETS = {"rotorpy": {"closed_loop_c3bf_vs_rotorpy", "minsnap_10_vs_rotorpy", "speed_c3bf_vs_rotorpy"},
                "cvxpy": {"filter_3_vs_cvxpy"}}


@pytest.fixture(scope="module")
def quick() -> dict:
    """One quick run with whatever peers are installed."""
    return run_benchmarks(quick=True)


@pytest.fixture(scope="module")
def quick_no_peers() -> dict:
    """One quick run with every peer's import blocked (as if the [bench] and [cluster] extras were absent)."""
    with pytest.MonkeyPatch.context() as mp:
        for name in BLOCKED:
            mp.setitem(sys.modules, name, None)
        return run_benchmarks(quick=True)


def installed(name: str) -> bool:
    if name == "ray":  # an engine of the campaign benchmark, not a peer
        return importlib.util.find_spec("ray") is not None
    return peers.load(name)[1] is None


def assert_stats(stats: dict, unit: str | None = None) -> None:
    for key in ("median", "min", "max", "q1", "q3"):
        assert math.isfinite(stats[key]) and stats[key] > 0, (key, stats)
    assert stats["min"] <= stats["q1"] <= stats["median"] <= stats["q3"] <= stats["max"]
    assert stats["n"] >= 1
    if unit is not None:
        assert stats["unit"] == unit


def assert_our_numbers(r: dict) -> None:
    assert r["schema"] == suite.SCHEMA and r["quick"] is True
    m = r["machine"]
    for key in ("cpu", "cores", "python", "versions", "date", "platform"):
        assert m[key]
    for lib in ("numpy", "numba"):
        assert m["versions"][lib]
    cold = r["cold_start"]
    if cold["measured"]:  # the package ships prebuilt kernels for this machine: a fresh copy loads them
        assert cold["wall_s"] > cold["import_s"] + cold["first_flight_s"] and cold["first_flight_s"] > 0
        assert cold["fly_loaded_from_cache"] and not cold["fly_compiled"]
    else:
        assert "prebuilt kernels" in cold["reason"]
    cl = r["closed_loop"]
    assert cl["first_call"]["first_call_s"] > 0 and cl["rate_hz"] == 500.0 and cl["vehicle"] == "iris"
    for name in ("none", "c3bf"):
        entry = cl["ours"][name]
        assert entry["obstacles"] == 3
        assert_stats(entry["real_time_factor"], "x real time")
        assert_stats(entry["loop_real_time_factor"], "x real time")
        assert_stats(entry["wall_s"], "s")
    assert cl["ours"]["c3bf"]["flight"]["collision"] is False
    assert set(r["filter"]["cases"]) == {"1", "3", "8"}
    for n, case in r["filter"]["cases"].items():
        assert case["obstacles"] == int(n) and case["active_rows"][0] >= 1  # the QP does real work
        for key in ("compiled", "rows_only", "python_active_set", "python_osqp"):
            assert_stats(case[key], "us")
        for key in ("python_active_set", "python_osqp"):
            assert case[key]["max_abs_diff_vs_compiled"] < 1e-6
    assert set(r["minsnap"]["cases"]) == {"5", "10", "50"}
    for case in r["minsnap"]["cases"].values():
        assert_stats(case["ours"], "ms")
    assert r["paper"] == {"measured": False, "wall_s": None, "reason": "not run in quick mode"}
    c = r["campaign"]
    assert c["measured"] is True and c["flights"] == 8 and c["baseline"]["flights"] == 8
    assert c["baseline"]["steps"] > 8 * 500 * 5  # flights of 7-8 s at 500 Hz
    for key in ("one_worker", "all_cores"):
        assert c[key]["flown"] == 8 and c[key]["errors"] == 0 and c[key]["flights_per_s"] > 0
        assert c[key]["steps_per_s"] == pytest.approx(c["baseline"]["steps"] / c[key]["steady_s"])
    assert c["one_worker"]["workers"] == 1 and c["all_cores"]["workers"] == c["cores"]
    assert c["overhead"] > 0 and c["baseline"]["simulate_metrics"]["flights_per_s"] > 0
    split = c["overhead_split_ms"]  # a campaign flight's parts, from passes flying the same flights the same way
    assert set(split) == {"loop", "simulate_setup", "campaign"} and split["loop"] > 0 and split["simulate_setup"] > 0
    assert sum(split.values()) == pytest.approx(1e3 * c["one_worker"]["chunk_s"] / c["one_worker"]["flown"])
    imp = r["imperfect"]
    for name in ("perfect", "imperfect", "imperfect_robust"):
        assert_stats(imp["loop_wall_s"][name], "s")
        assert_stats(imp["filter_p50_us"][name], "us")
    assert imp["loop_ratio_imperfect_vs_perfect"] == pytest.approx(
        imp["loop_wall_s"]["imperfect"]["median"] / imp["loop_wall_s"]["perfect"]["median"])
    b = r["tick_breakdown"]
    for name in ("dynamics", "controller", "rows", "qp", "estimator_disturbances", "logging"):
        assert_stats(b["parts"][name], "ns/tick")
        assert b["flops"][name] >= 0
    assert_stats(b["tick"], "ns/tick")
    assert b["parts"]["dynamics"]["median"] < b["tick"]["median"]  # a part costs less than the whole tick
    batch = r["batch"]
    assert batch["steps"] == batch["flights"] * round(batch["flight_s"] * 500)
    for key in ("one_thread", "all_threads"):
        assert batch[key]["vehicle_steps_per_s"] > 0 and batch[key]["kernel_s"] <= batch[key]["wall_s"]
    assert batch["all_processes"] is None  # quick mode does not start processes
    assert batch["rounds"] == 2  # alternating 1-thread and all-thread passes, medians of each
    for key in ("one_thread", "all_threads"):
        walls = batch[key]["walls_s"]
        assert len(walls) == 2 and batch[key]["wall_s"] == pytest.approx(sum(walls) / 2)
    ratios = [o / e for o, e in zip(batch["one_thread"]["walls_s"], batch["all_threads"]["walls_s"], strict=True)]
    assert batch["threads_speedup"] == pytest.approx(sum(ratios) / 2)
    targets = {t["key"]: t for t in r["targets"]}
    assert set(targets) == TARGET_KEYS
    assert targets["imperfect_loop_ratio"]["value"] == imp["loop_ratio_imperfect_vs_perfect"]
    for t in targets.values():
        assert t["met"] in (True, False, None) and t["op"] in (">=", "<=")
        assert (t["met"] is None) == (t["value"] is None)
    for key in ("closed_loop_c3bf_rtf", "filter_3_us", "minsnap_10_ms", "campaign_overhead"):
        assert targets[key]["met"] is not None
    for key in ("campaign_scaling", "campaign_ray_vs_local"):  # rates need the full run's 200 flights
        assert targets[key]["met"] is None and "quick mode" in targets[key]["note"]
    assert targets["paper_s"]["met"] is None
    assert any(s["what"] == "paper" and "quick" in s["reason"] for s in r["skipped"])
    json.loads(json.dumps(r, allow_nan=False))  # serialisable, no NaN or inf


def test_quick_run_structure(quick: dict) -> None:
    assert_our_numbers(quick)


def test_quick_run_measures_installed_peers(quick: dict) -> None:
    skipped_peers = {s["peer"] for s in quick["skipped"]}
    for name in PEERS:
        assert (name in skipped_peers) != installed(name)
    if installed("rotorpy"):
        assert_stats(quick["closed_loop"]["rotorpy"]["real_time_factor"], "x real time")
        assert quick["ratios"]["closed_loop"]["c3bf_vs_rotorpy"] > 0
        for case in quick["minsnap"]["cases"].values():
            assert_stats(case["rotorpy"], "ms")
    if installed("crazyflow"):
        assert quick["crazyflow"]["measured"] is True and quick["crazyflow"]["ours"]["batch"]["flights"] == 64
        assert quick["crazyflow"]["peer"]["float32"]["worlds"]["64"]["vehicle_steps_per_s"]["median"] > 0
    if installed("ray"):
        assert quick["campaign"]["ray"]["flown"] == 8 and quick["campaign"]["ray_vs_local"] > 0
    for key, peer in (("daqp", "daqp"), ("quadprog", "quadprog"), ("cvxpy_osqp", "cvxpy")):
        if installed(peer):
            for case in quick["filter"]["cases"].values():
                assert_stats(case[key], "us")
                assert case[key]["max_abs_diff_vs_compiled"] < 1e-3  # same answer (cvxpy's OSQP is loose)


def test_quick_run_without_peers(quick_no_peers: dict) -> None:
    r = quick_no_peers
    assert_our_numbers(r)
    reasons = {s["peer"]: s["reason"] for s in r["skipped"] if s["peer"]}
    assert set(reasons) == set(BLOCKED)
    for name, reason in reasons.items():
        assert name in reason and "not importable" in reason
        assert ("[cluster]" if name == "ray" else "[bench]") in reason
    assert r["campaign"]["ray"] is None and r["campaign"]["ray_vs_local"] is None
    assert r["closed_loop"]["rotorpy"] is None
    assert r["crazyflow"]["measured"] is False and r["crazyflow"]["ours"] is None
    assert all(case["rotorpy"] is None for case in r["minsnap"]["cases"].values())
    for case in r["filter"]["cases"].values():
        assert all(case[key] is None for key in ("cvxpy_osqp", "cvxpy_default", "daqp", "quadprog"))
    targets = {t["key"]: t for t in r["targets"]}
    for keys in PEER_TARGETS.values():
        for key in keys:
            assert targets[key]["met"] is None and "skipped" in targets[key]["note"]
    table = format_table(r)
    assert "Skipped:" in table and "rotorpy not importable" in table


def test_table_formats(quick: dict) -> None:
    table = format_table(quick)
    for heading in ("## quadcbf benchmarks", "### Closed loop", "### Safety filter", "### Minimum-snap generation",
                    "### Beside crazyflow", "### Campaign", "### `quadcbf paper`", "### Targets"):
        assert heading in table
    assert "quick (smoke test" in table and "not run in quick mode" in table
    assert quick["machine"]["cpu"] in table
    rows = [line for line in table.splitlines() if line.startswith("| ")]
    assert len(rows) >= 20


def test_paper_command_timed_when_given() -> None:
    calls = []
    out = suite._paper(suite._Run(None), False, lambda: calls.append(1))
    assert out["measured"] is True and out["reason"] is None and len(calls) == 3
    assert out["wall_s"]["n"] == 3 and out["wall_s"]["median"] >= 0
    skipped = suite._paper(suite._Run(None), False, None)
    assert skipped["measured"] is False and "paper_command" in skipped["reason"]


def test_peer_load_reports_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cvxpy", None)
    module, reason = peers.load("cvxpy")
    assert module is None and "cvxpy not importable" in reason and peers.INSTALL_HINT in reason


def test_statistics_helpers() -> None:
    s = summarize([3.0, 1.0, 2.0, 4.0], "s")
    assert s["median"] == 2.5 and s["min"] == 1.0 and s["max"] == 4.0 and s["n"] == 4
    rtf = inverted(s, 10.0, "x real time")
    assert rtf["median"] == 4.0 and rtf["min"] == 2.5 and rtf["max"] == 10.0
    with pytest.raises(ValueError):
        summarize([], "s")


def test_campaign_targets_judge_a_full_run():
    from quadcbf.bench.targets import _campaign_targets

    full = {"measured": True, "quick": False, "cores": 2, "scaling": 1.9, "overhead": 0.4, "ray_vs_local": 0.85}
    t = {x["key"]: x for x in _campaign_targets(full)}
    assert t["campaign_scaling"]["met"] is True and t["campaign_scaling"]["threshold"] == pytest.approx(1.8)
    assert t["campaign_overhead"]["met"] is False and t["campaign_ray_vs_local"]["met"] is True
    one_core = {x["key"]: x for x in _campaign_targets({**full, "cores": 1})}
    assert one_core["campaign_scaling"]["met"] is None and "one core" in one_core["campaign_scaling"]["note"]
    missing = _campaign_targets({"measured": False, "reason": "pyarrow not importable"})
    assert all(x["met"] is None and "pyarrow" in x["note"] for x in missing)
