"""Geometric SE(3) controller: flatness feed-forward, large-error recovery, aggressive tracking.

Closed-loop numbers are measured on the full Iris (RK4, 500 Hz unless stated) and each bound
is set with its measured value and the reason for the margin next to it.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadcbf.control.flatness import desired_attitude
from quadcbf.control.gains import ControllerGains
from quadcbf.control.geometric import desired_force, nominal_velocity, reference_table
from quadcbf.dynamics.state import initial_state
from quadcbf.math3d import rotation_to_rpy, tilt_angle, vee
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.runner import simulate
from quadcbf.trajectories.hover import Hover
from quadcbf.trajectories.minsnap import MinimumSnap, peak_speed_m_s
from quadcbf.vehicle import GRAVITY_M_S2, iris

E3 = np.array([0.0, 0.0, 1.0])

# ---------------------------------------------------------------------------------------------------
# Flatness feed-forward against finite differences
# ---------------------------------------------------------------------------------------------------

MASS = 1.5
AMP = np.array([2.0, 1.5, 0.8])
FREQ = np.array([1.3, 0.9, 1.7])
PHASE = np.array([0.2, 1.0, -0.5])


def force_and_derivatives(t: float):
    """F = m (a + g e3) along p(t) = AMP sin(FREQ t + PHASE), with F' = m j and F'' = m s."""
    d = [AMP * FREQ**k * np.sin(FREQ * t + PHASE + k * np.pi / 2) for k in range(5)]
    return MASS * (d[2] + GRAVITY_M_S2 * E3), MASS * d[3], MASS * d[4]


def yaw_and_derivatives(t: float):
    return 0.5 + 0.8 * np.sin(1.1 * t), 0.88 * np.cos(1.1 * t), -0.968 * np.sin(1.1 * t)


def attitude_at(t: float):
    F, F1, F2 = force_and_derivatives(t)
    return desired_attitude(F, F1, F2, *yaw_and_derivatives(t), np.eye(3))


def test_flatness_rates_match_finite_differences():
    """Omega_d = vee(R_d^T R_d') and Omega_d' = d/dt Omega_d, checked by central differences.

    h = 1e-4 s: truncation ~ h^2 |R'''| / 6 ~ 1e-8 relative, rounding ~ 1e-16 / h = 1e-12.
    Measured max relative errors over 61 times in [0, 6] s: 1.0e-8 (Omega_d), 2.0e-8 (Omega_d').
    Bound 1e-6: 50x margin, yet a dropped term (e.g. the yaw-rate part, or the second-derivative
    cross terms of b2d) shows up at the 1e-2..1 level. Tilt reaches 25 deg, |Omega_d| 1.0 rad/s.
    """
    h = 1e-4
    worst_rate = worst_acc = 0.0
    max_tilt = 0.0
    for t in np.linspace(0.0, 6.0, 61):
        Rd, omega_d, omega_d_dot = attitude_at(t)
        Rp, omega_p, _ = attitude_at(t + h)
        Rm, omega_m, _ = attitude_at(t - h)
        np.testing.assert_allclose(Rd.T @ Rd, np.eye(3), atol=1e-14)
        assert np.linalg.det(Rd) > 0.0
        F = force_and_derivatives(t)[0]
        np.testing.assert_allclose(Rd[:, 2], F / np.linalg.norm(F), atol=1e-15)  # b3d along F
        S = Rd.T @ (Rp - Rm) / (2.0 * h)
        worst_rate = max(worst_rate, np.linalg.norm(vee(S) - omega_d) / np.linalg.norm(omega_d))
        fd_acc = (omega_p - omega_m) / (2.0 * h)
        worst_acc = max(worst_acc, np.linalg.norm(fd_acc - omega_d_dot) / np.linalg.norm(omega_d_dot))
        max_tilt = max(max_tilt, np.degrees(np.arccos(Rd[2, 2])))
    assert max_tilt > 20.0  # a non-trivial attitude history
    assert worst_rate < 1e-6
    assert worst_acc < 1e-6


def test_rate_feedforward_fades_as_the_desired_force_vanishes():
    """A free-fall reference (desired force F_d -> 0) with jerk perpendicular to it: the rate feed-forward
    (the moment minus the same law without it, at rest) follows the unfaded law ~ 1/|F_d| (Omega_d = m|j|/|F_d|)
    down to 0.1 m g = 1.47 N, where it peaks (0.52 N m), and below fades as |F_d|^2 / |F_d|, i.e. ~ |F_d|:
    3.6e-9 N m at 1e-8 N, where the unfaded law would ask for 8e7 N m."""
    from quadcbf.control.geometric import FEEDFORWARD_FADE_WEIGHTS, REF_JERK, REF_SNAP, REF_WIDTH, attitude_control

    veh = iris().arrays()
    gains = ControllerGains().record()
    no_ff = gains._replace(flatness_feedforward=False)
    x = initial_state([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [650.0] * 4, [0.0, 0.0, 0.0])
    ref = np.zeros(REF_WIDTH)
    ref[REF_JERK:REF_JERK + 3] = [1.0, 0.0, 0.0]
    ref[REF_SNAP:REF_SNAP + 3] = [0.0, 2.0, 0.0]

    def feedforward(force_n: float) -> float:
        F = np.array([0.0, 0.0, force_n])
        with_ff, without = attitude_control(x, F, ref, gains, veh)[1], attitude_control(x, F, ref, no_ff, veh)[1]
        return float(np.linalg.norm(np.subtract(with_ff, without)))  # moments as 3-tuples

    fade_start = FEEDFORWARD_FADE_WEIGHTS * veh.mass_kg * GRAVITY_M_S2
    above = np.array([1.0, 1.5, 3.0, 10.0]) * fade_start
    below = np.array([1e-9, 1e-5, 0.03, 0.3, 0.9]) * fade_start
    law = [f * feedforward(f) for f in above]  # |F| x feed-forward: constant for the unfaded 1/|F| law
    np.testing.assert_allclose(law, law[0], rtol=1e-9)
    faded = [feedforward(f) / f for f in below]  # ~ |F| below the fade start
    np.testing.assert_allclose(faded, law[0] / fade_start**2, rtol=1e-9)
    assert max(feedforward(f) for f in np.concatenate([above, below])) <= feedforward(fade_start) * (1 + 1e-12)


# ---------------------------------------------------------------------------------------------------
# Recovery from large attitude errors
# ---------------------------------------------------------------------------------------------------

HOVER_POINT = np.array([0.0, 0.0, 5.0])


def fly_hover(rpy_deg, duration_s: float = 6.0):
    scenario = Scenario(
        name="recovery", duration_s=duration_s, vehicle=iris(), vehicle_radius_m=0.2,
        trajectory=Hover(HOVER_POINT, duration_s), initial_position_m=HOVER_POINT,
        initial_attitude_rpy_deg=np.array(rpy_deg, dtype=float),
    )
    return simulate(scenario)


@pytest.mark.parametrize("rpy_deg", [[170.0, 0.0, 0.0], [0.0, 170.0, 0.0]], ids=["roll170", "pitch170"])
def test_recovers_from_near_inversion(rpy_deg):
    """Upside down by 170 deg: Lee's law asks for a negative collective (-14.5 N); the allocation
    keeps the roll/pitch moment by raising the collective, and the vehicle rights itself.

    Measured (roll / pitch): tilt first below 5 deg at 0.740 / 0.748 s; it overshoots to ~7 deg
    around 2 s while climbing back the ~3 m it fell, and stays below 5 deg from 2.046 / 2.076 s on;
    position error at 6 s 1.6 / 1.8 mm. Bounds: first below 5 deg by 1.0 s, below 5 deg for good
    from 2.5 s, final error < 0.05 m -- margins of ~25% in time and 25x in position.
    """
    log = fly_hover(rpy_deg)
    assert np.all(np.isfinite(log.state)) and np.all(np.isfinite(log.command))
    t = log.time_s
    tilt = np.degrees(tilt_angle(log.rotation))
    assert tilt[0] > 169.0
    assert log.command[0, 8] < 0.0  # Lee's collective for an inverted vehicle is negative ...
    assert np.abs(log.command[0, 9:12]).max() > 0.1  # ... and the moment survived allocation
    first_below = t[np.argmax(tilt < 5.0)]
    assert tilt.min() < 5.0 and first_below < 1.0
    assert np.all(tilt[t >= 2.5] < 5.0)
    assert np.linalg.norm(log.position[-1] - HOVER_POINT) < 0.05
    assert abs(t[-1] - 6.0) < 1e-12


def test_recovers_from_179_degree_yaw_error():
    """Pure yaw error of 179 deg (e_R = sin(179 deg)/2 at the start: a slow start).

    Measured: the attitude error (angle of R_d^T R) stays below 5 deg from 1.67 s; tilt stays
    exactly 0 (the allocation realises Mx = My = 0 even on the asymmetric arms) and the position
    does not move (1e-15 m). Bounds: below 5 deg from 2.2 s, tilt < 1e-6 deg, position < 1e-9 m.
    """
    log = fly_hover([0.0, 0.0, 179.0])
    assert np.all(np.isfinite(log.state))
    t = log.time_s
    trace = np.trace(log.rotation, axis1=1, axis2=2)  # R_d = I for the hover at yaw 0
    angle = np.degrees(np.arccos(np.clip((trace - 1.0) / 2.0, -1.0, 1.0)))
    assert angle[0] > 178.0
    assert np.all(angle[t >= 2.2] < 5.0)
    assert abs(np.degrees(rotation_to_rpy(log.rotation[-1])[2])) < 0.5
    assert np.degrees(tilt_angle(log.rotation)).max() < 1e-6
    assert np.max(np.linalg.norm(log.position - HOVER_POINT, axis=1)) < 1e-9


# ---------------------------------------------------------------------------------------------------
# Aggressive tracking and the worth of the feed-forward terms
# ---------------------------------------------------------------------------------------------------

LOOP = np.array([[0.0, 0.0, 1.5], [4.0, 0.0, 2.0], [4.0, 4.0, 2.5], [0.0, 4.0, 2.0],
                 [-2.0, 2.0, 1.5], [0.0, 0.0, 1.5]])


@pytest.fixture(scope="module")
def loop_trajectory():
    return MinimumSnap(LOOP, speed_m_s=3.0)


def fly_loop(trajectory, gains=None, physics_hz=500.0, control_hz=500.0):
    scenario = Scenario(
        name="loop", duration_s=trajectory.duration_s + 1.0, vehicle=iris(), vehicle_radius_m=0.2,
        trajectory=trajectory, initial_position_m=LOOP[0], physics_hz=physics_hz, control_hz=control_hz,
        gains=gains if gains is not None else ControllerGains(),
    )
    return simulate(scenario)


def rmse_norm(log) -> float:
    return float(np.linalg.norm(flight_metrics(log)["rmse_m"]))


def test_aggressive_loop_tracking_and_feedforward_value(loop_trajectory):
    """5.9 s minimum-snap loop through 6 waypoints, peak speed 5.83 m/s, tilt up to 56 deg, no
    rotor saturation. Measured position RMSE (norm of the per-axis RMSE):
        full feed-forward              0.0093 m
        flatness_feedforward=False     0.219 m   (23.6x)
        drag_feedforward=False         0.105 m   (11.3x)
    (The design notes' prototype: 0.011 / 0.10 / 0.115 m.) Bounds: full < 0.012 m (30% margin); each
    ablation at least 5x worse (the measured ratios are 11x and 24x).
    """
    assert peak_speed_m_s(loop_trajectory) >= 5.0
    full = fly_loop(loop_trajectory)
    assert np.all(np.isfinite(full.state))
    rmse_full = rmse_norm(full)
    assert rmse_full < 0.012
    # The reference really was aggressive in the flight, too.
    assert np.max(np.linalg.norm(full.velocity, axis=1)) > 5.0
    rmse_no_flat = rmse_norm(fly_loop(loop_trajectory, ControllerGains(flatness_feedforward=False)))
    rmse_no_drag = rmse_norm(fly_loop(loop_trajectory, ControllerGains(drag_feedforward=False)))
    assert rmse_no_flat > 5.0 * rmse_full
    assert rmse_no_drag > 5.0 * rmse_full


def test_control_slower_than_physics_still_tracks_and_is_deterministic(loop_trajectory):
    """Control at 250 Hz (command held over 4 RK4 steps at 1000 Hz). Measured RMSE 0.0092 m,
    the same as 500/500 Hz: the loop's bandwidth is far below 250 Hz. Bound 0.012 m as above.
    Two runs of the same scenario must give bitwise identical logs (no hidden state, no clock)."""
    log1 = fly_loop(loop_trajectory, physics_hz=1000.0, control_hz=250.0)
    assert len(log1.time_s) == int(round((loop_trajectory.duration_s + 1.0) * 250.0)) + 1
    assert rmse_norm(log1) < 0.012
    log2 = fly_loop(loop_trajectory, physics_hz=1000.0, control_hz=250.0)
    for name in ("time_s", "state", "reference", "command"):
        assert np.array_equal(getattr(log1, name), getattr(log2, name)), name


def test_crazyflie_tracks_with_gains_scaled_from_the_iris():
    """The Crazyflie (0.03 kg, J 1e-5 kg m^2) on a 1 m/s minimum-snap mission. With the Iris gains
    scaled by mass and inertia (the loader's default) it tracks like the Iris does (measured RMSE
    4e-5 m: no body drag, exact model; bound 1 mm); with the Iris gains unscaled the attitude loop is
    2000x too stiff for 500 Hz and the rotors bang between their limits (measured MAE 1.46 m)."""
    from quadcbf.vehicle import crazyflie

    vehicle = crazyflie()
    trajectory = MinimumSnap(np.array([[0.0, 0.0, 1.0], [2.0, 1.0, 1.3], [4.0, 0.0, 1.0]]), speed_m_s=1.0)

    def fly(gains):
        scenario = Scenario(name="cf", duration_s=trajectory.duration_s + 1.0, vehicle=vehicle,
                            vehicle_radius_m=0.1, trajectory=trajectory,
                            initial_position_m=np.array([0.0, 0.0, 1.0]), gains=gains)
        return flight_metrics(simulate(scenario))

    scaled = fly(ControllerGains.scaled_for(vehicle))
    assert np.linalg.norm(scaled["rmse_m"]) < 0.001 and scaled["final_position_error_m"] < 0.001
    unscaled = fly(ControllerGains())
    assert unscaled["mae_m"] > 0.3
    assert ControllerGains.scaled_for(iris()) == ControllerGains()


# ---------------------------------------------------------------------------------------------------
# Velocity form == Lee's law
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("drag_ff", [True, False])
def test_velocity_form_equals_lee_force(loop_trajectory, drag_ff):
    """F_d = k_v (v_nom - v) + m a_d + m g e3 (+ drag ff) with v_nom = v_d - (k_x/k_v) e_x is
    -k_x e_x - k_v e_v + m g e3 + m a_d; the drag ff adds back R D R^T v (the drag at the measured
    velocity). An algebraic identity: rounding only, so 1e-12 relative to |F_d| (~20 N)."""
    vehicle = iris()
    veh = vehicle.arrays()
    gains_obj = ControllerGains(k_position=7.0, k_velocity=4.0, drag_feedforward=drag_ff)
    gains = gains_obj.record()
    times = np.linspace(0.3, loop_trajectory.duration_s - 0.3, 7)
    table = reference_table(loop_trajectory, times)
    rng = np.random.default_rng(3)
    for row in table:
        p_d, v_d, a_d = row[0:3], row[3:6], row[6:9]
        assert np.linalg.norm(v_d) > 0.1  # a moving reference
        p = p_d + rng.normal(0.0, 0.3, 3)
        v = v_d + rng.normal(0.0, 0.5, 3)
        x = initial_state(p, v, rng.uniform(-0.6, 0.6, 3), vehicle.hover_rotor_speeds_rad_s,
                          rng.normal(0.0, 1.0, 3))
        v_cmd = nominal_velocity(x, row, gains)
        np.testing.assert_allclose(v_cmd, v_d - (7.0 / 4.0) * (p - p_d), rtol=1e-14, atol=1e-14)
        F = desired_force(x, row, v_cmd, gains, veh)
        lee = -7.0 * (p - p_d) - 4.0 * (v - v_d) + vehicle.mass_kg * (GRAVITY_M_S2 * E3 + a_d)
        if drag_ff:
            R = x[6:15].reshape(3, 3)
            lee = lee + R @ (vehicle.drag_body * (R.T @ v))
        np.testing.assert_allclose(F, lee, rtol=0.0, atol=1e-12 * np.linalg.norm(lee))
