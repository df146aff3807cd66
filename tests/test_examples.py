"""Every script in examples/ runs as a user would run it (a fresh interpreter, another working
directory), on short flights, and prints or writes what it says it does."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SRC = Path(__file__).resolve().parents[1] / "src"


def run_example(name: str, *args: str, cwd: Path) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")]))
    done = subprocess.run([sys.executable, str(EXAMPLES / name), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    return done.stdout


TESTED_ELSEWHERE = {"gym_shield.py": "test_gym_env.py"}
"""Examples another test file runs (the Gymnasium one needs the [gym] extra, which that file skips without)."""
NEEDS_ISAAC_SIM = "pegasus_iris_c3bf.py"
"""Runs only inside Isaac Sim with Pegasus (not on these machines): compiled here, and its adapter tested by
tests/test_pegasus.py."""


def test_every_example_is_tested():
    tested = set(re.findall(r'run_example\("(\w+\.py)"', Path(__file__).read_text()))
    assert tested | set(TESTED_ELSEWHERE) | {NEEDS_ISAAC_SIM} == {p.name for p in EXAMPLES.glob("*.py")}
    tests = Path(__file__).resolve().parent
    for name, test_file in TESTED_ELSEWHERE.items():
        assert f'"{name}"' in (tests / test_file).read_text(), (name, test_file)


def test_the_isaac_sim_example_compiles_and_flies_the_adapter():
    source = (EXAMPLES / NEEDS_ISAAC_SIM).read_text()
    compile(source, NEEDS_ISAAC_SIM, "exec")
    assert "QuadcbfBackend" in source and "NOT RUN HERE" in source


def test_fly_and_plot(tmp_path):
    out = run_example("fly_and_plot.py", "sec6_two_spheres", "--duration", "3", "--out", "figs", cwd=tmp_path)
    assert re.search(r"^none  min clearance -\d\.\d{3} m, collision True", out, re.M), out
    assert re.search(r"^c3bf  min clearance \+\d\.\d{3} m, collision False", out, re.M), out
    for name in ("none", "c3bf"):
        folder = tmp_path / "figs" / name
        assert len(list(folder.glob("*.png"))) == 7 and len(list(folder.glob("*.pdf"))) == 7
        assert (folder / "animation.gif").stat().st_size > 0
    assert "sec6_two_spheres" in (tmp_path / "figs" / "report.html").read_text()


def test_plugin_filter(tmp_path):
    out = run_example("plugin_filter.py", "--duration", "5", cwd=tmp_path)
    lines = {line.split()[0]: line for line in out.splitlines()}
    assert "collision yes" in lines["none"]
    assert "collision no" in lines["c3bf"] and "(brake)" in lines["brake"]
    assert float(re.search(r"min clearance ([-+]\d\.\d+)", lines["brake"]).group(1)) > 0


def test_compare_on_your_field(tmp_path):
    out = run_example("compare_on_your_field.py", "--duration", "4", "--filters", "none,c3bf", "--no-plots",
                      "--out", "field", cwd=tmp_path)
    assert "Table V" in out and "my_field" in out
    results = json.loads((tmp_path / "field" / "results.json").read_text())
    assert [(m["scenario"], m["filter"]) for m in results["flights"]] == [
        ("my_field", "none"), ("my_field", "c3bf"), ("my_field", "c3bf, robust auto")]
    assert len(results["scenarios"]["my_field"]["obstacles"]) == 4
    assert (tmp_path / "field" / "my_field.toml").is_file()


def test_read_campaign(tmp_path):
    pytest.importorskip("pyarrow")
    out = run_example("read_campaign.py", cwd=tmp_path)
    assert out.startswith("8 flights, ")
    rows = dict(re.findall(r"^(\w+) +4 flights, +(\d+) collisions", out, re.M))
    assert rows["c3bf"] == "0" and int(rows["none"]) > 0
