"""Campaign engines and results: the same rows on every engine, resume after a kill, Ctrl-C, flight errors as
rows, the Parquet schema, and the command line.

A real local Ray instance (ray.init(num_cpus=2)) and real worker processes run here; the kill and
interrupt tests run the CLI as a subprocess and signal it as a user (or a crash) would.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from quadcbf import atomic_files
from quadcbf.campaigns import results
from quadcbf.campaigns.columns import flatten, flight_row, is_timing, join, kind_of
from quadcbf.campaigns.engines import LocalPool
from quadcbf.campaigns.library import load_spec
from quadcbf.campaigns.progress import eta_text, throughput
from quadcbf.campaigns.report import campaign_report
from quadcbf.campaigns.runner import CampaignError, chunk_size, run_campaign
from quadcbf.campaigns.spec import parse_spec
from quadcbf.cli import main
from quadcbf.errors import exit_code
from quadcbf.scenarios import limits

pa = pytest.importorskip("pyarrow")

BASE = {"name": "b", "vehicle": {"preset": "iris", "radius": 0.2}, "safety": {"filter": "c3bf"}}
WINDY = {**BASE, "wind": {"mean": [2.0, 0.0, 0.0], "turbulence": "light"},
         "sensing": {"estimator": "noisy", "position_noise": 0.01}}
"""Random streams in the loop (turbulence, sensor noise), seeded per flight by the campaign."""
SMALL = {"name": "small", "seed": 5, "replicates": 2, "base": WINDY,
         "sweep": {"safety.filter": ["none", "c3bf"]},
         "random": {"safety.margin": {"uniform": [0.05, 0.15]}},
         "fields": {"count": 3, "generator": "on-path"}}
LONG = {"name": "long", "seed": 9, "base": BASE, "sweep": {"safety.filter": ["c3bf", "distance"]},
        "fields": {"count": 30, "generator": "on-path"}}
"""60 flights, flown a flight per chunk: long enough (about a second) to kill mid-run."""


def toml_value(value) -> str:
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return json.dumps(value)


def write_spec(folder: Path, data: dict) -> Path:
    """The spec dict as a TOML file (scalars first, [base] with its sub-tables, then the other tables)."""
    lines = [f"{k} = {toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    base = data["base"]
    lines += ["[base]", *(f"{k} = {toml_value(v)}" for k, v in base.items() if not isinstance(v, dict))]
    for name, table in base.items():
        if isinstance(table, dict):
            lines += [f"[base.{name}]", *(f"{k} = {toml_value(v)}" for k, v in table.items())]
    for name in ("sweep", "random", "fields"):
        if name in data:
            lines += [f"[{name}]", *(f'"{k}" = {toml_value(v)}' for k, v in data[name].items())]
    path = folder / f"{data['name']}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def flight_columns(table) -> list[str]:
    return [c for c in table.column_names if not is_timing(c)]


def same_rows(a, b) -> None:
    """Equal schemas and values, timing columns aside (they measure the machine, not the flight)."""
    cols = flight_columns(a)
    assert cols == flight_columns(b)
    assert a.select(cols).schema == b.select(cols).schema
    assert a.select(cols).to_pylist() == b.select(cols).to_pylist()


def same_values_where_typed_alike(part, whole) -> None:
    """A subset of the flights against all of them: the same values in every column typed alike. A column can
    be typed narrower in the subset (null where its flights had no value yet, a list of ints before a flight
    touched the ground): the full merge widens it, which same_rows checks."""
    cols = [c for c in flight_columns(part) if part.schema.field(c).type == whole.schema.field(c).type]
    assert {"flight", "field", "status", "min_clearance_m", "collision", "safety.filter"} <= set(cols)
    assert part.select(cols).to_pylist() == whole.select(cols).to_pylist()


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    out = tmp_path_factory.mktemp("in_process")
    run = run_campaign(parse_spec(SMALL), out, workers=1)
    return out, run, results.read_flights(out)


def test_a_campaign_writes_one_row_per_flight_with_its_inputs_and_metrics(in_process):
    out, run, table = in_process
    assert run.flown == 12 and run.errors == 0 and not run.interrupted and run.n_flights == 12
    assert table.column_names[:9] == ["flight", "grid_point", "field", "replicate", "flight_seed", "safety.filter",
                                      "safety.margin", "status", "error"]
    rows = table.to_pylist()
    assert [r["flight"] for r in rows] == list(range(12))
    assert len({r["flight_seed"] for r in rows}) == 6  # one per (field, replicate), shared by the grid points
    by_key = {(r["grid_point"], r["field"], r["replicate"]): r for r in rows}
    for (g, f, rep), r in by_key.items():  # the replicates' own gusts: the same field flies differently
        if rep == 1:
            assert r["rmse_m"] != by_key[(g, f, 0)]["rmse_m"]
    for r in rows:
        assert r["status"] == "ok" and r["error"] is None
        assert r["filter"] == r["safety.filter"] and 0.05 <= r["safety.margin"] <= 0.15
        touched = r["min_clearance_m"] < 0 or "ground" in r["collision_with"]
        assert len(r["rmse_m"]) == 3 and r["collision"] == touched
    assert all(r["collision"] for r in rows if r["filter"] == "none")
    assert table.schema.field("filter_time_us_p99").type == pa.float64()
    assert "filter_time_us" not in table.column_names  # null for "none", a table for c3bf: its entries stay
    merged = pa.parquet.read_table(out / results.FLIGHTS_FILE)
    same_rows(merged, table)
    record = json.loads((out / results.RECORD_FILE).read_text())
    assert record["status"] == "complete" and record["n_flights"] == 12 and record["flights_done"] == 12
    assert record["grid"] == [{"safety.filter": "none"}, {"safety.filter": "c3bf"}]
    prov = record["runs"][0]["provenance"]
    assert prov["versions"]["numpy"] and prov["versions"]["pyarrow"] and prov["python"] and prov["date"]
    assert record["spec"]["fields"]["radius"] == [0.3, 0.6]  # the generator's defaults are recorded


def test_two_worker_processes_and_ray_give_the_same_rows(in_process, tmp_path):
    ray = pytest.importorskip("ray")
    _, _, reference = in_process
    spec = parse_spec(SMALL)
    run_campaign(spec, tmp_path / "pool", workers=2, chunk=2)
    same_rows(results.read_flights(tmp_path / "pool"), reference)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        run = run_campaign(spec, tmp_path / "ray", engine="ray", chunk=3)
    finally:
        ray.shutdown()
    assert run.engine == "ray" and run.workers == 2 and run.flown == 12
    same_rows(results.read_flights(tmp_path / "ray"), reference)


def test_a_local_ray_instance_flies_on_warm_actors_at_the_local_pools_priority():
    """The engine starts its own Ray instance: one actor per CPU, each with its kernels loaded before any chunk
    is sent, at niceness 0 (Ray's default, 15, would let any other process take the cores first)."""
    ray = pytest.importorskip("ray")
    from quadcbf.campaigns.engines import RayEngine

    spec = parse_spec(SMALL)
    with RayEngine(spec, 2) as engine:
        assert engine.workers == 2 and len(engine._actors) == 2
        niceness = ray.get([a.__ray_call__.remote(lambda self: os.nice(0)) for a in engine._actors])
        loaded = ray.get([a.__ray_call__.remote(lambda self: self.warmup_s) for a in engine._actors])
        rows = [row for result in engine.run([[spec.flight(0)], [spec.flight(1)]]) for row in result.rows]
        warmups = [result.warmup_s for result in engine.run([[spec.flight(2)]])]
    assert niceness == [0, 0] and all(s > 0 for s in loaded) and warmups == [0.0]
    assert [r["flight"] for r in rows] in ([0, 1], [1, 0]) and not ray.is_initialized()


def test_a_flight_that_fails_is_a_row_and_the_campaign_goes_on(tmp_path, monkeypatch):
    monkeypatch.setattr(limits, "MIN_CONTROL_HZ", 0.5)  # lets 1 Hz through validation: that flight diverges
    spec = parse_spec({"name": "errors", "seed": 1, "base": BASE,
                       "sweep": {"sim": [{"physics_hz": 500, "control_hz": 500}, {"physics_hz": 1, "control_hz": 1}]},
                       "random": {"safety.kappa": {"normal": [1.0, 1.5]}},
                       "fields": {"count": 6, "generator": "on-path"}})
    run = run_campaign(spec, tmp_path, workers=1)
    rows = results.read_flights(tmp_path).to_pylist()
    assert run.flown == 12 and len(rows) == 12
    diverged = [r for r in rows if r["grid_point"] == 1 and r["safety.kappa"] > 0]
    negative = [r for r in rows if r["safety.kappa"] <= 0]
    assert diverged and negative  # both kinds of failure occur with this seed
    for r in diverged:
        assert r["status"] == "error" and "the flight diverged at t =" in r["error"]
    for r in negative:
        assert r["status"] == "error" and "safety.kappa: must be > 0" in r["error"]
    for r in rows:
        assert "\n" not in (r["error"] or "")
        assert (r["min_clearance_m"] is None) == (r["status"] == "error")
    ok = [r for r in rows if r["status"] == "ok"]
    assert ok and all(r["grid_point"] == 0 and r["safety.kappa"] > 0 for r in ok)
    assert run.errors == len(rows) - len(ok)


def test_flattening_and_column_types_follow_the_values():
    metrics = {"a": {"b": 1, "c": {"d": 2.5}}, "rmse_m": (0.1, 0.2, 0.3), "n": None, "s": "x"}
    assert flatten(metrics) == {"a_b": 1, "a_c_d": 2.5, "rmse_m": [0.1, 0.2, 0.3], "n": None, "s": "x"}
    assert join(kind_of(1), kind_of(2.0)) == "float" and join(kind_of(True), kind_of(3)) == "int"
    assert join(kind_of(None), kind_of("x")) == "str" and join(kind_of(1.0), kind_of("x")) == "str"
    assert join(kind_of([0, 1]), kind_of(["ground"])) == ("list", "str")
    assert kind_of([0, "ground"]) == ("list", "str") and join(kind_of([1]), kind_of(2)) == "json"


def _rows(flights, metrics):
    return [flight_row((i, 0, i, 0), 7, {"k": 1.0}, {}, metrics, None if metrics else "boom") for i in flights]


def test_part_files_share_one_schema_and_merge_to_the_schema_of_all_rows(tmp_path):
    ok = {"filter_time_us": {"p50": 1.0, "p99": 2.0}, "collision_with": [0], "closest_obstacle": 1,
          "first_collision_time_s": None}
    other = {"filter_time_us": None, "collision_with": ["ground"], "closest_obstacle": None,
             "first_collision_time_s": 1.5}
    writer = results.PartWriter(tmp_path)
    paths = [writer.write(_rows([0, 1], None)), writer.write(_rows([2, 3], ok)), writer.write(_rows([4], other)),
             writer.write(_rows([5], None))]
    schemas = [pa.parquet.read_schema(p) for p in paths]
    assert schemas[3] == schemas[2]  # once the columns are known, every part has them all
    merged = results.read_flights(tmp_path)
    everything = results.rows_table(_rows([0, 1], None) + _rows([2, 3], ok) + _rows([4], other) + _rows([5], None))
    assert merged.schema == everything.schema and merged.to_pylist() == everything.to_pylist()
    assert merged.schema.field("collision_with").type == pa.list_(pa.string())
    assert merged.schema.field("first_collision_time_s").type == pa.float64()
    assert "filter_time_us" not in merged.column_names
    rows = merged.to_pylist()
    assert rows[0]["status"] == "error" and rows[0]["filter_time_us_p50"] is None and rows[0]["error"] == "boom"
    assert rows[2]["collision_with"] == ["0"] and rows[4]["collision_with"] == ["ground"]
    assert results.done_flights(tmp_path) == set(range(6))


def _cli(*args: str, **kwargs) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).resolve().parents[1] / "src"),
                                                        os.environ.get("PYTHONPATH", "")])}
    # SIGINT back to its default in the child: a test run from a shell's background job inherits it ignored,
    # and Python then never raises KeyboardInterrupt (the Ctrl-C test would see a campaign that ran to the end)
    return subprocess.Popen([sys.executable, "-m", "quadcbf.cli", "campaign", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint, **kwargs)


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _wait_for_parts(out: Path, count: int, proc: subprocess.Popen, timeout_s: float = 240.0) -> int:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        n = len(results.part_paths(out))
        if n >= count:
            return n
        if proc.poll() is not None:
            raise AssertionError(f"the campaign ended early: {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("no part files appeared")


@pytest.fixture(scope="module")
def long_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("long_reference")
    run_campaign(parse_spec(LONG), out, workers=1)
    return results.read_flights(out)


def test_sigkill_mid_campaign_then_resume_gives_exactly_the_uninterrupted_rows(tmp_path, long_reference):
    spec_path = write_spec(tmp_path, LONG)
    assert load_spec(spec_path).fingerprint() == parse_spec(LONG).fingerprint()
    out = tmp_path / "out"
    proc = _cli(str(spec_path), "--out", str(out), "--workers", "2", "--chunk-size", "1", start_new_session=True)
    _wait_for_parts(out, 4, proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the whole job, workers included, as a crash would
    proc.wait()
    assert not (out / results.FLIGHTS_FILE).exists()
    partial = results.read_flights(out)  # every finished flight is readable after the kill
    assert 4 <= partial.num_rows < 60
    same_values_where_typed_alike(partial, long_reference.filter(pa.compute.is_in(long_reference["flight"],
                                                                                  partial["flight"])))
    resumed = _cli(str(spec_path), "--out", str(out), "--workers", "2")
    stdout, stderr = resumed.communicate(timeout=600)
    assert resumed.returncode == 0, stderr
    assert f"({partial.num_rows} already done)" in stdout
    same_rows(pa.parquet.read_table(out / results.FLIGHTS_FILE), long_reference)
    record = json.loads((out / results.RECORD_FILE).read_text())
    assert record["status"] == "complete" and [r["flights_before"] for r in record["runs"]] == [0, partial.num_rows]


def test_ctrl_c_stops_cleanly_keeps_what_finished_and_exits_130(tmp_path, long_reference):
    spec_path = write_spec(tmp_path, LONG)
    out = tmp_path / "out"
    proc = _cli(str(spec_path), "--out", str(out), "--workers", "2", "--chunk-size", "1")
    _wait_for_parts(out, 3, proc)
    proc.send_signal(signal.SIGINT)  # the coordinating process only, like `kill -INT`
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "interrupted:" in stderr and "rerun the same command to resume" in stderr and "Traceback" not in stderr
    record = json.loads((out / results.RECORD_FILE).read_text())
    assert record["status"] == "interrupted" and record["runs"][-1]["status"] == "interrupted"
    kept = pa.parquet.read_table(out / results.FLIGHTS_FILE)  # merged on the way out
    assert 0 < kept.num_rows < 60 and kept.num_rows == len(results.done_flights(out))
    run = run_campaign(load_spec(spec_path), out, workers=1)
    assert run.done_before == kept.num_rows and run.done_before + run.flown == 60
    same_rows(results.read_flights(out), long_reference)


def test_another_spec_in_the_folder_is_refused_and_fresh_starts_over(tmp_path):
    out = tmp_path / "c"
    run_campaign(parse_spec(SMALL), out, workers=1)
    changed = parse_spec({**SMALL, "seed": 6})
    with pytest.raises(CampaignError, match="holds campaign 'small' of a different spec") as info:
        run_campaign(changed, out, workers=1)
    assert exit_code(info.value) == 2
    gone = subprocess.Popen(["true"])
    gone.wait()  # a process id that no longer runs: the writer "killed half-way"
    tag = f"{atomic_files.TEMP_MARK}-{atomic_files._HOST}-{gone.pid}-0badf00d"
    stale = [out / f".flights.{tag}.parquet", out / results.PARTS_DIR / f".part-000000000-000000001.{tag}.parquet"]
    for path in stale:  # what a write killed half-way leaves
        path.write_bytes(b"")
    again = run_campaign(parse_spec(SMALL), out, workers=1)  # the same spec: nothing left to fly
    assert again.flown == 0 and again.done_before == 12
    assert not any(p.exists() for p in stale)
    fresh = run_campaign(changed, out, workers=1, fresh=True)
    assert fresh.flown == 12 and fresh.done_before == 0
    assert json.loads((out / results.RECORD_FILE).read_text())["fingerprint"] == changed.fingerprint()


def test_a_second_campaign_on_a_locked_folder_is_refused(tmp_path):
    lock = results.DirectoryLock(tmp_path)
    assert lock.acquire()
    try:
        with pytest.raises(CampaignError, match="in use by another running campaign"):
            run_campaign(parse_spec(SMALL), tmp_path, workers=1)
    finally:
        lock.release()


def test_chunks_and_progress_arithmetic():
    assert chunk_size(10_000, 2) == 50 and chunk_size(200, 2) == 25 and chunk_size(3, 8) == 1
    assert chunk_size(200, 2, requested=7) == 7
    assert throughput(0, 10.0, 1.0) is None and throughput(50, 11.0, 1.0) == 5.0
    assert throughput(5, 1.0, None) is None
    assert eta_text(3725, 1.0) == "1:02:05" and eta_text(10, None) == "?"


def test_a_pool_worker_that_dies_is_an_engine_error(tmp_path):
    from quadcbf.campaigns import engines

    spec = parse_spec(SMALL)
    with LocalPool(spec, 2) as pool:
        pids = []
        for result in pool.run([[spec.flight(0)], [spec.flight(1)]]):
            pids.append(len(result.rows))
        processes = list(pool._pool._processes.values())
        os.kill(processes[0].pid, signal.SIGKILL)
        time.sleep(0.5)
        with pytest.raises(engines.EngineError, match="a worker process died"):
            list(pool.run([[spec.flight(i)] for i in range(2, 12)]))
    assert pids == [1, 1]


# ---------------------------------------------------------------- the command line


def test_cli_list_shows_the_shipped_specs():
    result = CliRunner().invoke(main, ["campaign", "--list"])
    assert result.exit_code == 0, result.output
    assert "random_fields_10k" in result.output and "10,000 flights" in result.output
    assert "kappa_margin" in result.output


def test_cli_spec_errors_are_one_line_with_exit_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "t"\nseed = 1\nbase = "sec6_two_spheres"\n[sweep]\n"safety.kappa" = [1.0, -2.0]\n')
    result = CliRunner().invoke(main, ["campaign", str(bad), "--out", str(tmp_path / "o"), "--workers", "1"])
    assert result.exit_code == 2
    assert result.stderr.startswith(f'error: {bad}: sweep."safety.kappa": grid point 1 (safety.kappa = -2.0): ')
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.output
    for args, message in ((["--plots"], "--plots: only with --replay ROW"),
                          (["--address", "auto"], "--address: only with --engine ray"),
                          (["--list"], "--list: takes no SPEC")):
        result = CliRunner().invoke(main, ["campaign", str(bad), *args])
        assert result.exit_code == 2 and result.stderr == f"error: {message}\n"
    missing = CliRunner().invoke(main, ["campaign", "random_field"])
    assert missing.exit_code == 2 and "did you mean 'random_fields'?" in missing.stderr
    assert CliRunner().invoke(main, ["campaign"]).exit_code == 2


def test_cli_runs_reports_replays_and_resumes_from_the_folder(tmp_path, monkeypatch):
    spec_path = write_spec(tmp_path, {**SMALL, "fields": {"count": 2, "generator": "on-path"}})
    assert load_spec(spec_path).n_flights == 8
    out = tmp_path / "out"
    result = CliRunner().invoke(main, ["campaign", str(spec_path), "--out", str(out), "--workers", "1"])
    assert result.exit_code == 0, result.output
    assert "Campaign summary" in result.stdout and "collision % [95 % CI]" in result.stdout
    assert "flew 8 flights (0 already done)" in result.stdout and "flights/s" in result.stderr
    for name in ("flights.parquet", "campaign.json", "summary.csv", "summary.md", "report.html"):
        assert (out / name).is_file()
    again = CliRunner().invoke(main, ["campaign", str(out), "--json", "--workers", "1"])  # the folder resumes itself
    assert again.exit_code == 0, again.output
    payload = json.loads(again.stdout)
    assert payload["run"]["flown"] == 0 and payload["run"]["done_before"] == 8
    assert [s["safety.filter"] for s in payload["summary"]] == ["none", "c3bf"]
    replay = CliRunner().invoke(main, ["campaign", str(out), "--replay", "3", "--plots"])
    assert replay.exit_code == 0, replay.output
    assert "the metrics match the campaign's row" in replay.stdout
    folder = out / "replay" / "flight-3"
    for name in ("flight.npz", "metrics.json", "scenario.json", "animation.gif", "top_down.png", "attitude.png"):
        assert (folder / name).is_file(), name
    assert len(list(folder.glob("*.png"))) == 7  # the seven plots
    assert json.loads((folder / "scenario.json").read_text())["name"] == "small-3"
    outside = CliRunner().invoke(main, ["campaign", str(out), "--replay", "8"])
    assert outside.exit_code == 2 and "flight 8 is outside 0..7" in outside.stderr
    report = CliRunner().invoke(main, ["campaign-report", str(out), "--json"])
    assert report.exit_code == 0 and json.loads(report.stdout)[1]["n"] == 4
    empty = CliRunner().invoke(main, ["campaign-report", str(tmp_path)])
    assert empty.exit_code == 2 and "holds no campaign results" in empty.stderr
    shutil.copytree(out, tmp_path / "random_fields")  # a folder named like a shipped spec, in the working directory
    monkeypatch.chdir(tmp_path)
    shadowed = CliRunner().invoke(main, ["campaign", "random_fields", "--json", "--workers", "1"])
    assert shadowed.exit_code == 0, shadowed.output
    assert json.loads(shadowed.stdout)["run"]["done_before"] == 8  # the folder's small campaign, not the shipped spec
    assert "warning: random_fields is a campaign folder here" in shadowed.stderr
    assert "random_fields.toml" in shadowed.stderr  # and how to get the shipped one


def test_conditions_fly_as_one_axis_each_with_its_own_overrides_and_summarise_by_condition(tmp_path):
    spec = parse_spec({"name": "cond", "seed": 4, "base": BASE,
                       "conditions": {"calm": {}, "heavy": {"plant.mass_scale": 1.25},
                                      "late": {"sensing.latency": 0.02}},
                       "sweep": {"safety.filter": ["none", "c3bf"]},
                       "fields": {"count": 1, "generator": "on-path"}})
    run = run_campaign(spec, tmp_path, workers=1)
    assert run.flown == 6 and run.errors == 0
    rows = results.read_flights(tmp_path).to_pylist()
    assert [(r["condition"], r["safety.filter"]) for r in rows] == [
        (c, f) for c in ("calm", "heavy", "late") for f in ("none", "c3bf")]
    by = {(r["condition"], r["safety.filter"]): r for r in rows}
    # the heavier vehicle sags below the calm flight, on the same field (the condition's override flew)
    assert by["heavy", "none"]["min_ground_clearance_m"] < by["calm", "none"]["min_ground_clearance_m"] - 0.05
    assert by["late", "c3bf"]["rmse_m"] != by["calm", "c3bf"]["rmse_m"]
    campaign_report(tmp_path)
    summary = (tmp_path / "summary.csv").read_text().splitlines()
    assert summary[0].split(",")[:3] == ["grid_point", "condition", "safety.filter"]
    assert [line.split(",")[1] for line in summary[1:]] == ["calm", "calm", "heavy", "heavy", "late", "late"]


def test_replay_compares_a_collision_list_widened_to_text_as_equal():
    from quadcbf.campaigns.replay import compare

    row = {"collision_with": ["1"], "min_clearance_m": -0.06, "rmse_m": [1.0, 0.5, 0.25]}
    assert compare({"collision_with": [1], "min_clearance_m": -0.06, "rmse_m": [1.0, 0.5, 0.25]}, row) == []
    assert compare({"collision_with": [2], "min_clearance_m": -0.06, "rmse_m": [1.0, 0.5, 0.25]}, row) == [
        "collision_with"]
    assert compare({"collision_with": [1, "ground"], "min_clearance_m": -0.07, "rmse_m": [1.0, 0.5, 0.25]},
                   row) == ["collision_with", "min_clearance_m"]


def test_a_warm_worker_leaves_the_collector_only_what_its_flights_make():
    """warm_up() moves the modules and numba's kernels out of the cyclic collector's reach (gc.freeze): a
    full collection during the flights then walks a few thousand objects, not the hundred thousand loaded."""
    code = ("import gc; from quadcbf.campaigns.chunk import warm_up; warm_up(); "
            "print(gc.get_freeze_count(), len(gc.get_objects()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    frozen, tracked = int(out[-2]), int(out[-1])
    assert frozen > 50_000 and tracked < frozen / 20, (frozen, tracked)
