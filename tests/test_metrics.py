"""Metrics and the flight loop's guards: centre distance agrees with collision for every shape, a diverged
or NaN flight never yields metrics, corrections are reported at the filter's level, plug-in filters keep
their names, and the real-time factor excludes numba's one-off load."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from quadcbf.dynamics.backend import EmbeddedBackend
from quadcbf.dynamics.state import STATE_SIZE
from quadcbf.safety.filters import FilterOutcome
from quadcbf.safety.kernel import N_FLAGS
from quadcbf.safety.obstacles import box, cylinder, pack, sphere
from quadcbf.scenarios.loader import load_scenario
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.log import CMD_WIDTH, FlightLog
from quadcbf.simulation.metrics import clearance_table, flight_metrics
from quadcbf.simulation.runner import FlightDivergedError, simulate
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import iris

VEHICLE_RADIUS = 0.2


def synthetic_log(positions, obstacles, filter_name: str = "none") -> FlightLog:
    """A log of a vehicle at the given positions (level, at rest), one tick each, tracking them exactly."""
    p = np.atleast_2d(np.asarray(positions, dtype=float))
    n, m = len(p), len(obstacles)
    state = np.zeros((n, STATE_SIZE))
    state[:, 0:3] = p
    state[:, 6:15] = np.eye(3).reshape(9)
    reference = np.zeros((n, 18))
    reference[:, 0:3] = p
    meta = {"scenario": "synthetic", "filter": filter_name, "duration_s": float(n - 1) * 0.01,
            "vehicle_radius_m": VEHICLE_RADIUS, "wall_time_s": 0.1}
    return FlightLog(np.arange(n) * 0.01, state, reference, np.zeros((n, CMD_WIDTH)), np.zeros((n, m)),
                     np.zeros((n, m), dtype=bool), np.zeros((n, N_FLAGS)), np.zeros(n), pack(obstacles), meta)


POST = cylinder([0.0, 0.0, 0.0], 0.5, height=2.0)   # top face at z = 1, safe radius 0.7


def test_half_a_metre_above_a_cylinder_top_is_not_inside_the_safe_radius():
    m = flight_metrics(synthetic_log([[0.0, 0.0, 1.5]], [POST]))
    assert m["min_clearance_m"] == pytest.approx(0.3) and m["collision"] is False
    assert m["safe_radius_m"] == pytest.approx(0.7)
    assert m["min_center_distance_m"] == pytest.approx(1.0)      # safe radius + clearance, not 0.5
    touching = flight_metrics(synthetic_log([[0.0, 0.0, 1.5], [0.1, 0.0, 1.1]], [POST]))
    assert touching["collision"] and touching["min_center_distance_m"] == pytest.approx(0.6)


def test_beside_a_cylinder_and_at_a_sphere_the_distance_stays_the_seed_measure():
    m = flight_metrics(synthetic_log([[1.0, 0.0, 0.9], [1.2, 0.0, 0.0]], [POST]))
    assert m["min_center_distance_m"] == pytest.approx(1.0)      # distance to the axis
    ball = sphere([3.0, 0.0, 1.0], 0.5)
    m = flight_metrics(synthetic_log([[2.0, 0.0, 1.0], [1.5, 0.5, 1.0]], [ball]))
    assert m["min_center_distance_m"] == pytest.approx(1.0)


@pytest.mark.parametrize("obstacle", [POST, cylinder([0.3, -0.2, 0.5], 0.4, height=0.6, axis=[1.0, 2.0, 0.5]),
                                      cylinder([0.0, 0.0, 0.0], 0.5), sphere([0.1, 0.0, 0.2], 0.6),
                                      box([0.2, 0.1, -0.3], [1.5, 0.4, 2.0], yaw_deg=-25.0)],
                         ids=["vertical", "tilted", "unbounded", "sphere", "box"])
def test_centre_distance_below_safe_radius_iff_collision(obstacle):
    rng = np.random.default_rng(3)
    points = rng.uniform(-2.0, 2.0, (4000, 3))
    clearance, center = clearance_table(synthetic_log(points, [obstacle]))
    safe = obstacle.radius_m + VEHICLE_RADIUS
    np.testing.assert_array_equal(center[:, 0] < safe, clearance[:, 0] < 0.0)
    assert (clearance < 0).any() and (clearance > 0).any()


def test_a_box_in_table_v_is_its_own_centre_set():
    """Beside a wall the centre distance is the distance to the box and the safe radius the vehicle's."""
    wall = box([2.0, 0.0, 1.0], [0.2, 4.0, 2.0])  # front face at x = 1.9
    m = flight_metrics(synthetic_log([[0.0, 0.0, 1.0], [1.2, 1.0, 1.5], [1.6, 2.3, 1.0]], [wall]))
    assert m["safe_radius_m"] == pytest.approx(VEHICLE_RADIUS)
    assert m["min_clearance_m"] == pytest.approx(np.hypot(0.3, 0.3) - VEHICLE_RADIUS)  # past the wall's end
    assert m["min_center_distance_m"] == pytest.approx(np.hypot(0.3, 0.3)) and m["collision"] is False
    hit = flight_metrics(synthetic_log([[1.75, 0.0, 1.0]], [wall]))
    assert hit["collision"] and hit["min_center_distance_m"] == pytest.approx(0.15)


def test_a_nan_state_has_no_metrics():
    log = synthetic_log([[3.0, 0.0, 1.0], [3.0, 0.0, 1.0], [3.0, 0.0, 1.0]], [sphere([0.0, 0.0, 1.0], 0.5)])
    log.state[1:, 0] = np.nan
    with pytest.raises(ValueError, match=r"non-finite values from t = 0.010 s \(tick 1\)"):
        flight_metrics(log)


def scenario(**kw) -> Scenario:
    base = dict(name="open", duration_s=3.0, vehicle=iris(), vehicle_radius_m=0.2,
                trajectory=MinimumSnap([[0, 0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5),
                initial_position_m=np.array([0, 0, 1.0]), obstacles=(sphere([1.5, 0.05, 1.0], 0.3),))
    return Scenario(**(base | kw))


@pytest.mark.parametrize("loop", ["compiled", "python"])
def test_a_diverging_flight_raises_instead_of_returning_nan(loop):
    slow = scenario(physics_hz=1.0, control_hz=1.0, duration_s=10.0)
    kwargs = {"backend": EmbeddedBackend(slow.vehicle)} if loop == "python" else {}
    with pytest.raises(FlightDivergedError, match=r"open: the flight diverged at t = \d+\.000 s \(") as info:
        simulate(slow, "none", **kwargs)
    assert 0.0 < info.value.time_s <= 10.0


def test_an_arithmetic_failure_during_the_flight_is_a_diverged_flight():
    """A step that fails with an ArithmeticError (as a compiled kernel does on 0/0 once numbers have
    overflowed) is reported as a diverged flight at the time it happened, not as a bare traceback."""

    class FailingBackend(EmbeddedBackend):
        def step(self, rotor_speed_cmd_rad_s, dt_s):
            x = super().step(rotor_speed_cmd_rad_s, dt_s)
            if x[0] > 1.0:  # about a third of the way
                raise ZeroDivisionError("division by zero")
            return x

    sc = scenario()
    with pytest.raises(FlightDivergedError, match=r"arithmetic failure: ZeroDivisionError") as info:
        simulate(sc, "c3bf", backend=FailingBackend(sc.vehicle))
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    assert 0.5 < info.value.time_s < sc.duration_s


def test_inputs_the_loader_would_refuse_are_refused_by_simulate_too():
    with pytest.raises(ValueError, match=r"initial state is out of range \(speed 1e\+300 m/s, above the 1000 m/s"):
        simulate(scenario(initial_velocity_m_s=np.array([1e300, 0.0, 0.0])), "none")
    with pytest.raises(ValueError, match=r"duration: 1e\+12 s at sim.control_hz = 500 Hz is 5e\+14 control ticks"):
        simulate(scenario(duration_s=1e12), "none")


class _NanAfter:
    """A trajectory built in code that turns non-finite at ``t_bad_s`` (only ``sample``: no compiled table)."""

    def __init__(self, trajectory: MinimumSnap, t_bad_s: float) -> None:
        self.trajectory, self.t_bad_s, self.duration_s = trajectory, t_bad_s, trajectory.duration_s

    def sample(self, t):
        ref = self.trajectory.sample(t)
        ref.position[np.asarray(t) >= self.t_bad_s] = np.nan
        return ref


def test_a_non_finite_reference_is_refused_with_its_first_time():
    """The finite-sum shortcut of the reference check still finds the first bad tick (control ticks of 2 ms)."""
    base = MinimumSnap([[0, 0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5)
    with pytest.raises(ValueError, match=r"open: the trajectory gives a non-finite reference at t = 1\.000 s"):
        simulate(scenario(trajectory=_NanAfter(base, 1.0)), "none")
    assert flight_metrics(simulate(scenario(trajectory=_NanAfter(base, 1e9)), "none"))["collision"]


def test_the_default_filter_of_a_scenario_built_in_code_is_c3bf():
    log = simulate(scenario())
    assert log.meta["filter"] == "c3bf" and flight_metrics(log)["collision"] is False


@pytest.fixture(scope="module")
def flights():
    sc = scenario()
    return {name: flight_metrics(simulate(sc, name)) for name in ("none", "c3bf", "c3bf-rotor")}


def test_corrections_are_reported_at_the_filter_level(flights):
    assert flights["none"]["max_velocity_correction_m_s"] == 0.0 and flights["none"]["max_thrust_correction_n"] == 0.0
    assert flights["c3bf"]["max_velocity_correction_m_s"] > 0.1 and flights["c3bf"]["max_thrust_correction_n"] is None
    rotor = flights["c3bf-rotor"]
    assert rotor["filter_level"] == "rotor" and rotor["max_velocity_correction_m_s"] is None
    assert rotor["max_thrust_correction_n"] > 0.1


def test_thrust_correction_is_the_largest_change_of_the_four_thrusts():
    log = simulate(scenario(), "c3bf-rotor")
    nominal, applied = log.thrusts_nominal, log.thrusts
    assert np.all(np.isfinite(nominal)) and not np.array_equal(nominal, applied)
    expected = np.max(np.linalg.norm(applied - nominal, axis=1))
    assert flight_metrics(log)["max_thrust_correction_n"] == pytest.approx(expected)
    velocity_level = simulate(scenario(), "c3bf")   # the thrusts are the controller's own
    np.testing.assert_array_equal(velocity_level.thrusts_nominal, velocity_level.thrusts)


class Brake:
    """A user's filter: halve the nominal velocity."""

    rotor_level = False

    def __init__(self, name: str | None = None) -> None:
        if name:
            self.name = name

    def __call__(self, t, x, nominal, a_d):
        return 0.5 * np.asarray(nominal), FilterOutcome(np.zeros(1), np.zeros(1, dtype=bool), np.zeros(N_FLAGS))


@pytest.mark.parametrize(("filt", "label"), [(Brake(), "Brake"), (Brake("half-speed"), "half-speed")])
def test_a_plug_in_filter_is_labelled_by_its_name(filt, label):
    log = simulate(replace(scenario(), duration_s=0.5), "none", safety_filter=filt)
    m = flight_metrics(log)
    assert m["filter"] == label and m["filter_level"] == "velocity" and m["solver"] is None
    assert m["filter_time_us"] is not None and m["filter_time_us"]["max"] > 0.0
    assert m["max_velocity_correction_m_s"] > 0.0


def test_no_filter_leaves_filter_times_zero_in_both_loops():
    compiled = simulate(scenario(), "none")
    python = simulate(scenario(), "none", backend=EmbeddedBackend(iris()))
    assert compiled.meta["loop"] == "compiled" and python.meta["loop"] == "python"
    assert not compiled.filter_time_us.any() and not python.filter_time_us.any()


FIRST_FLIGHTS = """
import json
from quadcbf.scenarios.loader import load_scenario
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
sc = load_scenario("sec6_two_spheres")
print(json.dumps([flight_metrics(simulate(sc, "c3bf")) for _ in range(2)]))
"""


def test_real_time_factor_excludes_the_one_off_load_of_the_first_flight():
    """In a fresh process the first call pays numba's load; the flight loop's own time does not."""
    out = subprocess.run([sys.executable, "-c", FIRST_FLIGHTS], capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    first, second = json.loads(out.stdout)
    for m in (first, second):
        assert m["loop_time_s"] > 0.0
        assert m["real_time_factor"] == pytest.approx(m["duration_s"] / m["loop_time_s"])
    # The load (~0.3 s, cache read and dispatch) happened outside the loop's own interval. No speed is
    # asserted: on a loaded machine any two timings may differ by more than a small bound.
    assert first["wall_time_s"] - first["loop_time_s"] > 0.02


def test_shipped_scenario_metrics_are_json_without_nan():
    m = flight_metrics(simulate(load_scenario("sec7_two_cylinders"), "c3bf"))
    json.dumps(m, allow_nan=False)
    assert m["min_center_distance_m"] > m["safe_radius_m"] and not m["collision"]
