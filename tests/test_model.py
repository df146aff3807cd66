"""A Scenario built in code: the same default gains as a file, and the checks a file gets from the loader."""

from __future__ import annotations

import numpy as np
import pytest

from quadcbf.control.gains import ControllerGains
from quadcbf.scenarios.loader import ScenarioError, parse_scenario
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import crazyflie, iris

TRAJECTORY = MinimumSnap(np.array([[0.0, 0.0, 1.0], [2.0, 1.0, 1.3], [4.0, 0.0, 1.0]]), speed_m_s=1.0)


def built(**kw) -> Scenario:
    base = dict(name="code", duration_s=TRAJECTORY.duration_s + 1.0, vehicle=iris(), vehicle_radius_m=0.2,
                trajectory=TRAJECTORY, initial_position_m=np.array([0.0, 0.0, 1.0]))
    return Scenario(**(base | kw))


def as_file(**tables) -> dict:
    return {"name": "f", "duration": 5.0,
            "trajectory": {"kind": "minsnap", "waypoints": [[0, 0, 1], [4, 0, 1]], "speed": 1.0}, **tables}


def test_default_gains_are_scaled_to_the_vehicle_as_in_a_file():
    """With the raw Iris gains a Crazyflie built in code tilted 96 deg and ended 72 m off."""
    vehicle = crazyflie()
    scenario = built(vehicle=vehicle, vehicle_radius_m=0.1, safety=built().safety)
    assert scenario.gains == ControllerGains.scaled_for(vehicle)
    assert built().gains == ControllerGains()  # the Iris gets exactly the Pegasus gains
    m = flight_metrics(simulate(scenario, "none"))
    assert m["max_tilt_deg"] < 30.0 and m["final_position_error_m"] < 0.01


def test_explicit_gains_are_kept_and_the_loader_is_unchanged():
    mine = ControllerGains(k_position=5.0)
    assert built(vehicle=crazyflie(), gains=mine).gains is mine
    loaded = parse_scenario(as_file(vehicle={"preset": "crazyflie"}, controller={"k_position": 0.1}))
    assert loaded.gains == ControllerGains.scaled_for(crazyflie(), k_position=0.1)


@pytest.mark.parametrize(("kw", "message"), [
    ({"duration_s": -1.0}, r"'code': duration_s must be a positive finite number, not -1.0"),
    ({"duration_s": float("inf")}, r"duration_s must be a positive finite number, not inf"),
    ({"duration_s": float("nan")}, r"duration_s must be a positive finite number"),
    ({"vehicle_radius_m": -0.2}, r"vehicle_radius_m must be a positive finite number, not -0.2"),
    ({"vehicle_radius_m": 0.0}, r"vehicle_radius_m must be a positive finite number"),
    ({"control_hz": 0.0}, r"control_hz must be a positive finite number, not 0.0"),
    ({"physics_hz": -500.0}, r"physics_hz must be a positive finite number"),
    ({"physics_hz": True}, r"physics_hz must be a positive finite number, not True"),
    ({"physics_hz": 700.0, "control_hz": 500.0},
     r"physics_hz \(700\) must be an integer multiple of control_hz \(500\); the ratio is 1.4"),
    ({"physics_hz": 250.0, "control_hz": 500.0}, r"must be an integer multiple of control_hz"),
    ({"initial_position_m": np.array([0.0, np.nan, 1.0])}, r"initial_position_m must be finite"),
    ({"initial_velocity_m_s": [1.0, 2.0]}, r"initial_velocity_m_s must be 3 numbers, got shape \(2,\)"),
    ({"initial_attitude_rpy_deg": [0.0, float("inf"), 0.0]}, r"initial_attitude_rpy_deg must be finite"),
    ({"initial_position_m": "here"}, r"initial_position_m must be 3 numbers, not 'here'"),
])
def test_a_scenario_built_in_code_is_checked(kw, message):
    with pytest.raises(ValueError, match=message):
        built(**kw)


def test_valid_rates_and_vectors_are_accepted_as_float_copies():
    position = [0, 0, 1]
    s = built(physics_hz=1000.0, control_hz=250.0, initial_position_m=position)
    assert s.initial_position_m.dtype == float and s.initial_position_m.tolist() == [0.0, 0.0, 1.0]
    assert s.initial_velocity_m_s.tolist() == [0.0, 0.0, 0.0]


def test_the_loader_reports_its_own_messages_first():
    """A bad file is refused by the loader, naming file and key, before the Scenario's own checks run."""
    with pytest.raises(ScenarioError, match=r"vehicle.radius") as info:
        parse_scenario(as_file(vehicle={"radius": -0.2}))
    assert "scenario 'f'" not in str(info.value)
    with pytest.raises(ScenarioError, match=r"sim.physics_hz: must be an integer multiple"):
        parse_scenario(as_file(sim={"physics_hz": 700.0, "control_hz": 500.0}))
