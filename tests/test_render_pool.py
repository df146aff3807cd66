"""quadcbf paper's drawing workers (reporting/render_pool.py): the same files for any number of workers, and a
worker's error reaching the caller as it was raised."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from quadcbf.errors import OutputError
from quadcbf.paper import run_paper
from quadcbf.reporting.render_pool import RenderPool, draw_animation
from quadcbf.scenarios.library import resolve_scenario
from quadcbf.scenarios.loader import load_scenario
from quadcbf.simulation.runner import simulate


def _files(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.suffix in (".png", ".gif")}  # the tables hold timings


def test_the_paper_draws_the_same_files_with_one_worker_or_two(tmp_path):
    here = run_paper(tmp_path / "one", scenarios=["sec6_two_spheres"], robust=False, workers=1)
    pooled = run_paper(tmp_path / "two", scenarios=["sec6_two_spheres"], robust=False, workers=2)
    assert [m["rmse_m"] for m in here] == [m["rmse_m"] for m in pooled]  # the same flights (timing aside)
    one, two = _files(tmp_path / "one"), _files(tmp_path / "two")
    assert sum(name.endswith(".png") for name in one) == 14 and sum(name.endswith(".gif") for name in one) == 2
    assert one.keys() == two.keys()
    assert [name for name in one if one[name] != two[name]] == []


def test_a_drawing_error_in_a_worker_is_the_error_drawing_here_raises(tmp_path):
    log = simulate(load_scenario(resolve_scenario("sec6_two_spheres")), "c3bf")
    blocked = tmp_path / "a file"
    blocked.write_text("not a folder")
    errors = []
    for workers in (1, 2):
        with RenderPool(workers) as pool, pytest.raises(OutputError) as caught:
            pool.submit(draw_animation, log, blocked / "animation.gif").result()
        errors.append(caught.value)
    assert str(errors[0]) == str(errors[1]) and str(blocked) in str(errors[1])
    assert errors[0].errno == errors[1].errno is not None


def test_output_errors_pickle_as_raised():
    error = pickle.loads(pickle.dumps(OutputError("out/plot.png", "No space left on device", 28)))
    assert (str(error), error.path, error.reason, error.errno) == ("out/plot.png: No space left on device",
                                                                   "out/plot.png", "No space left on device", 28)


def test_no_pool_without_a_worker():
    with pytest.raises(ValueError, match="workers must be >= 1"):
        RenderPool(0)
