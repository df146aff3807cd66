"""The robust filter against its derivations (safety/robust.py): a worst-case disturbance chosen by an
optimiser at every tick, estimate errors in the worst direction, a command delay, the thrust-gain interval,
the normalised cone, the ground plane, and a hovering vehicle far from obstacles left alone."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import minimize

from helpers import flat_filter
from quadcbf.dynamics.state import initial_state
from quadcbf.plant import PlantConfig
from quadcbf.safety.barriers import SMOOTHING_EPS_M_S, collision_cone, cone_condition
from quadcbf.safety.config import KIND_C3BF, SafetyConfig
from quadcbf.safety.kernel import velocity_filter
from quadcbf.safety.observer import observer_state
from quadcbf.safety.obstacles import pack, sphere
from quadcbf.safety.robust import gain_bounds
from quadcbf.safety.rows import row_count, velocity_rows
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.inputs import scenario_filter_params
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.hover import Hover
from quadcbf.vehicle import GRAVITY_M_S2, iris

KV_OVER_M = 8.5 / 1.5
CENTER = np.array([3.0, 0.0, 1.0])
RADIUS = 0.5
EXTRA = 0.3  # vehicle radius + margin
R_SAFE = RADIUS + EXTRA
OBSTACLES = pack([sphere(CENTER, RADIUS)])


def robust(D: float = 0.0, E_v: float = 0.0, inflation: float = 0.0, latency: float = 0.0, gain: float = 0.0,
           center: float = 1.0):
    return flat_filter(KIND_C3BF, 1.0, EXTRA)._replace(
        disturbance_accel_m_s2=D, disturbance_vertical_m_s2=D, velocity_error_m_s=E_v, inflation_m=inflation,
        latency_s=latency, accel_bound_m_s2=30.0, gain_error=gain, gain_center=center, estimate_bounds=np.zeros(2),
        normalized_cone=D > 0 or E_v > 0 or inflation > 0 or latency > 0 or gain > 0, observer=observer_state())


def fly_model(fp, disturbance, *, estimate_offset=None, delay_ticks: int = 0, beta: float = 1.0,
              dt: float = 1e-3, seconds: float = 6.0, speed: float = 1.5, obstacle_velocity=(0.0, 0.0, 0.0)) -> float:
    """The velocity-level model v' = beta (k_v/m)(u - v) + (beta - 1) g e3 + d (a_d = 0) flown with the filter at
    1 kHz towards a goal behind the sphere; ``disturbance(p, v)`` picks d, ``estimate_offset(p)`` what the
    filter is told the position is off by, ``delay_ticks`` delays the command. Returns the smallest true
    separation minus the safe radius."""
    p, v = np.array([0.0, 0.05, 1.0]), np.zeros(3)
    goal = np.array([6.0, 0.0, 1.0])
    m = 1
    h_out, active, flags = np.zeros(m), np.zeros(m, dtype=np.bool_), np.zeros(4)
    known = np.ones(m, dtype=np.bool_)
    queue = [np.zeros(3)] * delay_ticks
    worst = np.inf
    obstacles = pack([sphere(CENTER, RADIUS, obstacle_velocity)])
    for k in range(int(seconds / dt)):
        seen = p + (estimate_offset(p) if estimate_offset else 0.0)
        x = initial_state(seen, v)
        w = 0.8 * (goal - seen)
        w *= min(1.0, speed / np.linalg.norm(w))
        u, _ = velocity_filter(x, k * dt, w, np.zeros(3), obstacles, known, fp, KV_OVER_M, h_out, active, flags)
        queue.append(u)
        u = queue.pop(0)
        d = disturbance(p, v)
        a = beta * KV_OVER_M * (u - v) + d
        a[2] += (beta - 1.0) * GRAVITY_M_S2
        p, v = p + dt * v + 0.5 * dt * dt * a, v + dt * a
        worst = min(worst, np.linalg.norm(p - CENTER - k * dt * np.asarray(obstacle_velocity)) - R_SAFE)
    return worst


def adversary(D: float):
    """At every tick, the |d| <= D that brings the vehicle closest to the sphere over the next 0.05 s (an
    optimiser over the ball, SLSQP), given the current state."""
    horizon = 0.05

    def pick(p, v):
        def distance(d):
            q = p + horizon * v + 0.5 * horizon**2 * d
            return np.linalg.norm(q - CENTER)
        start = D * (CENTER - p) / np.linalg.norm(CENTER - p)
        result = minimize(distance, start, method="SLSQP",
                          constraints=[{"type": "ineq", "fun": lambda d: D * D - d @ d}])
        d = result.x
        return d * min(1.0, D / max(np.linalg.norm(d), 1e-12))
    return pick


def test_a_worst_case_disturbance_does_not_break_the_robust_rows():
    D = 3.0
    nominal = fly_model(robust(), adversary(D), seconds=3.0)
    tightened = fly_model(robust(D=D), adversary(D), seconds=3.0)
    assert nominal < -0.05  # the adversary pushes the nominal filter's vehicle into the safe radius
    assert tightened > -1e-3  # the robust rows hold it out (1 kHz sampling of a continuous-time guarantee)


def test_the_inflated_radius_covers_the_position_error():
    """The filter is told the vehicle is E_p farther from the sphere than it is (the worst direction)."""
    E_p = 0.15

    def farther(p):
        return -E_p * (CENTER - p) / np.linalg.norm(CENTER - p)
    calm = lambda p, v: np.zeros(3)  # noqa: E731
    assert fly_model(robust(), calm, estimate_offset=farther) < -0.05  # measured -0.089: it believed it was clear
    assert fly_model(robust(inflation=E_p), calm, estimate_offset=farther) > -1e-3


def test_the_latency_bound_covers_the_delayed_command():
    """A sphere coming head-on at 3 m/s and a 50 ms delay between the filter's command and the vehicle:
    without the bound the vehicle enters the safe radius, with |v_rel| tau + a_max tau^2 / 2 added to it the
    true vehicle stays out (and without the delay the nominal filter keeps out too)."""
    tau, dt = 0.05, 1e-3
    calm = lambda p, v: np.zeros(3)  # noqa: E731
    late = round(tau / dt)
    oncoming = (-3.0, 0.0, 0.0)
    assert fly_model(robust(), calm, obstacle_velocity=oncoming, seconds=3.0) > 0.0
    assert fly_model(robust(), calm, delay_ticks=late, obstacle_velocity=oncoming, seconds=3.0) < 0.0
    assert fly_model(robust(latency=tau), calm, delay_ticks=late, obstacle_velocity=oncoming, seconds=3.0) > 0.1
    # the bound itself: the relative displacement over tau at constant |a| <= a_max never exceeds it
    rng = np.random.default_rng(5)
    for _ in range(200):
        v, a = rng.normal(size=3) * 3.0, rng.normal(size=3)
        a *= 30.0 * rng.uniform() / np.linalg.norm(a)
        assert np.linalg.norm(v * tau + 0.5 * a * tau * tau) <= np.linalg.norm(v) * tau + 0.5 * 30.0 * tau**2


@pytest.mark.parametrize("beta", [0.8, 1.0, 1.2])
def test_the_gain_interval_holds_for_every_thrust_gain_in_it(beta):
    """Rows at both ends of [1 - delta, 1 + delta] keep the vehicle out whatever the true gain inside it (the
    condition is affine in beta), including a vehicle 25 % heavier than modelled (beta = 0.8)."""
    calm = lambda p, v: np.zeros(3)  # noqa: E731
    assert fly_model(robust(gain=0.2), calm, beta=beta) > -1e-3


@pytest.mark.parametrize("beta", [0.8, 0.9, 1.0])
def test_the_interval_between_model_and_plant_holds_for_every_gain_in_it(beta):
    """The rows at 0.8 and 1.0 (what "auto" builds for a vehicle 25 % heavier) hold for every gain between."""
    calm = lambda p, v: np.zeros(3)  # noqa: E731
    assert fly_model(robust(gain=0.1, center=0.9), calm, beta=beta) > -1e-3


@pytest.mark.parametrize("mass, thrust, ends", [(1.25, 1.0, (0.8, 1.0)), (1.0, 1.1, (1.0, 1.1)),
                                                 (0.8, 1.0, (1.0, 1.25)), (1.0, 1.0, (1.0, 1.0))])
def test_auto_takes_the_gain_interval_between_the_model_and_the_declared_plant(mass, thrust, ends):
    """beta = thrust_scale / mass_scale; the rows' ends are min(1, beta) and max(1, beta) (robust_bounds.py)."""
    at = np.array([0.0, 0.0, 1.0])
    sc = Scenario(name="gain", duration_s=1.0, vehicle=iris(), vehicle_radius_m=0.2, trajectory=Hover(at, 1.0),
                  initial_position_m=at, plant=PlantConfig(mass_scale=mass, thrust_scale=thrust),
                  safety=SafetyConfig(filter="c3bf", robust="auto"))
    fp, _ = scenario_filter_params(sc)
    np.testing.assert_allclose(gain_bounds(fp), ends, rtol=0, atol=1e-15)
    assert row_count(0, fp)[1] == (1 if ends[0] == ends[1] else 2)  # a second block only for a true interval


def test_a_hovering_vehicle_far_from_obstacles_is_left_alone():
    """At rest the robust distance row binds only within |p| = D'/k^2 + sqrt(D'^2/k^4 + r^2) of the centre
    (D' = D + k E_v): just outside the command u = 0 is free, just inside it is refused."""
    D, E_v = 3.0, 0.1
    fp = robust(D=D, E_v=E_v)
    k = fp.robust_kappa
    D_eff = D + k * E_v
    reach = D_eff / k**2 + np.sqrt(D_eff**2 / k**4 + R_SAFE**2)
    for distance, free in ((reach + 1e-3, True), (reach - 1e-3, False)):
        x = initial_state(CENTER - [distance, 0.0, 0.0])
        G, b, _, _ = velocity_rows(x, 0.0, np.zeros(3), OBSTACLES, fp, KV_OVER_M)
        assert bool(np.all(G @ np.zeros(3) <= b + 1e-12)) is free, distance
    assert reach - R_SAFE < 0.45  # a few decimetres beyond the safe radius, not metres


def test_the_normalised_cone_has_the_same_zero_set_and_its_own_gradient():
    rng = np.random.default_rng(11)
    eps = SMOOTHING_EPS_M_S
    for _ in range(200):
        p = rng.normal(size=3) * 2.0
        if np.linalg.norm(p) < R_SAFE + 0.05:
            continue
        v = rng.normal(size=3)
        h, _, _ = collision_cone(p, v, R_SAFE, eps)
        _, g_norm, c0 = cone_condition(p, v, R_SAFE, 1.0, eps, True)
        _, _, c0_plain = cone_condition(p, v, R_SAFE, 1.0, eps, False)
        assert c0 == c0_plain
        vn = np.sqrt(v @ v + eps * eps)

        def normalised(w, p=p):
            return collision_cone(p, w, R_SAFE, eps)[0] / np.sqrt(w @ w + eps * eps)
        fd = np.array([(normalised(v + 1e-6 * e) - normalised(v - 1e-6 * e)) / 2e-6 for e in np.eye(3)])
        np.testing.assert_allclose(g_norm / vn, fd, rtol=1e-5, atol=1e-7)  # g~ = d(h / |v|_eps)/dv times |v|_eps
        assert np.sign(normalised(v)) == np.sign(h) or abs(h) < 1e-12  # the same cone
        if p @ v < 0:  # braking an approach never lowers the normalised barrier
            assert normalised(0.5 * v) >= normalised(v) - 1e-12


def test_a_heavier_vehicle_hovering_low_is_held_off_the_ground():
    """25 % heavier than modelled, hovering 0.5 m up (a 0.2 m vehicle): it sags by dm g / k_x = 0.37 m, into
    the ground without a filter; the c3bf's ground row brakes it above the plane."""
    at = np.array([0.0, 0.0, 0.5])
    sc = Scenario(name="low", duration_s=6.0, vehicle=iris(), vehicle_radius_m=0.2, trajectory=Hover(at, 6.0),
                  initial_position_m=at, plant=PlantConfig(mass_scale=1.25), safety=SafetyConfig(filter="none"))
    assert flight_metrics(simulate(sc))["collision_with"] == ["ground"]
    for name in ("c3bf", "distance"):
        m = flight_metrics(simulate(replace(sc, safety=SafetyConfig(filter=name))))
        assert not m["collision"] and m["min_ground_clearance_m"] > 0.0, name
