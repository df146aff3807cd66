"""Rigid-body dynamics, RK4 integrator, vehicle presets and the rotor allocation policy.

Every expected value here is computed independently of the code under test (closed-form
solutions, conservation laws, numpy cross products, a linear program), and every tolerance is
justified next to its assertion.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from quadcbf.control.allocation import allocate_thrusts
from quadcbf.dynamics.rigid_body import rk4_step, state_derivative
from quadcbf.dynamics.state import OMEGA, POS, ROT, ROTORS, VEL, initial_state
from quadcbf.vehicle import GRAVITY_M_S2, Vehicle, crazyflie, iris

E3 = np.array([0.0, 0.0, 1.0])


def integrate(x0: np.ndarray, rotor_cmd, duration_s: float, n_steps: int, veh_arrays) -> np.ndarray:
    """States at every step (n_steps + 1, 22), rotor command held."""
    cmd = np.asarray(rotor_cmd, dtype=float)
    dt = duration_s / n_steps
    out = np.empty((n_steps + 1, x0.size))
    out[0] = x0
    x = x0.copy()
    for k in range(n_steps):
        x = rk4_step(x, cmd, dt, veh_arrays)
        out[k + 1] = x
    return out


def rotation(x: np.ndarray) -> np.ndarray:
    return x[ROT].reshape(3, 3)


# ---------------------------------------------------------------------------------------------------
# RK4 order
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("motor_time_constant_s", [0.0, 0.03])
def test_rk4_is_fourth_order(motor_time_constant_s):
    """Iris with an asymmetric rotor command: it accelerates, tilts and spins (|Omega| ~ 6 rad/s).

    Errors against a reference 16x finer than the finest step. Measured orders (h = 10, 5, 2.5 ms):
    no lag: position 4.004, 4.002; rotation 3.997, 3.999. Lag 0.03 s: position 3.997, 3.999;
    rotation 3.998, 4.000 (the rotor speeds themselves are exact). +-0.3 around 4 separates RK4
    cleanly from 3 or 5.
    """
    veh = iris().with_motor_lag(motor_time_constant_s).arrays()
    assert veh.drag_body[0] > 0.0  # body drag on
    cmd = np.array([720.0, 610.0, 690.0, 640.0])  # differs from the initial 650 rad/s on every rotor
    x0 = initial_state([0.0, 0.0, 1.0], [1.0, -0.5, 0.3], [0.2, -0.1, 0.3], [650.0] * 4, [0.8, -0.6, 1.2])
    duration = 0.5
    steps = (50, 100, 200)
    finals = {n: integrate(x0, cmd, duration, n, veh)[-1] for n in (*steps, 3200)}
    ref = finals[3200]
    # The trajectory is non-trivial: it moved and rotated substantially.
    assert np.linalg.norm(ref[POS] - x0[POS]) > 0.3
    assert np.degrees(np.arccos((np.trace(rotation(x0).T @ rotation(ref)) - 1) / 2)) > 60.0
    parts = {"position": POS, "rotation": ROT}
    if motor_time_constant_s > 0.0:  # rotor speeds are exact (see the next test); the body sees them move
        assert np.ptp(ref[ROTORS] - x0[ROTORS]) > 50.0
    for name, sl in parts.items():
        errors = np.array([np.linalg.norm(finals[n][sl] - ref[sl]) for n in steps])
        orders = np.log2(errors[:-1] / errors[1:])
        assert np.all(np.abs(orders - 4.0) < 0.3), (name, errors, orders)
    # Richardson without the reference: ratio of successive differences of the whole state.
    diffs = [np.linalg.norm(finals[a] - finals[b]) for a, b in ((50, 100), (100, 200))]
    assert abs(np.log2(diffs[0] / diffs[1]) - 4.0) < 0.3


@pytest.mark.parametrize(("tau_s", "rate_hz"), [(0.03, 500.0), (0.001, 250.0)])
def test_motor_lag_follows_the_exact_exponential(tau_s, rate_hz):
    """w(t) = c + (w0 - c) exp(-t/tau) for a held command, also when dt >> tau (dt/tau = 4 here:
    RK4 on the lag alone would amplify by 5 per step and diverge). The command above the rotor
    limit on one rotor checks that the lag targets the clipped speed."""
    vehicle = iris().with_motor_lag(tau_s)
    veh = vehicle.arrays()
    w0 = np.array([650.0, 640.0, 660.0, 655.0])
    cmd = np.array([720.0, 610.0, 2000.0, 640.0])
    target = np.minimum(cmd, vehicle.rotor_speed_max_rad_s)
    x0 = initial_state([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], w0, [0.0, 0.0, 0.0])
    n = 25
    xs = integrate(x0, cmd, n / rate_hz, n, veh)
    t = np.arange(n + 1)[:, None] / rate_hz
    exact = target + (w0 - target) * np.exp(-t / tau_s)
    np.testing.assert_allclose(xs[:, ROTORS], exact, rtol=1e-12, atol=1e-9)
    assert np.all(np.isfinite(xs))


# ---------------------------------------------------------------------------------------------------
# Conservation laws and closed-form solutions
# ---------------------------------------------------------------------------------------------------

TUMBLER_INERTIA = np.diag([0.02, 0.03, 0.05])


def tumbler() -> Vehicle:
    """Asymmetric body (distinct principal moments) so that the free rotation is non-trivial."""
    return replace(iris(), name="tumbler", inertia_kg_m2=TUMBLER_INERTIA)


def torque_free_drifts(rate_hz: float, duration_s: float = 5.0):
    veh = tumbler().arrays()
    # Spin mostly about the intermediate axis: unstable, the body tumbles (Dzhanibekov).
    x0 = initial_state([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.3, 0.2, 0.1], [0.0] * 4, [0.2, 4.0, 0.3])
    xs = integrate(x0, np.zeros(4), duration_s, int(round(duration_s * rate_hz)), veh)
    R = xs[:, ROT].reshape(-1, 3, 3)
    w = xs[:, OMEGA]
    L = np.einsum("nij,jk,nk->ni", R, TUMBLER_INERTIA, w)  # world angular momentum R J Omega
    E = 0.5 * np.einsum("ni,ij,nj->n", w, TUMBLER_INERTIA, w)
    dL = np.max(np.linalg.norm(L - L[0], axis=1)) / np.linalg.norm(L[0])
    dE = np.max(np.abs(E - E[0])) / E[0]
    orth = np.max(np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)))
    return dL, dE, orth, w


def test_torque_free_body_conserves_momentum_and_energy():
    """Zero rotor speeds: no moments, so R J Omega and 1/2 Omega.J Omega are invariants.

    Measured max relative drift over 5 s: 250 Hz: L 7.6e-11, E 1.4e-11; 500 Hz: L 4.8e-12,
    E 8.5e-13. The drift is pure RK4 truncation: halving h divides it by 15.7 (L) and 16.4 (E),
    i.e. 2^4, so we assert the ratio in [12, 21] and the 500 Hz drift below 4x what we measured.
    """
    dL1, dE1, orth1, _ = torque_free_drifts(250.0)
    dL2, dE2, orth2, w2 = torque_free_drifts(500.0)
    # It really tumbles: the spin about body y reverses (4 rad/s -> about -3 rad/s).
    assert w2[:, 1].min() < -2.5
    assert 12.0 < dL1 / dL2 < 21.0
    assert 12.0 < dE1 / dE2 < 21.0
    assert dL2 < 2e-11
    assert dE2 < 4e-12
    # R is re-projected onto SO(3) every step: orthonormal to rounding (measured 4.4e-16).
    assert max(orth1, orth2) < 1e-12


def test_free_fall_is_a_parabola():
    """No thrust and no drag: p(t) = p0 + v0 t - g t^2 / 2 e3 whatever the body does.

    RK4 integrates a quadratic exactly, so only rounding remains (measured 7e-14 m); 1e-9 m.
    The body spins meanwhile, to show rotation does not leak into translation without thrust.
    """
    veh = replace(iris(), name="dragless", drag_body=np.zeros(3)).arrays()
    p0, v0 = np.array([1.0, -2.0, 30.0]), np.array([3.0, 1.5, 4.0])
    x0 = initial_state(p0, v0, [0.4, -0.3, 1.0], [0.0] * 4, [2.0, -1.0, 3.0])
    duration, n = 2.0, 1000
    xs = integrate(x0, np.zeros(4), duration, n, veh)
    t = np.linspace(0.0, duration, n + 1)[:, None]
    expected_p = p0 + v0 * t - 0.5 * GRAVITY_M_S2 * t**2 * E3
    expected_v = v0 - GRAVITY_M_S2 * t * E3
    assert np.max(np.abs(xs[:, POS] - expected_p)) < 1e-9
    assert np.max(np.abs(xs[:, VEL] - expected_v)) < 1e-9


def test_linear_drag_decays_exponentially_in_body_axes():
    """Level Iris at hover thrust, yawed 30 deg, moving along body x and y.

    Body drag is diagonal, so each body axis decays on its own: v_i(t) = v_i0 exp(-d_i t / m),
    x_i(t) = v_i0 (m / d_i) (1 - exp(-d_i t / m)), rotated to the world by the constant R.
    RK4's global error for a rate lambda = d/m <= 1/3 s^-1 at h = 2 ms is ~ T lambda^5 h^4 / 120
    ~ 1e-15, so rounding dominates (measured 1.7e-13 m/s, 9e-14 m); 1e-10 leaves room and still catches a
    wrong rate, sign or frame at the 1e-3 level.
    """
    vehicle = iris()
    veh = vehicle.arrays()
    m, d = vehicle.mass_kg, vehicle.drag_body
    yaw = np.radians(30.0)
    p0 = np.array([0.0, 0.0, 2.0])
    v_body0 = np.array([2.0, 1.0, 0.0])
    R0 = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    x0 = initial_state(p0, R0 @ v_body0, [0.0, 0.0, yaw], vehicle.hover_rotor_speeds_rad_s)
    duration, n = 2.0, 1000
    xs = integrate(x0, vehicle.hover_rotor_speeds_rad_s, duration, n, veh)
    t = np.linspace(0.0, duration, n + 1)[:, None]
    rates = np.array([d[0] / m, d[1] / m])
    v_body = np.zeros((n + 1, 3))
    x_body = np.zeros((n + 1, 3))
    v_body[:, :2] = v_body0[:2] * np.exp(-rates * t)
    x_body[:, :2] = v_body0[:2] / rates * (1.0 - np.exp(-rates * t))
    assert np.max(np.abs(xs[:, VEL] - v_body @ R0.T)) < 1e-10
    assert np.max(np.abs(xs[:, POS] - (p0 + x_body @ R0.T))) < 1e-10
    assert np.max(np.abs(xs[:, ROT] - R0.reshape(9))) < 1e-12  # stays level, heading unchanged


# ---------------------------------------------------------------------------------------------------
# Hover, presets, allocation matrix
# ---------------------------------------------------------------------------------------------------


def test_iris_hover_thrusts_and_speeds():
    vehicle = iris()
    f = vehicle.hover_thrusts_n
    weight = vehicle.mass_kg * GRAVITY_M_S2
    assert abs(f.sum() - weight) < 1e-12
    moments = vehicle.allocation[1:] @ f
    assert np.max(np.abs(moments)) < 1e-12
    w = vehicle.hover_rotor_speeds_rad_s
    np.testing.assert_allclose(w, np.sqrt(f / vehicle.thrust_coefficient), rtol=1e-15)
    # the design notes: "about 636 to 675 rad/s" (measured 636.11, 675.30, 642.10, 669.60).
    assert 635.0 < w.min() < 637.0
    assert 674.0 < w.max() < 676.0
    # Geometry: the rear rotors (1, 3) sit closer to the centre of mass along x (0.1251, 0.1242 m)
    # than the front ones (0.1380 m), so zero pitch moment, sum f_i x_i = 0, needs more thrust at the
    # rear. Zero yaw moment pairs the spin directions: f0 + f1 = f2 + f3 (dir = -1, -1, +1, +1), so
    # of the front pair the one with less thrust is paired with the rear rotor with more. Roll balance
    # with y1 = 0.2188 < |y3| = 0.2223 and y0 = -0.2067 vs y2 = 0.2026 sets which one: rotor 0 < 2,
    # hence rotor 1 > 3. Full order: w0 < w2 < w3 < w1.
    x = vehicle.rotor_positions_m[:, 0]
    assert abs(f @ x) < 1e-12
    assert min(f[1], f[3]) > max(f[0], f[2])
    assert abs((f[0] + f[1]) - (f[2] + f[3])) < 1e-12
    assert list(np.argsort(w)) == [0, 2, 3, 1]


def test_simulated_hover_stays_put():
    """Hover speeds held for 2 s at 500 Hz: residual moments ~1e-16 N m; measured drift 8e-14 m,
    attitude change 3e-14."""
    vehicle = iris()
    p0 = np.array([1.0, 2.0, 3.0])
    x0 = initial_state(p0, attitude_rpy_rad=[0.0, 0.0, 0.7], rotor_speeds_rad_s=vehicle.hover_rotor_speeds_rad_s)
    xs = integrate(x0, vehicle.hover_rotor_speeds_rad_s, 2.0, 1000, vehicle.arrays())
    assert np.max(np.linalg.norm(xs[:, POS] - p0, axis=1)) < 1e-9
    assert np.max(np.abs(xs[:, ROT] - x0[ROT])) < 1e-12
    assert np.max(np.abs(xs[:, OMEGA])) < 1e-12


def test_crazyflie_hovers_below_its_max_speed():
    vehicle = crazyflie()
    f = vehicle.hover_thrusts_n
    assert abs(f.sum() - vehicle.mass_kg * GRAVITY_M_S2) < 1e-15  # weight 0.29 N, rounding ~1e-17
    assert np.max(np.abs(vehicle.allocation[1:] @ f)) < 1e-15
    w = vehicle.hover_rotor_speeds_rad_s
    assert np.all(w < vehicle.rotor_speed_max_rad_s)
    assert np.all(w > 0.5 * vehicle.rotor_speed_max_rad_s)  # 1789 of 2500 rad/s: 1.95x thrust margin
    x0 = initial_state([0.0, 0.0, 1.0], rotor_speeds_rad_s=w)
    xs = integrate(x0, w, 1.0, 500, vehicle.arrays())
    assert np.max(np.linalg.norm(xs[:, POS] - x0[POS], axis=1)) < 1e-9


@pytest.mark.parametrize("make", [iris, crazyflie])
def test_allocation_matrix_matches_geometry(make):
    """Rows [1 1 1 1], [y_i], [-x_i], [dir_i k_m / k_f]; and the dynamics' wrench equals
    sum r_i x (f_i e3) + tau_z e3 computed with numpy, read back through state_derivative."""
    vehicle = make()
    r = vehicle.rotor_positions_m
    A = vehicle.allocation
    np.testing.assert_array_equal(A[0], np.ones(4))
    np.testing.assert_array_equal(A[1], r[:, 1])
    np.testing.assert_array_equal(A[2], -r[:, 0])
    np.testing.assert_allclose(A[3], vehicle.rotor_directions * vehicle.torque_coefficient
                               / vehicle.thrust_coefficient, rtol=1e-15)
    rng = np.random.default_rng(7)
    scale = vehicle.hover_rotor_speeds_rad_s.mean()
    for _ in range(5):
        w = rng.uniform(0.2, 1.4, 4) * scale
        f = vehicle.thrust_coefficient * w**2
        tau_z = np.sum(vehicle.torque_coefficient * w**2 * vehicle.rotor_directions)
        M = np.sum(np.cross(r, f[:, None] * E3), axis=0) + tau_z * E3
        np.testing.assert_allclose(A @ f, np.concatenate([[f.sum()], M]), rtol=1e-12, atol=1e-15)
        # Through the dynamics: at Omega = 0 and v = 0, J Omega' = M and m v' = f R e3 - m g e3.
        x = initial_state([0.0, 0.0, 0.0], attitude_rpy_rad=[0.3, -0.2, 0.5], rotor_speeds_rad_s=w)
        dx = state_derivative(x, w, vehicle.arrays())
        np.testing.assert_allclose(vehicle.inertia_kg_m2 @ dx[OMEGA], M, rtol=1e-10, atol=1e-14 * np.abs(M).max())
        thrust_world = vehicle.mass_kg * (dx[VEL] + GRAVITY_M_S2 * E3)
        np.testing.assert_allclose(thrust_world, f.sum() * rotation(x) @ E3, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("cmd", [
    [2000.0, -300.0, 700.0, 100.0],  # above max, negative, inside, below min
    [2000.0, 2000.0, 2000.0, 2000.0],  # all above max
    [-50.0, 0.0, 100.0, 140.0],  # all below min
])
def test_rotor_speed_command_is_clipped_by_the_dynamics(cmd):
    """No motor lag: the rotors run at clip(cmd, 150, 1100) rad/s at once, and that speed drives the thrust.

    Ground truth from the clipped speeds, independently of the integrator: one step of dt = 1 ms from rest,
    level, gives v_z = (k_f sum w_i^2 / m - g) dt and Omega = J^-1 A[1:] k_f w^2 dt, up to the tilt
    (O(dt^2)) and the gyroscopic term (O(|Omega|^2 dt)): measured relative errors 1e-8 and 3.9e-6,
    asserted 1e-6 and 1e-4. Unclipped speeds would put v_z 3.5 % (all below min) to 120x (mixed) off.
    """
    vehicle = replace(IRIS, name="iris-idle", rotor_speed_min_rad_s=150.0)
    cmd = np.array(cmd)
    clipped = np.clip(cmd, 150.0, vehicle.rotor_speed_max_rad_s)
    assert vehicle.rotor_speed_max_rad_s == 1100.0 and not np.array_equal(clipped, cmd)
    dt = 1e-3
    x = rk4_step(initial_state([0.0, 0.0, 1.0]), cmd, dt, vehicle.arrays())
    np.testing.assert_array_equal(x[ROTORS], clipped)
    thrusts = vehicle.thrust_coefficient * clipped**2
    vz = (thrusts.sum() / vehicle.mass_kg - GRAVITY_M_S2) * dt
    omega = np.linalg.solve(vehicle.inertia_kg_m2, vehicle.allocation[1:] @ thrusts) * dt
    assert abs(x[VEL][2] - vz) < 1e-6 * abs(vz)
    assert np.max(np.abs(x[OMEGA] - omega)) < 1e-4 * np.max(np.abs(omega))
    unclipped = vehicle.thrust_coefficient * cmd**2
    assert abs((unclipped.sum() / vehicle.mass_kg - GRAVITY_M_S2) * dt - vz) > 0.03 * abs(vz)


# ---------------------------------------------------------------------------------------------------
# Saturation policy
# ---------------------------------------------------------------------------------------------------

IRIS = iris()
IRIS_ARRAYS = IRIS.arrays()
A_IRIS = IRIS.allocation
F_MAX = IRIS.max_rotor_thrust_n
WEIGHT = IRIS.mass_kg * GRAVITY_M_S2


def allocate(f, M, veh=IRIS_ARRAYS):
    return allocate_thrusts(float(f), np.asarray(M, dtype=float), veh)


def in_bounds(thrusts, f_min=0.0, f_max=F_MAX, tol=1e-12):
    return bool(np.all(thrusts >= f_min - tol) and np.all(thrusts <= f_max + tol))


def test_unsaturated_request_is_reproduced_exactly():
    for f, M in ((WEIGHT, [0.2, -0.1, 0.05]), (25.0, [-0.8, 0.6, -0.1]), (8.0, [0.0, 0.0, 0.0])):
        thrusts = allocate(f, M)
        assert in_bounds(thrusts)
        np.testing.assert_allclose(A_IRIS @ thrusts, [f, *M], atol=1e-9)


def test_negative_collective_keeps_the_roll_moment():
    """Upside down, Lee's law asks for f < 0: the collective is raised just enough for the moment."""
    thrusts = allocate(-5.0, [0.5, 0.0, 0.0])
    assert in_bounds(thrusts)
    wrench = A_IRIS @ thrusts
    np.testing.assert_allclose(wrench[1:], [0.5, 0.0, 0.0], atol=1e-9)
    assert wrench[0] > 0.0
    assert thrusts.min() < 1e-12  # raised only as far as needed: one rotor sits at zero
    # Minimal collective that carries this moment, from an independent linear program.
    lp = linprog(np.ones(4), A_eq=A_IRIS[1:], b_eq=[0.5, 0.0, 0.0], bounds=[(0.0, F_MAX)] * 4)
    assert lp.status == 0
    assert abs(wrench[0] - lp.fun) < 1e-9


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_huge_yaw_request_does_not_cost_roll_pitch_or_collective(sign):
    """50 N m of yaw is ~30x what fits: the collective and roll/pitch are kept and the yaw is the most
    the rotor box allows with them, which an independent LP gives (measured +1.5705 / -1.5036 N m)."""
    thrusts = allocate(WEIGHT, [0.3, -0.2, sign * 50.0])
    assert in_bounds(thrusts)
    wrench = A_IRIS @ thrusts
    np.testing.assert_allclose(wrench[:3], [WEIGHT, 0.3, -0.2], atol=1e-9)
    f_min = IRIS.thrust_coefficient * IRIS.rotor_speed_min_rad_s**2
    # extreme yaw moment over thrusts in [f_min, f_max] with (f, Mx, My) fixed: linprog minimises
    lp = linprog(-sign * A_IRIS[3], A_eq=A_IRIS[:3], b_eq=[WEIGHT, 0.3, -0.2], bounds=[(f_min, F_MAX)] * 4)
    assert lp.status == 0
    assert abs(wrench[3] - (-sign * lp.fun)) < 1e-9
    assert sign * wrench[3] > 1.0  # same sign as asked, and far from zero


def test_excess_roll_pitch_keeps_moment_direction():
    """[20, 10] N m is ~10x the authority: scale both by the largest feasible factor.

    The largest factor comes from an independent LP over (collective, scale). Measured: realised
    [2.288, 1.144] N m with the collective moved to 20.69 N.
    """
    M_req = np.array([20.0, 10.0])
    thrusts = allocate(WEIGHT, [*M_req, 0.0])
    assert in_bounds(thrusts)
    wrench = A_IRIS @ thrusts
    realised = wrench[1:3]
    assert abs(realised[0] * M_req[1] - realised[1] * M_req[0]) < 1e-9  # parallel
    scale = realised @ M_req / (M_req @ M_req)
    assert 0.0 < scale < 1.0
    assert abs(wrench[3]) < 1e-9  # no yaw was requested, none produced
    Ainv = np.linalg.inv(A_IRIS)
    w, dvec = Ainv[:, 0], Ainv[:, 1:3] @ M_req
    # maximise a subject to 0 <= f w + a d <= f_max; variables (f, a)
    G = np.vstack([np.column_stack([w, dvec]), -np.column_stack([w, dvec])])
    h = np.concatenate([np.full(4, F_MAX), np.zeros(4)])
    lp = linprog([0.0, -1.0], A_ub=G, b_ub=h, bounds=[(None, None), (0.0, 1.0)])
    assert lp.status == 0
    assert abs(scale - lp.x[1]) < 1e-9


ROTOR_MIN_VEHICLES = {
    "iris": IRIS,
    "iris-min-speed": replace(IRIS, name="iris-idle", rotor_speed_min_rad_s=150.0),
}


# Half well within the roll/pitch authority (zero-yaw limits: Mx -4.44..4.36, My -2.85..2.58 N m),
# half often beyond it. Measured on 400 draws of this mix: 62% feasible (30% exactly realisable),
# 38% needing the moments scaled, so both branches below are exercised.
MOMENT = st.one_of(st.floats(-1.0, 1.0), st.floats(-5.0, 5.0))


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(sorted(ROTOR_MIN_VEHICLES)),
    f=st.floats(-10.0, 45.0),
    mx=MOMENT,
    my=MOMENT,
    mz=st.one_of(st.just(0.0), st.floats(-3.0, 3.0)),
)
def test_allocation_properties(name, f, mx, my, mz):
    vehicle = ROTOR_MIN_VEHICLES[name]
    f_min = vehicle.thrust_coefficient * vehicle.rotor_speed_min_rad_s**2
    f_max = vehicle.max_rotor_thrust_n
    A = vehicle.allocation
    thrusts = allocate_thrusts(f, np.array([mx, my, mz]), vehicle.arrays())
    assert np.all(np.isfinite(thrusts))
    assert in_bounds(thrusts, f_min, f_max, tol=0.0)  # the final clip makes the bounds exact
    wrench = A @ thrusts
    # Roll/pitch come first: if some thrust vector in the box gives (Mx, My) with zero yaw, for any
    # collective (independent LP feasibility check), they are realised exactly.
    lp = linprog(np.zeros(4), A_eq=A[1:], b_eq=[mx, my, 0.0], bounds=[(f_min, f_max)] * 4)
    if lp.status == 0:
        np.testing.assert_allclose(wrench[1:3], [mx, my], atol=1e-9)
        # ... and if the full request with zero yaw fits, everything is realised exactly.
        exact = np.linalg.solve(A, [f, mx, my, 0.0])
        if mz == 0.0 and np.all(exact >= f_min) and np.all(exact <= f_max):
            np.testing.assert_allclose(wrench, [f, mx, my, 0.0], atol=1e-9)
    elif lp.status == 2:  # infeasible: the moment is scaled down along its own direction
        realised = wrench[1:3]
        assert abs(realised[0] * my - realised[1] * mx) < 1e-9 * max(1.0, abs(mx) + abs(my))
        assert realised @ np.array([mx, my]) >= 0.0
        assert np.hypot(*realised) < np.hypot(mx, my)
    # Yaw never has the wrong sign, nor more than requested.
    if mz > 0.0:
        assert -1e-9 <= wrench[3] <= mz + 1e-9
    elif mz < 0.0:
        assert mz - 1e-9 <= wrench[3] <= 1e-9


@pytest.mark.parametrize(("change", "message"), [
    ({"mass_kg": 0.0}, "must be > 0"),
    ({"torque_coefficient": float("nan")}, "finite"),
    ({"rotor_speed_min_rad_s": 1200.0}, "rotor_speed_min_rad_s <= rotor_speed_max_rad_s"),
    ({"motor_time_constant_s": -0.01}, "motor_time_constant_s"),
    ({"rotor_directions": [1.0, -1.0, 0.5, 1.0]}, "+1 or -1"),
    ({"inertia_kg_m2": [[0.03, 0.01, 0.0], [0.0, 0.03, 0.0], [0.0, 0.0, 0.05]]}, "symmetric positive definite"),
    ({"rotor_positions_m": [[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.2, 0.0, 0.0], [-0.2, 0.0, 0.0]]}, "singular"),
    # Every rotor 0.2 m forward of the Iris's: the centre of mass leaves the rotor polygon.
    ({"rotor_positions_m": np.add(iris().rotor_positions_m, [0.2, 0.0, 0.0])}, "inside the rotor polygon"),
])
def test_vehicle_rejects_parameters_the_dynamics_cannot_use(change, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        replace(iris(), **change)


def test_vehicle_arrays_are_computed_once_and_handed_out_as_copies():
    """Vehicle.arrays() and hover_rotor_speeds_rad_s come from one computation per Vehicle, yet each call owns
    its arrays: what one flight's record does to them never reaches the next (and the values are the
    definitions': the inverses and the hover solve)."""
    vehicle = replace(iris(), mass_kg=1.7)  # a Vehicle of its own
    first = vehicle.arrays()
    np.testing.assert_array_equal(first.inertia_inv, np.linalg.inv(vehicle.inertia_kg_m2))
    np.testing.assert_array_equal(first.allocation_inv, np.linalg.inv(vehicle.allocation))
    hover = vehicle.hover_rotor_speeds_rad_s
    np.testing.assert_allclose(vehicle.thrust_coefficient * hover**2 @ np.ones(4), 1.7 * GRAVITY_M_S2, rtol=1e-12)
    for array in (a for a in first if isinstance(a, np.ndarray)):
        array[...] = np.nan
    hover[:] = np.nan
    again = vehicle.arrays()
    assert all(np.all(np.isfinite(a)) for a in again if isinstance(a, np.ndarray))
    assert np.all(np.isfinite(vehicle.hover_rotor_speeds_rad_s))
    assert again.inertia_kg_m2 is not first.inertia_kg_m2 and again.mass_kg == 1.7
