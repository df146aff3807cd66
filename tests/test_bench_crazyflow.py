"""The crazyflow peer row: skipped with its reason without crazyflow, measured (child process) with it."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from quadcbf.bench import crazyflow_peer, peers, report

SRC = str(Path(crazyflow_peer.__file__).resolve().parents[2])


def test_no_jax_at_import() -> None:
    """Importing the suite (and the peer module) imports neither jax nor crazyflow."""
    code = ("import sys; import quadcbf.bench.suite, quadcbf.bench.crazyflow_peer; "
            "print(sorted(m for m in ('jax', 'crazyflow', 'mujoco.mjx') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": SRC})
    assert out.stdout.strip() == "[]"


def test_skipped_with_reason_without_crazyflow(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "crazyflow", None)

    def must_not_run(*args, **kwargs):
        raise AssertionError("the child must not start when crazyflow is not importable")

    monkeypatch.setattr(crazyflow_peer, "run_child", must_not_run)
    out, skipped = crazyflow_peer.crazyflow_benchmark(True)
    assert out["measured"] is False and out["ours"] is None and out["peer"] == {}
    assert "crazyflow not importable" in out["reason"] and "[bench]" in out["reason"]
    assert skipped == [{"what": "crazyflow", "peer": "crazyflow", "reason": out["reason"]}]
    assert peers.load("crazyflow") == (None, out["reason"])
    lines = "\n".join(report._crazyflow({"crazyflow": out}))
    assert "Not measured: crazyflow not importable" in lines


def test_child_failure_is_a_skip(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(peers, "load", lambda name: (None, None))

    def broken(*args, **kwargs):
        raise RuntimeError("crazyflow child exited 1: ImportError: boom")

    monkeypatch.setattr(crazyflow_peer, "run_child", broken)
    out, skipped = crazyflow_peer.crazyflow_benchmark(True)
    assert out["measured"] is False and "crazyflow failed: RuntimeError" in out["reason"] and "boom" in out["reason"]
    assert skipped[0]["peer"] == "crazyflow" and skipped[0]["reason"] == out["reason"]


def test_peer_rates_from_raw_walls() -> None:
    child = {"import_s": 1.0, "crazyflow": "x", "jax": "y", "device": "cpu:0",
             "worlds": {"64": {"build_s": 2.0, "warm_up_s": [3.0, 1.5], "walls_s": [0.1, 0.4, 0.2],
                               "steps_done": 500, "z_m": [0.5, 0.5], "dtype": "float32"}}}
    e = crazyflow_peer._peer_rates(child, 100)["worlds"]["64"]
    assert e["vehicle_steps_per_s"]["median"] == pytest.approx(64 * 100 / 0.2)
    assert e["vehicle_steps_per_s"]["min"] == pytest.approx(64 * 100 / 0.4)
    assert e["vehicle_steps_per_s"]["max"] == pytest.approx(64 * 100 / 0.1)
    assert e["jit_s"] == pytest.approx(4.5 - 2 * 0.2) and e["warm_up_s"] == pytest.approx(4.5)


@pytest.fixture(scope="module")
def measured() -> dict:
    reason = peers.load("crazyflow")[1]
    if reason is not None:  # not pytest.importorskip: crazyflow may not be imported once scipy is (it says so)
        pytest.skip(reason)
    out, skipped = crazyflow_peer.crazyflow_benchmark(True)
    assert skipped == [], skipped
    return out


def test_quick_measurement_with_crazyflow(measured: dict) -> None:
    out = measured
    plan = crazyflow_peer.QUICK
    assert out["measured"] is True and out["worlds"] == [1, 64]
    peer = out["peer"]["float32"]
    assert peer["device"].startswith("cpu") and peer["crazyflow"]
    steps = plan["steps_per_call"] * (plan["repeats"] + crazyflow_peer.WARM_CALLS)
    for n in ("1", "64"):
        e = peer["worlds"][n]
        rate = e["vehicle_steps_per_s"]
        assert rate["n"] == plan["repeats"] and rate["unit"] == "1/s"
        assert all(math.isfinite(rate[k]) and rate[k] > 0 for k in ("median", "min", "max"))
        assert e["dtype"] == "float32" and e["steps_done"] == steps and e["jit_s"] >= 0.0
        t = steps / crazyflow_peer.RATE_HZ  # the hover setpoint at 1 m lifts it off the floor, not past 1.5 m
        assert 0.05 < e["z_m"][0] <= e["z_m"][1] < 1.5, (t, e["z_m"])
        assert e["z_m"][1] - e["z_m"][0] < 1e-5  # every world flies the same
    ours = out["ours"]
    for name in ("none", "c3bf"):
        assert ours["single"][name]["median"] > 0 and ours["single"][name]["unit"] == "1/s"
    b = ours["batch"]
    assert b["flights"] == crazyflow_peer.OUR_BATCH_FLIGHTS and b["flight_s"] == plan["batch_flight_s"]
    for name in ("none", "c3bf"):
        for key in ("one_thread", "all_threads"):
            assert b[name][key]["kernel"] >= b[name][key]["wall"] > 0  # the compiled call is part of the whole call
    json.loads(json.dumps(out, allow_nan=False))
    table = "\n".join(report._crazyflow({"crazyflow": out}))
    assert table.count("| crazyflow 0.") == 2 and table.count("| ours,") == 6
