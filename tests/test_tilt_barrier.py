"""The rotor filter's tilt barrier (safety/tilt.tilt_row_into): its row is the second-order condition
h'' + 2k h' + k^2 h >= 0 on h = cos(tilt) - cos(TILT_LIMIT_DEG), checked against the simulator's own rigid-body
derivative; it is in the rotor QP only with the robust settings; and the study's flights that tipped past 90
deg with c3bf-rotor stay within the limit."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import flat_filter
from quadcbf.campaigns.flights import build_scenario, flight_inputs
from quadcbf.campaigns.library import load_spec
from quadcbf.dynamics.rigid_body import state_derivative
from quadcbf.math3d import rpy_to_rotation
from quadcbf.safety.config import KIND_C3BF_ROTOR
from quadcbf.safety.kernel import rotor_problem
from quadcbf.safety.obstacles import pack, sphere
from quadcbf.safety.tilt import TILT_GAIN_1_S, TILT_LIMIT_DEG, tilt_barrier, tilt_row_into
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.vehicle import iris

VEH = iris().arrays()


def _state(rng, thrusts):
    """A random attitude within 60 deg, random body rates and velocity, rotor speeds making ``thrusts``."""
    x = np.zeros(22)
    x[0:3] = rng.normal(size=3)
    x[3:6] = rng.normal(size=3)
    roll, pitch = rng.uniform(-0.7, 0.7, size=2)
    x[6:15] = np.asarray(rpy_to_rotation(roll, pitch, rng.uniform(-3, 3))).reshape(9)
    x[15:18] = rng.normal(size=3) * 2.0
    x[18:22] = np.sqrt(thrusts / VEH.thrust_coefficient)
    return x


def _flown_condition(x):
    """h'' + 2k h' + k^2 h from the simulator's derivative: h' = R20 w1 - R21 w0, differentiated exactly."""
    dx = state_derivative(x, x[18:22], VEH)
    h, h_dot = tilt_barrier(x)
    h_ddot = dx[12] * x[16] + x[12] * dx[16] - dx[13] * x[15] - x[13] * dx[15]
    k = TILT_GAIN_1_S
    return h_ddot + 2 * k * h_dot + k * k * h


def test_the_row_is_the_second_order_condition_of_the_flown_dynamics():
    """For random states and thrusts, b - G f is the flown condition over one positive factor (the row's norm):
    the row is affine in the thrusts exactly as the rigid body is, with the right sign."""
    rng = np.random.default_rng(11)
    f_max = VEH.thrust_coefficient * VEH.rotor_speed_max_rad_s**2
    for _ in range(20):
        base = _state(rng, rng.uniform(0.5, f_max, size=4))
        ratios = []
        for _ in range(6):
            f = rng.uniform(0.5, f_max, size=4)
            x = base.copy()
            x[18:22] = np.sqrt(f / VEH.thrust_coefficient)
            G, b = np.zeros((1, 4)), np.zeros(1)
            tilt_row_into(x, VEH, G, b, 0)
            assert np.linalg.norm(G[0]) == pytest.approx(1.0)
            ratios.append(_flown_condition(x) / (b[0] - G[0] @ f))
        assert min(ratios) > 0
        assert np.ptp(ratios) < 1e-8 * np.mean(ratios)


def test_hover_leaves_the_row_slack_and_the_limit_makes_it_bind():
    """Level hover satisfies the row with room (h = 1 - cos(limit), no rates); past the limit and tipping
    further the hover thrusts violate it."""
    hover = np.full(4, VEH.mass_kg * 9.81 / 4)
    x = np.zeros(22)
    x[6:15] = np.eye(3).reshape(9)
    x[18:22] = np.sqrt(hover / VEH.thrust_coefficient)
    G, b = np.zeros((1, 4)), np.zeros(1)
    tilt_row_into(x, VEH, G, b, 0)
    assert G[0] @ hover < b[0]
    assert _flown_condition(x) > 0
    tipped = x.copy()
    tipped[6:15] = np.asarray(rpy_to_rotation(np.radians(TILT_LIMIT_DEG + 5), 0.0, 0.0)).reshape(9)
    tipped[15] = 2.0  # rolling further over
    tilt_row_into(tipped, VEH, G, b, 0)
    assert G[0] @ hover > b[0]


def test_the_tilt_row_joins_the_rotor_qp_only_with_the_robust_settings():
    """robust = "off" (normalized_cone False) keeps the seed's rotor QP: one row per obstacle."""
    fp = flat_filter(KIND_C3BF_ROTOR, 1.0, 0.3)
    obstacles = pack([sphere([3.0, 0.0, 1.0], 0.5)])
    x = np.zeros(22)
    x[2] = 1.0
    x[6:15] = np.eye(3).reshape(9)
    known = np.ones(1, dtype=np.bool_)
    assert rotor_problem(x, 0.0, obstacles, known, fp, VEH)[0].shape == (1, 4)
    G, b = rotor_problem(x, 0.0, obstacles, known, fp._replace(normalized_cone=True), VEH)[:2]
    assert G.shape == (2, 4)
    row, rhs = np.zeros((1, 4)), np.zeros(1)
    tilt_row_into(x, VEH, row, rhs, 0)
    assert np.array_equal(G[1], row[0]) and b[1] == rhs[0]


@pytest.mark.parametrize("flight, tilt_before", [(227, 93.5), (812, 96.4)])
def test_rotor_filter_flights_that_tipped_over_stay_within_the_limit(flight, tilt_before):
    """Perfect-world c3bf-rotor flights of the study (robust = "auto") that tipped past 90 deg before the tilt
    row: within the limit (half a degree for the 2 ms ticks), and clear of every obstacle and the ground."""
    spec = load_spec("imperfect_world_robust")
    inputs = flight_inputs(spec, spec.flight(flight))
    assert inputs.data["safety"]["filter"] == "c3bf-rotor"
    m = flight_metrics(simulate(build_scenario(spec, inputs)))
    assert m["max_tilt_deg"] < TILT_LIMIT_DEG + 0.5 < tilt_before
    assert not m["collision"] and m["min_clearance_m"] > 0.05
