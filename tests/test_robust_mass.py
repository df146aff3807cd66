"""A vehicle heavier than modelled with robust = "auto": flights of the shipped imperfect_world_robust study that
ended pinned on the ground under a lying cylinder, 6-10 m short of the goal, now reach it clear of every obstacle
and the ground (the thrust-gain interval between model and plant, simulation/robust_bounds.py, and the lying
cylinder deciding the tie-break when pinned under it, safety/kernel.pinned_under); the nominal filter's
tie-break is unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from quadcbf.campaigns.flights import build_scenario, flight_inputs
from quadcbf.campaigns.library import load_spec
from quadcbf.dynamics.state import initial_state
from quadcbf.safety.kernel import tie_break_nominal
from quadcbf.safety.obstacles import cylinder, pack
from quadcbf.safety.qp import solve_projection_qp
from quadcbf.safety.rows import velocity_rows
from quadcbf.simulation.inputs import scenario_filter_params
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate

GOAL_TOLERANCE_M = 0.3  # docs/campaigns.md: the goal criterion


@pytest.mark.parametrize("flight, mass, short_before_m", [(234, 1.1, 5.88), (237, 1.25, 8.10), (1452, 1.25, 10.11)])
def test_heavier_vehicles_that_ended_pinned_on_the_ground_reach_the_goal(flight, mass, short_before_m):
    spec = load_spec("imperfect_world_robust")
    inputs = flight_inputs(spec, spec.flight(flight))
    assert inputs.data["safety"]["filter"] == "c3bf" and inputs.data["plant"]["mass_scale"] == mass
    m = flight_metrics(simulate(build_scenario(spec, inputs)))
    assert not m["collision"] and m["min_clearance_m"] > 0.1 and m["min_ground_clearance_m"] > 0.0
    assert m["final_goal_distance_m"] < GOAL_TOLERANCE_M < short_before_m


def pinned_case(robust: bool):
    """The state of mass_10 field 21 at t = 10 s (measured): on the ground row beside a standing cylinder (gap
    0.02 m), under a lying cylinder across the way, the nominal pressing on towards the goal beyond."""
    spec = load_spec("imperfect_world_robust")
    sc = build_scenario(spec, flight_inputs(spec, spec.flight(954)))
    fp, _ = scenario_filter_params(sc)
    if not robust:
        fp = fp._replace(normalized_cone=False, gain_error=0.0)
    obstacles = pack([cylinder([2.925, 0.804, 1.22], 0.4866, 2.0),
                      cylinder([4.877, 1.507, 1.253], 0.5839, 2.0, axis=[-0.183, 0.983, 0.0])])
    x = initial_state(np.array([3.04, 0.024, 0.30]), np.array([0.076, 0.016, 0.0]))
    w_nom = np.array([4.561, 1.842, 1.07])
    kv_over_m = sc.gains.k_velocity / sc.vehicle.mass_kg
    G, b, _, _ = velocity_rows(x, 10.0, np.zeros(3), obstacles, fp, kv_over_m)
    lo, hi = np.full(3, -fp.v_max_m_s), np.full(3, fp.v_max_m_s)
    u, _, _ = solve_projection_qp(w_nom, G, b, lo, hi, fp.slack_weight)
    biased, tie = tie_break_nominal(x, 10.0, w_nom, G, u, b, obstacles, fp)
    assert tie
    return solve_projection_qp(biased, G, b, lo, hi, fp.slack_weight)[0]


def test_pinned_under_a_lying_cylinder_the_robust_filter_goes_along_it_to_its_nearer_end():
    """The vehicle is 1.1 m from the lying cylinder's middle along its axis, towards -y: the robust
    filter's command runs along the axis that way; the nominal filter's keeps the standing cylinder's bias and
    barely moves (measured: the vehicle crept at 0.1-0.3 m/s, 4.2 m short at the end)."""
    axis_to_end = -np.array([-0.183, 0.983, 0.0]) / np.linalg.norm([-0.183, 0.983, 0.0])
    assert pinned_case(robust=True) @ axis_to_end > 0.5
    assert abs(pinned_case(robust=False) @ axis_to_end) < 0.2
