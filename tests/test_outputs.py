"""What a flight leaves behind: one atomic writer with umask-respecting modes, no NaN ever written,
the one-flight writer, and report text and plots that speak of the filter's own level."""

from __future__ import annotations

import json
import math
import os
import stat

import numpy as np
import pytest

from quadcbf.atomic_files import atomic_path, write_json_atomic, write_text_atomic
from quadcbf.reporting.flight_files import save_flight
from quadcbf.reporting.plots import FIGURES
from quadcbf.reporting.series import flight_series
from quadcbf.reporting.summary import reading
from quadcbf.safety.obstacles import sphere
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.log import FlightLog
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import iris


@pytest.fixture(scope="module")
def logs():
    sc = Scenario(name="one ball", duration_s=3.0, vehicle=iris(), vehicle_radius_m=0.2,
                  trajectory=MinimumSnap([[0, 0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5),
                  initial_position_m=np.array([0, 0, 1.0]), obstacles=(sphere([1.5, 0.05, 1.0], 0.3),))
    return {name: simulate(sc, name) for name in ("none", "c3bf", "c3bf-rotor")}


def mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_every_writer_makes_files_with_the_umask_mode(tmp_path, logs, umask):
    old = os.umask(umask)
    try:
        paths = [logs["c3bf"].save(tmp_path / "flight.npz"), write_json_atomic(tmp_path / "m.json", {"a": 1}),
                 write_text_atomic(tmp_path / "t.md", "x\n")]
    finally:
        os.umask(old)
    assert [mode(p) for p in paths] == [0o666 & ~umask] * 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["flight.npz", "m.json", "t.md"]   # no temporaries


def test_nan_is_never_written_and_a_failed_write_leaves_nothing(tmp_path):
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="not JSON compliant"):
            write_json_atomic(tmp_path / "m.json", {"mae_m": bad})
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "half.txt") as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert list(tmp_path.iterdir()) == []


def test_the_flight_writer_writes_log_and_metrics_and_refuses_a_nan_log(tmp_path, logs):
    record = save_flight(logs["c3bf"], tmp_path / "ok", plots=False)
    written = json.loads((tmp_path / "ok" / "metrics.json").read_text())
    assert {k: v for k, v in written.items() if k not in ("provenance", "parameters", "robust")} == record["metrics"]
    assert written["robust"]["mode"] == "off" and written["robust"]["disturbance_accel_m_s2"] == 0.0
    assert written["parameters"]["name"] == record["metrics"]["scenario"] and written["provenance"]["versions"]
    np.testing.assert_array_equal(FlightLog.load(tmp_path / "ok" / "flight.npz").command, logs["c3bf"].command)
    broken = FlightLog.load(tmp_path / "ok" / "flight.npz")
    broken.state[5:, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        save_flight(broken, tmp_path / "broken", plots=False)
    assert not (tmp_path / "broken").exists()


def test_report_text_names_the_correction_at_the_filter_level(logs):
    metrics = [flight_metrics(log) for log in logs.values()]
    text = " ".join(reading(metrics))
    velocity = metrics[1]["max_velocity_correction_m_s"]
    thrust = metrics[2]["max_thrust_correction_n"]
    scenario = metrics[1]["scenario"]
    assert f"by at most {velocity:.2f} m/s of commanded velocity ({scenario})." in text
    assert f"by at most {thrust:.2f} N of rotor thrust (norm over the four rotors; {scenario})." in text
    assert "0.00 m/s" not in text


def test_report_text_for_a_single_scenario_reads_well():
    one = {"scenario": "s", "filter": "c3bf", "collision": False, "min_clearance_m": 0.11, "mae_m": 0.1,
           "infeasible_steps": 0, "filter_active_fraction": 0.2, "max_velocity_correction_m_s": 0.5,
           "max_thrust_correction_n": None, "filter_time_us": None}
    base = one | {"filter": "none", "collision": True, "min_clearance_m": -0.2, "first_collision_time_s": 1.0}
    text = " ".join(reading([base, one]))
    assert "Without a filter the vehicle collides in the one scenario (s)." in text
    assert "With c3bf the vehicle does not collide in the one scenario; the minimum clearance is 0.110 m (s), " \
           "positive." in text
    assert "of the 1 scenario" not in text and "1 of 1" not in text


def test_velocity_plot_shows_the_correction_at_the_filter_level(logs):
    rotor = flight_series(logs["c3bf-rotor"])
    top, bottom = FIGURES["velocity"](rotor).axes
    assert bottom.get_ylabel() == "correction (N)"
    (line,) = bottom.get_lines()
    np.testing.assert_allclose(line.get_ydata(), rotor.thrust_correction_n)
    assert np.max(line.get_ydata()) > 0.1                       # not the flat zero of |v_cmd - v_nom|
    assert "corrects thrusts" in top.get_legend().get_texts()[1].get_text()
    _, bottom = FIGURES["velocity"](flight_series(logs["c3bf"])).axes
    assert bottom.get_ylabel() == "correction (m/s)"
