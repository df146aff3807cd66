"""The robust filters' tilt box (safety/tilt.tilt_box): the horizontal command stays within delta of the
velocity, so the model's horizontal acceleration asks for at most TILT_LIMIT_DEG of tilt; flights of the shipped
imperfect_world_robust study that tilted to 65-74 deg stay below 60 deg and still reach the goal clear; the
nominal filter's box is the speed box alone."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import flat_filter
from quadcbf.campaigns.flights import build_scenario, flight_inputs
from quadcbf.campaigns.library import load_spec
from quadcbf.dynamics.state import initial_state
from quadcbf.safety.config import KIND_C3BF
from quadcbf.safety.kernel import velocity_problem
from quadcbf.safety.obstacles import pack, sphere
from quadcbf.safety.tilt import TILT_LIMIT_DEG, tilt_box
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.vehicle import GRAVITY_M_S2

KV_OVER_M = 8.5 / 1.5
A_MAX = GRAVITY_M_S2 * np.tan(np.radians(TILT_LIMIT_DEG))


@pytest.mark.parametrize("a_d", [np.zeros(3), np.array([3.0, -2.0, 1.0]), np.array([40.0, 0.0, 0.0])])
def test_every_command_in_the_box_asks_for_at_most_the_tilt_limit(a_d):
    """At every corner of the box the command's own horizontal acceleration (k_v/m)|u_h - v_h| is within the
    budget g tan(limit) - |a_d,h| (at least a quarter of g tan(limit)), so with the reference's it asks for at
    most the limit's tilt; the vertical and the speed box are kept."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        v = rng.normal(size=3) * 3.0
        lo, hi = np.full(3, -10.0), np.full(3, 10.0)
        tilt_box(v, a_d, KV_OVER_M, lo, hi)
        assert lo[2] == -10.0 and hi[2] == 10.0  # the vertical is left alone
        a_ref = np.hypot(a_d[0], a_d[1])
        budget = max(A_MAX - a_ref, 0.25 * A_MAX)
        for ux in (lo[0], hi[0]):
            for uy in (lo[1], hi[1]):
                command = KV_OVER_M * np.hypot(ux - v[0], uy - v[1])
                assert command <= budget + 1e-9
        assert np.all(lo <= hi) and np.all(lo >= -10.0) and np.all(hi <= 10.0)
    if a_ref < 0.75 * A_MAX:  # a slow reference leaves the full budget: the corners reach it
        v = np.zeros(3)
        lo, hi = np.full(3, -10.0), np.full(3, 10.0)
        tilt_box(v, a_d, KV_OVER_M, lo, hi)
        assert KV_OVER_M * np.hypot(hi[0], hi[1]) + a_ref == pytest.approx(A_MAX)


def test_the_nominal_filter_keeps_the_speed_box():
    fp = flat_filter(KIND_C3BF, 1.0, 0.3)
    obstacles = pack([sphere([3.0, 0.0, 1.0], 0.5)])
    x = initial_state(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]))
    lo, hi = velocity_problem(x, 0.0, np.zeros(3), obstacles, np.ones(1, dtype=np.bool_), fp, KV_OVER_M)[4:]
    assert np.all(lo == -fp.v_max_m_s) and np.all(hi == fp.v_max_m_s)
    robust_lo, robust_hi = velocity_problem(x, 0.0, np.zeros(3), obstacles, np.ones(1, dtype=np.bool_),
                                            fp._replace(normalized_cone=True), KV_OVER_M)[4:]
    assert robust_hi[0] - robust_lo[0] < 2 * fp.v_max_m_s


@pytest.mark.parametrize("flight, tilt_before", [(720, 65.3), (825, 72.3), (843, 74.0)])
def test_flights_that_tilted_past_60_deg_stay_below_it(flight, tilt_before):
    """Nominal, 0.02 s motor lag and 20 ms latency flights of the study (c3bf, robust = "auto")."""
    spec = load_spec("imperfect_world_robust")
    inputs = flight_inputs(spec, spec.flight(flight))
    assert inputs.data["safety"]["filter"] == "c3bf"
    m = flight_metrics(simulate(build_scenario(spec, inputs)))
    assert m["max_tilt_deg"] < 60.0 < tilt_before
    assert not m["collision"] and m["min_clearance_m"] > 0.05 and m["final_goal_distance_m"] < 0.3


def test_the_seed_filter_banks_to_60_deg_where_the_robust_one_stays_below_45():
    """sec7_three_cylinders_minsnap on the flight's clock: the seed's c3bf (robust = "off", the paper's setting,
    unchanged) tilts to 60 deg; with robust = "auto" the tilt box keeps it below the 45 deg target, clear."""
    from quadcbf.scenarios.overrides import load_with_overrides

    seed = flight_metrics(simulate(load_with_overrides("sec7_three_cylinders_minsnap"), "c3bf"))
    robust = flight_metrics(simulate(load_with_overrides("sec7_three_cylinders_minsnap", {"safety.robust": "auto"}),
                                     "c3bf"))
    assert seed["max_tilt_deg"] > 55.0
    assert robust["max_tilt_deg"] < 45.0
    assert not robust["collision"] and robust["final_position_error_m"] < 0.05
