"""For the researcher's desk (issue 13): figures side by side on shared axes, the side view, moving
obstacles at their closest approach, paper formats, the report's links and sizes, the animation's
real-time playback and legend; the CLI's --set, replays, outputs kept, provenance."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from matplotlib.lines import Line2D
from PIL import Image

from quadcbf.reporting import animation as anim_mod
from quadcbf.reporting.animation import FlightAnimation, animate_flight, frame_plan
from quadcbf.reporting.html_report import write_report
from quadcbf.reporting.plots import PLOT_NAMES, build_figures, plot_flight, plot_flights
from quadcbf.reporting.series import flight_series
from quadcbf.reporting.side import side_frame
from quadcbf.safety.obstacles import cylinder, sphere
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.metrics import clearance_table, flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import iris

MOVING = sphere([1.6, -0.9, 1.0], 0.3, velocity=(0.0, 0.35, 0.0))


def scenario(name: str = "desk") -> Scenario:
    traj = MinimumSnap([[0, 0, 1.0], [3.0, 0.3, 1.1]], speed_m_s=1.5)
    return Scenario(name=name, duration_s=3.0, vehicle=iris(), vehicle_radius_m=0.2, trajectory=traj,
                    initial_position_m=np.array([0, 0, 1.0]),
                    obstacles=(sphere([1.2, 0.1, 1.0], 0.3), cylinder([2.4, -0.5, 1.0], 0.2, 2.0), MOVING))


@pytest.fixture(scope="module")
def pair():
    sc = scenario()
    return [simulate(sc, "none"), simulate(sc, "c3bf")]


def limits(ax) -> tuple:
    if ax.name == "3d":
        return ax.get_xlim(), ax.get_ylim(), ax.get_zlim()
    return ax.get_xlim(), ax.get_ylim()


# ---------------------------------------------------------------- (a) figures


@pytest.mark.parametrize("name", PLOT_NAMES)
def test_side_by_side_panels_share_their_axes(pair, name):
    series = [flight_series(log) for log in pair]
    solo = build_figures(series, name, share=False)
    shared = build_figures(series, name, share=True)
    assert len(shared[0].axes) == len(shared[1].axes)  # the rows line up (velocity: both get two panels)
    for a, b in zip(shared[0].axes, shared[1].axes, strict=True):
        assert a.get_xlim() == b.get_xlim()
        if a.get_ylabel() == b.get_ylabel():
            np.testing.assert_allclose(limits(a), limits(b))
    if name == "velocity":
        assert [len(f.axes) for f in solo] == [1, 2] and [len(f.axes) for f in shared] == [2, 2]


def test_the_path_views_are_drawn_to_one_scale(pair):
    """The same obstacle is the same size in both columns: equal limits and equal axes boxes once drawn."""
    series = [flight_series(log) for log in pair]
    for name in ("top_down", "side_view"):
        figs = build_figures(series, name)
        for f in figs:
            f.canvas.draw()
        a, b = (f.axes[0] for f in figs)
        np.testing.assert_allclose(a.get_position().bounds, b.get_position().bounds)
        np.testing.assert_allclose(limits(a), limits(b))


def test_the_side_view_shows_the_flown_height_along_the_track(pair):
    log = pair[1]
    s = flight_series(log)
    fig = build_figures([s], "side_view", share=False)[0]
    ax = fig.axes[0]
    flown = next(ln for ln in ax.get_lines() if ln.get_label() == "flown")
    xy = flown.get_xydata()
    np.testing.assert_allclose(xy[:, 1], log.position[:, 2])  # a 3 s flight is not thinned
    start, end = log.reference[0, :2], log.reference[-1, :2]
    u = (end - start) / np.linalg.norm(end - start)
    np.testing.assert_allclose(xy[:, 0], (log.position[:, :2] - start) @ u, atol=1e-12)
    assert side_frame(s).label.startswith("along-track")
    # the fixed sphere's silhouette is a circle of its radius about its centre's projection
    body = ax.patches[0].get_xy()
    centre = np.array([(np.array([1.2, 0.1]) - start) @ u, 1.0])
    np.testing.assert_allclose(np.linalg.norm(body - centre, axis=1), 0.3, atol=1e-9)


def test_a_moving_obstacle_is_drawn_where_it_was_at_the_closest_approach(pair):
    log = pair[1]
    clearance, _ = clearance_table(log)
    k = int(np.argmin(clearance[:, 2]))
    fig = build_figures([flight_series(log)], "top_down", share=False)[0]
    ax = fig.axes[0]
    body = ax.patches[4].get_xy()  # fixed sphere (2), cylinder (2), then the moving one at the closest approach
    np.testing.assert_allclose(np.linalg.norm(body - MOVING.center_at(log.time_s[k])[:2], axis=1), 0.3, atol=1e-9)
    marker = next(ln for ln in ax.get_lines() if ln.get_label() == "vehicle at closest approach")
    np.testing.assert_allclose(marker.get_xydata()[0], log.position[k, :2])
    assert any(f"t = {log.time_s[k]:.2f} s" in t.get_text() for t in ax.texts)


def test_plots_in_every_format_at_the_dpi_asked_and_titles_without_ids(pair, tmp_path):
    paths = plot_flight(pair[1], tmp_path, dpi=50, formats=("png", "pdf", "svg"), titles="plain")
    assert tuple(paths) == PLOT_NAMES
    for name in PLOT_NAMES:
        assert (tmp_path / f"{name}.pdf").read_bytes().startswith(b"%PDF")
        assert "<svg" in (tmp_path / f"{name}.svg").read_text()[:2000]
    with Image.open(paths["attitude"]) as im:
        assert im.size == (320, 220)  # 6.4 x 4.4 in at 50 dpi
    s = flight_series(pair[1], titles="plain")
    for name in PLOT_NAMES:
        fig = build_figures([s], name, share=False)[0]
        titles = [ax.get_title() for ax in fig.axes] + [fig._suptitle.get_text() if fig._suptitle else ""]
        assert not any("desk" in t for t in titles), name
        assert any(t.startswith("c3bf: ") for t in titles), name
    none = flight_series(pair[1], titles="none")
    assert all(ax.get_title() == "" for ax in build_figures([none], "tracking_error", share=False)[0].axes)
    with pytest.raises(ValueError, match="unknown plot format"):
        plot_flight(pair[1], tmp_path, formats=("png", "jpg"))


def test_the_zero_clearance_line_is_in_the_legend(pair):
    fig = build_figures([flight_series(pair[0])], "distance", share=False)[0]
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert "zero clearance (contact)" in labels


def test_report_images_link_to_full_size_carry_their_size_and_tables_scroll(pair, tmp_path):
    dirs = [tmp_path / "desk" / "none", tmp_path / "desk" / "c3bf"]
    drawn = plot_flights(pair, dirs)
    flights = [{"scenario": "desk", "filter": f, "plots": p} for f, p in zip(("none", "c3bf"), drawn, strict=True)]
    page = write_report(tmp_path, [flight_metrics(log) for log in pair], flights).read_text()
    imgs = re.findall(r'<a href="([^"]+)" title="open at full size"><img src="data:image/png;base64,[^"]+" '
                      r'alt="[^"]+" width="(\d+)" height="(\d+)"', page)
    assert len(imgs) == 2 * len(PLOT_NAMES)
    for href, w, h in imgs:
        with Image.open(tmp_path / href) as im:
            assert im.size == (int(w), int(h))
    assert page.count('<div class="scroll"><table class="data">') >= 3
    assert "@media (max-width:700px)" in page


# ---------------------------------------------------------------- (d) animations


def test_animations_play_in_real_time_and_say_so(pair):
    s = flight_series(pair[1])
    frames, playback = frame_plan(s, fps=20, max_frames=600)
    assert len(frames) == 61 and playback == pytest.approx(1.0)  # 3 s at 20 fps
    np.testing.assert_allclose(np.diff(s.time_s[frames]), 0.05, atol=0.003)
    frames, playback = frame_plan(s, fps=20, max_frames=31)
    assert len(frames) == 31 and playback == pytest.approx(2.0)
    frames, playback = frame_plan(s, 20, 600)
    movie = FlightAnimation(s, frames, playback)
    movie.update(30)
    k = frames[30]
    shown = f"t = {s.time_s[k]:.2f} s   clearance {s.clearance_m[k]:+.2f} m   playback 1x real time"
    assert movie.clock.text() == shown
    labels = [t.get_text() for t in movie.fig.legends[0].get_texts()]
    assert {"reference", "flown", "vehicle centre (red: contact)", "safe radius (obstacle + vehicle)"} <= set(labels)
    # the vehicle is its centre point: touching the dashed outline (obstacle + vehicle radius) is touching
    assert isinstance(movie.vehicle, Line2D) and movie.vehicle.get_marker() == "o"
    np.testing.assert_allclose(movie.vehicle.get_xydata()[0], s.position_m[frames[30], :2])


def test_the_clock_line_in_pieces_is_the_line_drawn_at_once(pair):
    """The clock's fixed words live in the background and only its numbers are redrawn (reporting/clock_line.py):
    the frame must be the one the whole line, drawn as one text, gives, pixel for pixel."""
    s = flight_series(pair[1])
    frames, playback = frame_plan(s, 20, 600)
    movie = FlightAnimation(s, frames, playback)
    movie.blit(37)
    pieces = np.asarray(movie.canvas.buffer_rgba()).copy()
    line = movie.clock.text()
    assert line.startswith("t = ") and "clearance" in line
    movie.clock.static.set_visible(False)
    for field in movie.clock.fields:
        field.set_visible(False)
    movie.ax.text(0.02, 0.97, line, transform=movie.clock.static.get_transform(), va="baseline",
                  fontproperties=movie.clock.static.get_fontproperties())
    movie.canvas.draw()
    whole = np.asarray(movie.canvas.buffer_rgba()).copy()
    np.testing.assert_array_equal(pieces, whole)
    movie.ax.texts[-1].set_visible(False)
    movie.canvas.draw()
    assert (np.asarray(movie.canvas.buffer_rgba()) != whole).any(axis=2).sum() > 200  # the line's ink is there
    with pytest.raises(ValueError, match="wider than its field"):
        movie.clock.set("12345.00", "+0.1")


def test_the_side_view_and_the_baseline_are_animated(pair, tmp_path, monkeypatch):
    monkeypatch.setattr(anim_mod, "_mp4_writer", lambda fps: None)
    (gif,) = animate_flight(pair[0], tmp_path / "side.gif", view="side", max_frames=8)
    with Image.open(gif) as im:
        assert im.n_frames == 8
    with pytest.raises(ValueError, match="view must be one of top, side"):
        animate_flight(pair[0], tmp_path / "x.gif", view="front")


# ---------------------------------------------------------------- (b) the command line

SHORT = ('name = "short"\nduration = 2.0\n[trajectory]\nkind = "minsnap"\nwaypoints = [[0, 0, 1], [2.5, 0.2, 1.1]]\n'
         'speed = 1.5\n[[obstacles]]\nshape = "sphere"\ncenter = [1.3, 0.1, 1.0]\nradius = 0.3\n')


@pytest.fixture
def short_toml(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    return path


def invoke(*args):
    from click.testing import CliRunner

    from quadcbf.cli import main

    return CliRunner().invoke(main, [str(a) for a in args])


def test_set_changes_the_flown_scenario_and_a_bad_key_is_named(short_toml, tmp_path):
    plain = invoke("run", short_toml, "--out", tmp_path / "a", "--json")
    changed = invoke("run", short_toml, "--out", tmp_path / "b", "--json", "--set", "obstacles.0.radius=0.45",
                     "--set", "safety.filter=none", "--set", "name=renamed")
    assert plain.exit_code == 0 and changed.exit_code == 0, changed.output
    a, b = json.loads(plain.stdout), json.loads(changed.stdout)
    assert b["safe_radius_m"] - a["safe_radius_m"] == pytest.approx(0.15)  # the radius 0.3 -> 0.45
    assert (a["filter"], b["filter"], b["scenario"]) == ("c3bf", "none", "renamed")
    assert b["parameters"]["obstacles"][0]["radius_m"] == 0.45
    typo = invoke("run", short_toml, "--out", tmp_path / "c", "--set", "safety.kapa=2")
    assert typo.exit_code == 2 and "Traceback" not in typo.output
    assert re.fullmatch(r"error: \S*short\.toml: safety\.kapa: unknown key 'kapa'; did you mean 'kappa'\? .*"
                        r"\(from --set safety\.kapa=2\)\n", typo.stderr), typo.stderr
    bad = invoke("animate", short_toml, "--out", tmp_path / "d", "--set", "obstacles.0.radius=-1")
    assert bad.exit_code == 2 and "obstacles[0].radius: must be > 0, got -1 (from --set" in bad.stderr
    malformed = invoke("run", short_toml, "--set", "kappa")
    assert malformed.exit_code == 2 and "expected KEY=VALUE" in malformed.stderr
    assert not (tmp_path / "c").exists() and not (tmp_path / "d").exists()


def test_run_after_animate_keeps_the_animation_and_plot_replays_the_saved_flight(short_toml, tmp_path,
                                                                                  monkeypatch):
    import quadcbf.simulation.runner
    from quadcbf.simulation.log import FlightLog

    out = tmp_path / "flight"
    assert invoke("animate", short_toml, "--out", out).exit_code == 0
    gif = (out / "animation.gif").read_bytes()
    ran = invoke("run", short_toml, "--out", out, "--plots")
    assert ran.exit_code == 0, ran.output
    assert (out / "animation.gif").read_bytes() == gif  # run wrote no animation, so it removed none
    assert re.search(r"command wall time \d+\.\d s", ran.stdout) and "flight wall time (s)" in ran.stdout
    flown = {p.name: np.asarray(Image.open(p)) for p in out.glob("*.png")}
    assert len(flown) == len(PLOT_NAMES)
    again = simulate_short(short_toml)

    def refuse(*args, **kwargs):
        raise AssertionError("a replay must not fly")

    monkeypatch.setattr(quadcbf.simulation.runner, "simulate", refuse)
    replay = tmp_path / "replay"
    shown = invoke("plot", out / "flight.npz", "--out", replay, "--format", "png,svg")
    assert shown.exit_code == 0, shown.output
    for name, pixels in flown.items():
        np.testing.assert_array_equal(np.asarray(Image.open(replay / name)), pixels)
        assert (replay / name.replace(".png", ".svg")).is_file()
    # the figures' data, drawn from the saved log and from a fresh flight, are the same numbers
    log = FlightLog.load(out / "flight.npz")
    for name in ("side_view", "distance"):
        a, b = (build_figures([flight_series(x)], name, share=False)[0] for x in (log, again))
        for ax_a, ax_b in zip(a.axes, b.axes, strict=True):
            for la, lb in zip(ax_a.get_lines(), ax_b.get_lines(), strict=True):
                np.testing.assert_array_equal(la.get_xydata(), lb.get_xydata())
    animated = invoke("animate", out / "flight.npz", "--out", tmp_path / "anim", "--view", "side")
    assert animated.exit_code == 0 and (tmp_path / "anim" / "animation.gif").is_file()
    assert invoke("animate", out / "flight.npz", "--filter", "none").exit_code == 2
    missing = invoke("plot", tmp_path / "nope.npz")
    assert missing.exit_code == 2 and "saved flight not found" in missing.stderr
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    junk = invoke("plot", tmp_path / "junk.npz")
    assert junk.exit_code == 2 and "not a quadcbf flight log" in junk.stderr


def simulate_short(path):
    from quadcbf.scenarios.loader import load_scenario
    from quadcbf.simulation.runner import simulate as fly

    return fly(load_scenario(path))


def test_scenarios_path_shows_the_shipped_file():
    from quadcbf.scenarios.loader import load_scenario

    shown = invoke("scenarios", "--path", "sec6_two_spheres")
    assert shown.exit_code == 0
    path = shown.stdout.strip()
    assert path.endswith("sec6_two_spheres.toml") and load_scenario(path).name == "sec6_two_spheres"
    wrong = invoke("scenarios", "--path", "sec6_two_sphere")
    assert wrong.exit_code == 2 and "did you mean 'sec6_two_spheres'" in wrong.stderr


def test_the_progress_rate_leaves_out_the_first_flight(monkeypatch):
    from quadcbf.cli_options import FlightBar

    clock = [1000.0]
    bar = FlightBar(5)
    monkeypatch.setattr(bar.bar, "_time", lambda: clock[0])
    bar.bar.start_t = clock[0]
    bar.start("a")
    clock[0] += 150.0  # the first flight, with the compile
    bar.start("b")
    for label in ("c", "d"):
        clock[0] += 2.0
        bar.start(label)
    d = bar.bar.format_dict
    rate = (d["n"] - d["initial"]) / d["elapsed"]
    assert d["n"] == 3 and rate == pytest.approx(0.5)  # 2 flights in 4 s, not 3 in 154 s
    assert "first flight 150 s" in str(bar.bar)
    bar.close()


# ---------------------------------------------------------------- (c) provenance and the report


def test_metrics_and_results_carry_provenance_and_the_report_shows_it(short_toml, tmp_path):
    import subprocess

    second = tmp_path / "second.toml"
    second.write_text(SHORT.replace('"short"', '"second"').replace("radius = 0.3", "radius = 0.25"))
    out = tmp_path / "cmp"
    done = invoke("paper", "--out", out, "--scenarios", f"{short_toml},{second}", "--no-video",
                  "--set", "safety.kappa=1.5", "--format", "png,pdf", "--titles", "plain")
    assert done.exit_code == 0, done.output
    assert re.search(r"command wall time \d+\.\d s", done.stdout)
    results = json.loads((out / "results.json").read_text())
    assert [(m["scenario"], m["filter"]) for m in results["flights"]] == [
        ("short", "none"), ("short", "c3bf"), ("short", "c3bf, robust auto"),
        ("second", "none"), ("second", "c3bf"), ("second", "c3bf, robust auto")]
    assert results["scenarios"]["second"]["obstacles"][0]["radius_m"] == 0.25
    assert results["scenarios"]["short"]["safety"]["kappa"] == 1.5
    prov = results["provenance"]
    assert prov["versions"]["numpy"] == np.__version__ and prov["python"]
    import numba

    import quadcbf

    assert prov["versions"]["numba"] == numba.__version__ and prov["versions"]["quadcbf"] == quadcbf.__version__
    head = subprocess.run(["git", "-C", str(__import__("pathlib").Path(quadcbf.__file__).parent), "rev-parse",
                           "HEAD"], capture_output=True, text=True)
    if head.returncode == 0:
        assert prov["git"]["commit"] == head.stdout.strip()
    assert "--scenarios" in prov["command"]
    for folder in ("short/none", "short/c3bf", "second/c3bf"):
        metrics = json.loads((out / folder / "metrics.json").read_text())
        assert metrics["provenance"]["versions"]["numpy"] == np.__version__
        assert metrics["provenance"]["date"] == prov["date"]
        assert metrics["parameters"]["name"] == folder.split("/")[0]
        assert (out / folder / "side_view.pdf").read_bytes().startswith(b"%PDF")
    html = (out / "report.html").read_text()
    for text in ("Provenance", np.__version__, "Scenario parameters", "<summary>second</summary>", "radius_m"):
        assert text in html, text
    assert "edge case" not in html.lower() and "c3bf-rotor" not in html  # notes speak only of flights flown
    assert not (out / "edge_close_obstacle").exists()


def test_the_reading_names_the_scenario_of_each_extreme_and_explains_a_mean_above_p99():
    from quadcbf.reporting.summary import reading
    from quadcbf.reporting.tables import all_tables, tables_markdown

    def m(scenario, p99, top, correction):
        return {"scenario": scenario, "filter": "c3bf", "mae_m": 0.1, "collision": False, "min_clearance_m": 0.2,
                "filter_active_fraction": 0.3, "max_velocity_correction_m_s": correction, "infeasible_steps": 0,
                "filter_time_us": {"mean": 5.0 if top < 1000 else 40.0, "p50": 4.0, "p99": p99, "max": top}}

    text = " ".join(reading([m("calm", 9.0, 50.0, 0.4), m("busy", 20.0, 4000.0, 1.1)]))
    assert "1.10 m/s of commanded velocity (busy)" in text
    assert "at most 20.0 µs (busy)" in text and "4000 µs (busy" in text
    assert "4.0 µs typically" in text
    note = all_tables([m("calm", 9.0, 50.0, 0.4), m("busy", 20.0, 4000.0, 1.1)])[2].note
    assert note.startswith("A mean above p99 (busy / c3bf)") and "calm" not in note
    assert "A mean above p99" in tables_markdown([m("busy", 20.0, 4000.0, 1.1)])
    assert all_tables([m("calm", 9.0, 50.0, 0.4)])[2].note == ""


def test_without_ffmpeg_the_gif_is_written_and_a_line_says_why_there_is_no_mp4(pair, tmp_path, monkeypatch):
    saved = pair[1].save(tmp_path / "flight.npz")
    monkeypatch.setattr(anim_mod, "ffmpeg_available", lambda: False)
    monkeypatch.setattr(anim_mod, "_mp4_writer", lambda fps: None)
    shown = invoke("animate", saved, "--speed", "4")
    assert shown.exit_code == 0, shown.output
    assert shown.stdout == f"wrote {tmp_path / 'animation.gif'}\n" and not (tmp_path / "animation.mp4").exists()
    assert "note: no ffmpeg found, so no MP4 was written (the GIF is complete)" in shown.stderr
    with Image.open(tmp_path / "animation.gif") as im:
        assert im.n_frames == 16  # 3 s at 4x real time, 20 frames per second of playback
