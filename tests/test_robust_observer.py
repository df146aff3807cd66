"""The cone rows' disturbance observer (safety/observer.py) against its derivation: d_hat follows a steady d as
d (1 - e^{-L t}), stays in the declared set, is off (and untouched) without robust settings; the rows' cap on a
command towards an obstacle at rest, with and without the estimate; and windy flights past an obstacle with
robust = "auto" that stalled before it and now reach their goal clear of every obstacle and the ground."""

from __future__ import annotations

import numpy as np
import pytest

from helpers import flat_filter
from quadcbf.campaigns.flights import build_scenario, flight_inputs
from quadcbf.campaigns.library import load_spec
from quadcbf.dynamics.state import initial_state
from quadcbf.safety.barriers import SMOOTHING_EPS_M_S
from quadcbf.safety.config import KIND_C3BF
from quadcbf.safety.kernel import velocity_filter
from quadcbf.safety.observer import D_HAT, OBSERVER_GAIN_1_S, disturbance_estimate, observer_state
from quadcbf.safety.obstacles import pack, sphere
from quadcbf.safety.rows import velocity_rows
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate

KV_OVER_M = 8.5 / 1.5
CENTER = np.array([0.0, 0.0, 1.0])
RADIUS, EXTRA = 0.5, 0.3
OBSTACLES = pack([sphere(CENTER, RADIUS)])
GOAL_TOLERANCE_M = 0.3  # docs/campaigns.md: the goal criterion


def windy(D: float = 4.0, normalized: bool = True):
    """A robust c3bf's settings with a disturbance bound D (horizontal, D / 2 vertical) and a fresh observer."""
    return flat_filter(KIND_C3BF, 1.0, EXTRA)._replace(
        disturbance_accel_m_s2=D, disturbance_vertical_m_s2=0.5 * D, estimate_bounds=np.zeros(2),
        normalized_cone=normalized, observer=observer_state())


def fly(fp, d, start, goal, seconds, dt=2e-3, obstacles=OBSTACLES, blind=False):
    """The velocity-level model v' = (k_v/m)(u - v) + d (a_d = 0) flown with the filter towards ``goal``, the
    nominal a capped proportional pull plus -(m / k_v) d (what the integral action settles to in a steady wind);
    ``blind`` restarts the observer before every call, so d_hat = 0: the rows as they were without it. Returns
    (positions, d_hat per tick)."""
    p, v = np.asarray(start, dtype=float), np.zeros(3)
    m = obstacles.shape[0]
    h, active, flags, known = np.zeros(m), np.zeros(m, dtype=np.bool_), np.zeros(4), np.ones(m, dtype=np.bool_)
    path, estimates = [], []
    for k in range(int(seconds / dt)):
        w = 0.8 * (goal - p)
        w *= min(1.0, 1.5 / max(np.linalg.norm(w), 1e-12))
        w -= d / KV_OVER_M
        if blind:
            fp.observer[:] = 0.0
        u, _ = velocity_filter(initial_state(p, v), k * dt, w, np.zeros(3), obstacles, known, fp, KV_OVER_M, h,
                               active, flags)
        estimates.append(disturbance_estimate(fp))
        a = KV_OVER_M * (u - v) + d
        p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
        path.append(p.copy())
    return np.array(path), np.array(estimates)


def test_the_estimate_follows_a_steady_disturbance_at_the_observer_bandwidth():
    """d_hat' = L (d - d_hat) from d_hat = 0: d_hat(t) = d (1 - e^{-L t}), far from any obstacle."""
    d = np.array([2.0, -1.0, 0.5])
    dt = 2e-3
    _, est = fly(windy(), d, start=[-20.0, 0.0, 1.0], goal=np.array([-20.0, 3.0, 1.0]), seconds=3.0, dt=dt)
    for t in (0.25, 0.5, 1.0, 2.0):
        expected = d * (1.0 - np.exp(-OBSERVER_GAIN_1_S * t))
        np.testing.assert_allclose(est[round(t / dt)], expected, atol=0.01 * np.linalg.norm(d))
    np.testing.assert_allclose(est[-1], d, atol=0.01)


def test_the_estimate_stays_within_the_declared_set():
    """A disturbance beyond the bound is estimated at the bound (|d_hat_h| <= D_h, |d_hat_z| <= D_v)."""
    D = 1.0
    d = np.array([3.0, 4.0, -2.0])
    _, est = fly(windy(D), d, start=[-20.0, 0.0, 1.0], goal=np.array([-20.0, 0.0, 1.0]), seconds=4.0)
    assert np.max(np.hypot(est[:, 0], est[:, 1])) <= D + 1e-12
    assert np.max(np.abs(est[:, 2])) <= 0.5 * D + 1e-12
    np.testing.assert_allclose(est[-1], [0.6, 0.8, -0.5], atol=1e-3)  # the direction kept, the length clamped


@pytest.mark.parametrize("normalized, D", [(False, 4.0), (True, 0.0)])
def test_without_robust_settings_or_a_disturbance_bound_the_observer_is_off(normalized, D):
    fp = windy(D, normalized)
    _, est = fly(fp, np.array([2.0, 0.0, 0.0]), start=[-3.0, 0.0, 1.0], goal=np.array([3.0, 0.0, 1.0]),
                 seconds=1.0)
    assert not np.any(est) and not np.any(fp.observer)  # nothing estimated, nothing stored: the rows as before


def test_the_cone_row_caps_a_command_towards_an_obstacle_at_rest_by_the_derived_amount():
    """At rest at distance |p| the normalised cone admits an acceleration towards the obstacle of kappa eps s / |p|
    (s = sqrt(|p|^2 - r^2)): under the model, a command of (m / k_v) times that. With d_hat the model's v' gains
    d_hat, so the cap on the command moves by -(m / k_v) d_hat . p_hat: a wind pushing the vehicle away from the
    obstacle (d_hat . p_hat < 0) raises it by what the wind takes back, which the row without the estimate (cap
    0.085 m/s against 0.53 m/s of drift for 3 m/s^2) never gave."""
    fp = windy(4.0)
    dist = 3.0
    r = RADIUS + EXTRA
    x = initial_state(CENTER - [dist, 0.0, 0.0])
    s = np.sqrt(dist**2 - r**2)
    cap = fp.kappa * SMOOTHING_EPS_M_S * s / dist / KV_OVER_M
    for d_along in (0.0, -3.0, 1.5):  # the estimate's component towards the obstacle (+x)
        fp.observer[D_HAT:D_HAT + 3] = [d_along, 0.0, 0.0]
        fp.observer[10] = 1.0
        G, b, _, _ = velocity_rows(x, 0.0, np.zeros(3), OBSTACLES, fp, KV_OVER_M)
        cone = G[0]  # block 0, obstacle 0: the cone row (rows.row_count)
        np.testing.assert_allclose(cone, [1.0, 0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(b[0], cap - d_along / KV_OVER_M, rtol=1e-9)
        # the robust distance row (block 1) does not use the estimate: it pays for the whole set
        fp2 = windy(4.0)
        rows = velocity_rows(x, 0.0, np.zeros(3), OBSTACLES, fp2, KV_OVER_M)
        assert G.shape[0] == 2 and b[1] == rows[1][1] and np.array_equal(G[1], rows[0][1])


def test_a_vehicle_upwind_of_its_goal_passes_the_obstacle_in_a_steady_wind():
    """The stall of the imperfect_world_robust study, on the model: a steady 3 m/s^2 push away from the goal,
    a sphere between. The cone rows with the estimate let the vehicle work upwind past the sphere; the robust
    rows keep the true distance out of the safe radius."""
    start, goal = CENTER - np.array([4.0, 0.05, 0.0]), CENTER + np.array([3.0, 0.0, 0.0])
    wind = np.array([-3.0, 0.0, 0.0])
    path, _ = fly(windy(4.0), wind, start, goal, seconds=15.0)
    clearance = np.linalg.norm(path - CENTER, axis=1) - (RADIUS + EXTRA)
    assert clearance.min() > 0.1
    assert np.linalg.norm(path[-1] - goal) < GOAL_TOLERANCE_M
    blind, _ = fly(windy(4.0), wind, start, goal, seconds=15.0, blind=True)
    assert blind[-1, 0] < start[0] - 5.0  # without the estimate: blown downwind, away from the goal (measured 8 m)


@pytest.mark.parametrize("flight", [48, 183, 408])
def test_windy_campaign_flights_that_stalled_reach_the_goal_clear(flight):
    """Flights of the shipped imperfect_world_robust study (c3bf, robust = "auto", k_integral = 4, wind 3 m/s with
    moderate gusts) that ended 11.2, 2.2 and 8.5 m from the goal, drifting downwind with the filter active on 99 %
    of the ticks: with the estimate they end within the goal tolerance, clear of the obstacles and the ground."""
    spec = load_spec("imperfect_world_robust")
    inputs = flight_inputs(spec, spec.flight(flight))
    assert inputs.data["safety"]["filter"] == "c3bf" and inputs.data["wind"]["mean"][0] == 3.0
    m = flight_metrics(simulate(build_scenario(spec, inputs)))
    assert not m["collision"] and m["min_clearance_m"] > 0.1 and m["min_ground_clearance_m"] > 0.1
    assert m["final_goal_distance_m"] < GOAL_TOLERANCE_M
    assert m["max_tilt_deg"] < 60.0
