"""A flight's set-up outside the loop: the log's meta (strict-JSON parameters, the mission's goal), the
scenario a filter name gives, and the log buffers the loops fill without a zeroing pass."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest

from quadcbf.errors import InputError
from quadcbf.safety.config import SafetyConfig
from quadcbf.safety.obstacles import sphere
from quadcbf.scenarios.library import shipped_scenarios
from quadcbf.scenarios.loader import load_scenario
from quadcbf.scenarios.model import Scenario
from quadcbf.scenarios.parameters import jsonable, scenario_parameters
from quadcbf.simulation import inputs
from quadcbf.simulation.runner import mission_goal, simulate, with_filter
from quadcbf.trajectories.base import Pieces
from quadcbf.trajectories.hover import Hover
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.trajectories.waypoints import WaypointMission
from quadcbf.vehicle import iris


class Pair(NamedTuple):
    low: float
    high: np.float64


@dataclass(frozen=True)
class Settings:
    gain: float
    count: np.int64
    on: np.bool_
    flag: bool
    limits: Pair
    where: Path
    values: np.ndarray
    far: float
    nothing: None = None


def test_jsonable_turns_every_kind_of_value_into_strict_json():
    value = Settings(0.5, np.int64(3), np.bool_(True), False, Pair(-math.inf, np.float64(2.5)), Path("a/b.toml"),
                     np.array([[1.0, math.nan]]), math.inf)
    out = jsonable({"settings": value, 7: (1, 2.0), "class": Settings})
    assert out == {"settings": {"gain": 0.5, "count": 3, "on": True, "flag": False,
                                "limits": {"low": "-inf", "high": 2.5}, "where": "a/b.toml",
                                "values": [[1.0, "nan"]], "far": "inf", "nothing": None},
                   "7": [1, 2.0], "class": repr(Settings)}
    assert [type(v) for v in out["settings"].values()][:4] == [float, int, bool, bool]
    json.dumps(out, allow_nan=False)  # strict JSON: raises on a NaN or an infinity left as a float


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_scenario_parameters_are_strict_json_that_round_trips(name):
    params = scenario_parameters(load_scenario(name))
    text = json.dumps(params, allow_nan=False)
    assert json.loads(text) == params
    assert params["name"] == name and params["obstacles"] and "gains" in params and "safety" in params


def _scenario(trajectory, filter_name: str = "c3bf") -> Scenario:
    return Scenario(name="setup", duration_s=0.4, vehicle=iris(), vehicle_radius_m=0.2, trajectory=trajectory,
                    initial_position_m=np.array([0.0, 0.0, 1.0]), obstacles=(sphere([1.5, 0.1, 1.0], 0.3),),
                    safety=SafetyConfig(filter=filter_name))


def test_with_filter_keeps_the_scenario_when_nothing_changes():
    scenario = load_scenario("sec7_two_spheres")
    assert with_filter(scenario, scenario.safety.filter, scenario.safety.solver) is scenario
    assert with_filter(scenario) is scenario
    other = with_filter(scenario, "none")
    assert other is not scenario and other.safety.filter == "none" and scenario.safety.filter != "none"
    assert with_filter(scenario, solver="osqp").safety.solver == "osqp"


def test_minimum_snap_goal_is_the_sampled_end_to_the_bit():
    trajectory = MinimumSnap([[0.0, 0.0, 1.0], [1.3, 0.7, 1.1], [2.9, -0.4, 1.6]], speed_m_s=1.1)
    end = trajectory.sample(trajectory.duration_s).position
    assert trajectory.goal_m.tobytes() == np.asarray(end, dtype=float).tobytes()
    assert np.allclose(trajectory.goal_m, [2.9, -0.4, 1.6], atol=1e-12)
    with pytest.raises(ValueError):
        trajectory.goal_m[0] = 0.0  # read-only, like the trajectory's other arrays


def test_mission_goal_for_every_kind_of_mission():
    waypoints = WaypointMission([[0.0, 0.0, 1.0], [2.0, 1.0, 1.5]], speed_m_s=1.0)
    assert mission_goal(_scenario(waypoints)).tolist() == [2.0, 1.0, 1.5]
    hover = Hover([0.5, -0.5, 2.0], duration_s=3.0)
    assert not hasattr(hover, "goal_m")  # the generic path: the trajectory's position at its end
    assert mission_goal(_scenario(hover)).tolist() == [0.5, -0.5, 2.0]
    minsnap = MinimumSnap([[0.0, 0.0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5)
    log = simulate(_scenario(minsnap))
    assert log.meta["goal_m"] == minsnap.goal_m.tolist()


class PassThrough:
    """A velocity-level plug-in filter that changes nothing."""

    rotor_level = False

    def __call__(self, t, x, nominal, a_d):
        return nominal, None


UNSET = ("estimate", "reference", "command", "wind")
"""The buffers flight_buffers leaves unset: every loop must write all their rows."""


@pytest.mark.parametrize("how", ["compiled", "python loop (osqp)", "plug-in filter", "no filter"])
@pytest.mark.parametrize("mission", ["minsnap", "waypoints", "hover"])
def test_every_loop_writes_every_row_of_the_unset_buffers(monkeypatch, how, mission):
    """The buffers are poisoned with NaN before the flight; a row a loop forgot would stay NaN."""
    original = inputs.flight_buffers

    def poisoned(n_ticks, n_obstacles, filtered):
        buffers = original(n_ticks, n_obstacles, filtered)
        for name in UNSET:
            getattr(buffers, name)[...] = np.nan
        return buffers

    monkeypatch.setattr(inputs, "flight_buffers", poisoned)
    trajectory = {"minsnap": MinimumSnap([[0.0, 0.0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5),
                  "waypoints": WaypointMission([[0.0, 0.0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5),
                  "hover": Hover([0.0, 0.0, 1.2], duration_s=1.0)}[mission]
    scenario = _scenario(trajectory, "none" if how == "no filter" else "c3bf")
    if how == "python loop (osqp)":
        log = simulate(scenario, solver="osqp")
    elif how == "plug-in filter":
        log = simulate(scenario, safety_filter=PassThrough())
    else:
        log = simulate(scenario)
    assert log.meta["loop"] == ("compiled" if how in ("compiled", "no filter") else "python")
    for name in UNSET:
        assert np.all(np.isfinite(getattr(log, name))), name


def test_a_non_finite_piece_is_refused_with_its_segment_start(monkeypatch):
    """A trajectory the loop samples from its pieces: a NaN coefficient is refused before the flight, naming
    the start of its segment (the table's check names the tick; tests/test_metrics.py)."""
    trajectory = MinimumSnap([[0.0, 0.0, 1.0], [1.5, 0.0, 1.0], [3.0, 0.5, 1.2]], speed_m_s=1.5)
    good = trajectory.pieces()
    coeffs = good.coeffs.copy()
    coeffs[1, 4, 2] = np.inf
    monkeypatch.setattr(trajectory, "pieces", lambda: Pieces(good.breaks, coeffs))
    with pytest.raises(InputError, match=rf"setup: the trajectory gives a non-finite reference at t = "
                                         rf"{good.breaks[1]:.3f} s"):
        simulate(_scenario(trajectory))


@pytest.mark.parametrize("filter_name", ["none", "c3bf", "distance", "c3bf-rotor"])
def test_the_unused_filter_workspace_is_shared_untouched_and_changes_nothing(monkeypatch, filter_name):
    """A flight makes only the workspace of the filter level it flies; the other is the process's shared
    zero-obstacle pair, which no loop writes. The flight is the same, bit for bit, as one given its own
    workspaces for both levels."""
    from quadcbf.safety.workspace import rotor_work, velocity_work

    scenario = _scenario(MinimumSnap([[0.0, 0.0, 1.0], [3.0, 0.0, 1.0]], speed_m_s=1.5), filter_name)
    shared = simulate(scenario)
    unused_velocity, unused_rotor = inputs._UNUSED_FILTER_WORK[0]
    before = [np.array(a, copy=True) for a in (*unused_velocity[:-1], *unused_rotor[:-1])]
    fp, _ = inputs.scenario_filter_params(scenario)
    velocity, rotor = inputs.filter_work(len(scenario.obstacles), fp, scenario.vehicle.arrays())
    assert (velocity is unused_velocity) == (filter_name in ("none", "c3bf-rotor"))
    assert (rotor is unused_rotor) == (filter_name != "c3bf-rotor")
    simulate(scenario)
    after = [*unused_velocity[:-1], *unused_rotor[:-1]]
    assert all(np.array_equal(a, b) for a, b in zip(before, after, strict=True))
    assert not np.any(unused_velocity.u) and not np.any(unused_rotor.f)  # no loop wrote a command into them

    monkeypatch.setattr(inputs, "filter_work", lambda m, fp, veh: (velocity_work(m, fp), rotor_work(m, fp, veh)))
    own = simulate(scenario)
    for name in ("state", "command", "barrier", "active", "flags"):
        assert np.array_equal(getattr(shared, name), getattr(own, name), equal_nan=True), name
