"""Barrier functions and constraint rows of the safety filter (the C3BF of the seed paper, section V).

Every expected value is computed independently of the code under test: h is re-implemented here
from its definition (h = p.v + |v| sqrt(|p|^2 - r^2), |v| smoothed as sqrt(|v|^2 + eps^2)), with
our own relative geometry (projection beside a cylinder, sphere about the end centre beyond it), and
its time derivative is a central finite difference of h along an exact trajectory: the closed velocity
loop v' = a_d + (k_v/m)(u - v) (solved in closed form) or the full rigid-body dynamics
(rigid_body.state_derivative, rotor speeds sqrt(f/k_f), integrated with a local RK4). A row
G_i w <= b_i is then checked to be exactly the linearisation of h' + kappa h >= 0 in the decision w:
the condition D(w) = h'(w) + kappa h is affine in w, so with grad = dD/dw (from D at w0 and w0 + e_j)
the unit row must be G_i = -grad/|grad| and b_i - G_i.w0 = D(w0)/|grad|.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from helpers import flat_filter
from quadcbf.dynamics.rigid_body import state_derivative
from quadcbf.dynamics.state import initial_state
from quadcbf.safety.barriers import collision_cone, cone_condition, distance_condition
from quadcbf.safety.config import KIND_C3BF, KIND_C3BF_ROTOR, KIND_DISTANCE
from quadcbf.safety.obstacles import Obstacle, cylinder, pack, sphere
from quadcbf.safety.relative import CAP_LEAD_S
from quadcbf.safety.rows import (
    ESCAPE_GAIN_1_S,
    ESCAPE_SPEED_M_S,
    SMOOTHING_EPS_M_S,
    offset_point_dynamics,
    rotor_rows,
    velocity_rows,
)
from quadcbf.vehicle import iris

EPS = SMOOTHING_EPS_M_S
SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
VEH = iris().arrays()
KV_OVER_M = 8.5 / VEH.mass_kg  # default k_v of ControllerGains over the Iris mass
seeds = st.integers(min_value=0, max_value=2**32 - 1)


# ----------------------------------------------------------------------------- reference geometry
def ref_relative(q, q_dot, ob: Obstacle, t: float, extension_m: float = 0.0):
    """(p_rel, v_rel) of point q moving at q_dot against obstacle ob at time t, from the definitions.

    A cylinder's axis segment is lengthened by extension_m at each end (relative.py: the vehicle
    radius plus margin, i.e. safe radius minus obstacle radius); q counts as beside it up to CAP_LEAD_S
    times its axial speed towards the middle beyond that.
    """
    c = ob.center_m + t * ob.velocity_m_s
    p_rel = c - q
    v_rel = ob.velocity_m_s - q_dot
    if ob.shape == "cylinder":
        n = ob.axis
        z = float(n @ (q - c))  # axial coordinate of q
        closing = -np.sign(z) * float(n @ (q_dot - ob.velocity_m_s))
        half = 0.5 * ob.height_m + extension_m
        if abs(z) <= half + CAP_LEAD_S * max(closing, 0.0):  # beside: project out the axis
            P = np.eye(3) - np.outer(n, n)
            return P @ p_rel, P @ v_rel
        return c + np.sign(z) * half * n - q, v_rel  # beyond an end: sphere about the segment's end
    return p_rel, v_rel


def ref_h(p, v, r):
    return float(p @ v + np.sqrt(v @ v + EPS**2) * np.sqrt(p @ p - r * r))


def velocity_loop(p0, v0, a_d, u, t):
    """Exact solution of p' = v, v' = a_d + k (u - v) with constant a_d, u (k = k_v/m)."""
    k = KV_OVER_M
    w = u + a_d / k
    decay = np.exp(-k * t)
    return p0 + w * t + (v0 - w) * (1.0 - decay) / k, w + (v0 - w) * decay


def random_rotation(rng, max_angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    angle = rng.uniform(0.0, max_angle)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def unit(rng):
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


def random_obstacle(rng, q, shape: str, region: str = "side", moving: bool = True):
    """An obstacle 0.4-2.5 m outside its safe radius (r + 0.3) from q; region picks side or end for cylinders."""
    radius = rng.uniform(0.3, 0.6)
    vel = rng.normal(scale=0.7, size=3) if moving else np.zeros(3)
    gap = radius + 0.3 + rng.uniform(0.4, 2.5)
    if shape == "sphere":
        return sphere(q + gap * unit(rng), radius, vel)
    n = unit(rng)
    height = rng.uniform(1.0, 3.0)
    perp = unit(rng)
    perp -= (perp @ n) * n
    perp /= np.linalg.norm(perp)
    if region == "side":  # q beside the axis, axial coordinate well inside the height
        z = rng.uniform(-0.4, 0.4) * height
        c = q - z * n - gap * perp
    else:  # q beyond an end, off the axis by less than the end point's distance
        z = 0.5 * height + gap * rng.uniform(1.0, 1.2)
        c = q - np.sign(rng.uniform(-1, 1)) * z * n - rng.uniform(0.0, 0.5) * gap * perp
    return cylinder(c, radius, height, n, vel)


# ----------------------------------------------------------------------------- collision_cone gradients
@SETTINGS
@given(seeds)
def test_collision_cone_gradients_match_central_differences(seed):
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.3, 1.5)
    p = unit(rng) * r * rng.uniform(1.05, 6.0)
    v = rng.normal(size=3) * rng.uniform(0.05, 4.0)
    h, dh_dp, dh_dv = collision_cone(p, v, r, EPS)
    assert h == pytest.approx(ref_h(p, v, r), rel=1e-12, abs=1e-12)
    d = 1e-6
    fd_p = np.array([(ref_h(p + d * e, v, r) - ref_h(p - d * e, v, r)) / (2 * d) for e in np.eye(3)])
    fd_v = np.array([(ref_h(p, v + d * e, r) - ref_h(p, v - d * e, r)) / (2 * d) for e in np.eye(3)])
    # central difference, step 1e-6 on O(1-10) data: truncation ~1e-12 * h''', round-off ~1e-9.
    scale = 1.0 + np.linalg.norm(p) + np.linalg.norm(v)
    np.testing.assert_allclose(dh_dp, fd_p, rtol=1e-6, atol=1e-7 * scale)
    np.testing.assert_allclose(dh_dv, fd_v, rtol=1e-6, atol=1e-7 * scale)
    # the condition's pieces: g = dh/dv, c0 = dh/dp . v + kappa h
    _, g, c0 = cone_condition(p, v, r, 1.7, EPS, False)
    np.testing.assert_allclose(g, fd_v, rtol=1e-6, atol=1e-7 * scale)
    assert c0 == pytest.approx(fd_p @ v + 1.7 * h, rel=1e-6, abs=1e-6 * scale**2)


# ----------------------------------------------------------------------------- velocity-level rows
def velocity_condition_fd(x, t0, a_d, u, ob, r_safe, kappa, barrier: str):
    """h' + kappa h (cone) or psi1' + kappa psi1 (distance) along the closed velocity loop, by finite differences."""
    p0, v0 = x[0:3], x[3:6]

    def h_at(dt):
        p, v = velocity_loop(p0, v0, a_d, u, dt)
        pr, vr = ref_relative(p, v, ob, t0 + dt, r_safe - ob.radius_m)
        if barrier == "cone":
            return ref_h(pr, vr, r_safe)
        return float(pr @ pr - r_safe**2)

    if barrier == "cone":
        d = 1e-5
        return (h_at(d) - h_at(-d)) / (2 * d) + kappa * h_at(0.0)
    d = 3e-4  # h0'' + 2 kappa h0' + kappa^2 h0 = psi1' + kappa psi1; second difference of a smooth O(10) h0
    h0, hp, hm = h_at(0.0), h_at(d), h_at(-d)
    return (hp - 2 * h0 + hm) / d**2 + 2 * kappa * (hp - hm) / (2 * d) + kappa**2 * h0


def check_row_is_linearisation(G_row, b_i, D, w0, nvar, atol):
    D0 = D(w0)
    grad = np.array([D(w0 + e) - D0 for e in np.eye(nvar)])  # D is affine in w: exact up to the FD in t
    lam = np.linalg.norm(grad)
    assert lam > 1e-6
    np.testing.assert_allclose(G_row, -grad / lam, atol=atol)
    assert b_i - G_row @ w0 == pytest.approx(D0 / lam, abs=atol * (1.0 + abs(D0) / lam))


@SETTINGS
@given(seeds, st.sampled_from(["sphere", "cylinder-side", "cylinder-end"]), st.sampled_from(["cone", "distance"]))
def test_velocity_rows_are_the_linearised_cbf_condition(seed, geometry, barrier):
    rng = np.random.default_rng(seed)
    p = rng.uniform(-2, 2, 3)
    v = rng.normal(size=3) * rng.uniform(0.1, 3.0)
    x = initial_state(p, v)
    a_d = rng.normal(size=3)
    t0 = rng.uniform(0.0, 3.0)
    kappa = rng.uniform(0.3, 3.0)
    safe_extra = 0.3
    shape, _, region = geometry.partition("-")
    ob_now = random_obstacle(rng, p, shape, region or "side")
    # the generator places the obstacle relative to q at time 0: shift its t = 0 centre so that holds at t0
    ob = Obstacle(ob_now.shape, ob_now.center_m - t0 * ob_now.velocity_m_s, ob_now.radius_m, ob_now.velocity_m_s,
                  ob_now.height_m, ob_now.axis)
    kind = KIND_C3BF if barrier == "cone" else KIND_DISTANCE
    G, b, h, inside = velocity_rows(x, t0, a_d, pack([ob]), flat_filter(kind, kappa, safe_extra), KV_OVER_M)
    r_safe = ob.radius_m + safe_extra
    pr, vr = ref_relative(p, v, ob, t0, safe_extra)
    # Beyond an end but closing fast along the axis, q counts as beside the cylinder (the switch's lead), and
    # its distance from the axis may then be inside the safe radius: an escape row, tested on its own.
    assume(np.linalg.norm(pr) > r_safe)
    assert not inside[0]
    assert h[0] == pytest.approx(ref_h(pr, vr, r_safe) if barrier == "cone" else pr @ pr - r_safe**2, rel=1e-12,
                                 abs=1e-12)
    assert np.linalg.norm(G[0]) == pytest.approx(1.0, rel=1e-12)  # rows are unit-normalised
    u0 = rng.normal(size=3) * 2.0
    check_row_is_linearisation(G[0], b[0], lambda u: velocity_condition_fd(x, t0, a_d, u, ob, r_safe, kappa, barrier),
                               u0, 3, atol=2e-5)


def test_cylinder_side_row_ignores_motion_along_the_axis():
    """Beside a cylinder, the row has no component along the axis: axial motion is free (seed eqs. 24-25)."""
    n = np.array([1.0, 2.0, 2.0]) / 3.0
    ob = cylinder([0.0, 0.0, 0.0], 0.5, 4.0, n)
    x = initial_state(np.array([1.2, -0.6, 0.0]) + 0.3 * n, [-0.4, 0.3, -0.2])
    G, _, _, _ = velocity_rows(x, 0.0, np.zeros(3), pack([ob]), flat_filter(KIND_C3BF, 1.0, 0.3), KV_OVER_M)
    assert abs(G[0] @ n) < 1e-12


def test_distance_condition_formula():
    """(h0, g, c0) of the distance HOCBF: psi1' + kappa psi1 = g.a + c0 with psi1 = h0' + kappa h0."""
    p, v, r, kappa = np.array([1.5, -0.4, 0.7]), np.array([-0.8, 0.2, 0.1]), 0.9, 1.3
    h0, g, c0 = distance_condition(p, v, r, kappa)
    assert h0 == pytest.approx(p @ p - r * r)
    # h0' = 2 p.v, h0'' = 2 v.v + 2 p.a  ->  condition 2 p.a + 2 v.v + 4 kappa p.v + kappa^2 h0 >= 0
    np.testing.assert_allclose(g, 2 * p)
    assert c0 == pytest.approx(2 * v @ v + 4 * kappa * (p @ v) + kappa**2 * h0)


# ----------------------------------------------------------------------------- rotor level
def rk4(x, rotor_speeds, dt):
    """One classical RK4 step of rigid_body.state_derivative (no re-orthonormalisation, no clipping)."""
    k1 = state_derivative(x, rotor_speeds, VEH)
    k2 = state_derivative(x + 0.5 * dt * k1, rotor_speeds, VEH)
    k3 = state_derivative(x + 0.5 * dt * k2, rotor_speeds, VEH)
    k4 = state_derivative(x + dt * k3, rotor_speeds, VEH)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def random_flight_state(rng, thrusts):
    """A tilted, rotating, moving Iris whose rotors spin at sqrt(f/k_f) (no motor lag: they stay there)."""
    R = random_rotation(rng, 0.6)
    x = np.zeros(22)
    x[0:3] = rng.uniform(-2, 2, 3)
    x[3:6] = rng.normal(size=3) * rng.uniform(0.1, 3.0)
    x[6:15] = R.reshape(9)
    x[15:18] = rng.normal(size=3) * 1.5
    x[18:22] = np.sqrt(thrusts / VEH.thrust_coefficient)
    return x


def offset_point(x, l):
    """q and q' of q = p + l R e3 from the state and the true kinematics (R' from state_derivative)."""
    R = x[6:15].reshape(3, 3)
    dx = state_derivative(x, x[18:22], VEH)
    dR = dx[6:15].reshape(3, 3)
    return x[0:3] + l * R[:, 2], dx[0:3] + l * dR[:, 2]


@SETTINGS
@given(seeds)
def test_offset_point_acceleration_matches_true_dynamics(seed):
    rng = np.random.default_rng(seed)
    f = rng.uniform(1.0, 8.0, 4)  # inside [0, f_max = 10.3 N]
    x = random_flight_state(rng, f)
    l = rng.uniform(0.05, 0.3)
    q, q_dot, a0, Gq = offset_point_dynamics(x, l, VEH)
    q_ref, qd_ref = offset_point(x, l)
    np.testing.assert_allclose(q, q_ref, atol=1e-13)
    np.testing.assert_allclose(q_dot, qd_ref, atol=1e-12)
    d = 1e-4
    xp, xm = rk4(x, x[18:22], d), rk4(x, x[18:22], -d)
    q_p, q_m = xp[0:3] + l * xp[6:15].reshape(3, 3)[:, 2], xm[0:3] + l * xm[6:15].reshape(3, 3)[:, 2]
    # Central differences: truncation d^2/6 |q''''| (measured: the error falls as d^2, 2.5e-4 at d = 1e-3 for
    # |Omega| ~ 2 rad/s, 2.5e-6 at 1e-4); round-off of the second difference 1e-16 |q| / d^2 ~ 1e-8.
    np.testing.assert_allclose((q_p - q_m) / (2 * d), q_dot, atol=1e-6)
    qdd_fd = (offset_point(xp, l)[1] - offset_point(xm, l)[1]) / (2 * d)
    qdd_fd2 = (q_p - 2 * q + q_m) / d**2
    np.testing.assert_allclose(a0 + Gq @ f, qdd_fd, atol=3e-5)
    np.testing.assert_allclose(a0 + Gq @ f, qdd_fd2, atol=1e-4)


def random_rotor_case(rng):
    """(f0, x, l, kappa, q, q'): nominal thrusts, a flight state spinning its rotors at them, an offset l,
    a class-K gain and the offset point's position and velocity."""
    f0 = rng.uniform(2.0, 7.0, 4)
    x = random_flight_state(rng, f0)
    l, kappa = rng.uniform(0.05, 0.3), rng.uniform(0.3, 3.0)
    return (f0, x, l, kappa, *offset_point(x, l))


def rotor_condition(x, l, kappa, h_of):
    """f -> h' + kappa h with the rotors at sqrt(f/k_f), h' by a central difference along the true dynamics;
    ``h_of(q, q', dt)`` is the barrier at the offset point dt after the state x."""
    def cond(f):
        xf = x.copy()
        xf[18:22] = np.sqrt(f / VEH.thrust_coefficient)
        d = 1e-5

        def h_at(dt):
            return h_of(*offset_point(rk4(xf, xf[18:22], dt), l), dt)

        return (h_at(d) - h_at(-d)) / (2 * d) + kappa * h_at(0.0)

    return cond


@SETTINGS
@given(seeds, st.sampled_from(["sphere", "cylinder-side", "cylinder-end"]))
@example(6389426, "cylinder-end")  # inside by the switch's lead: assumed away, not failed
def test_rotor_rows_are_the_linearised_cbf_condition(seed, geometry):
    rng = np.random.default_rng(seed)
    f0, x, l, kappa, q, q_dot = random_rotor_case(rng)
    t0, safe_extra = 0.0, 0.3
    shape, _, region = geometry.partition("-")
    ob = random_obstacle(rng, q, shape, region or "side")
    r_safe = ob.radius_m + safe_extra
    G, b, h, inside = rotor_rows(x, t0, pack([ob]), flat_filter(KIND_C3BF_ROTOR, kappa, safe_extra - l, l), VEH)
    pr, vr = ref_relative(q, q_dot, ob, t0, safe_extra)
    # as for the velocity rows: beyond an end but closing fast, q may count as beside and be inside (seed 6389426)
    assume(np.linalg.norm(pr) > r_safe)
    assert not inside[0]
    assert h[0] == pytest.approx(ref_h(pr, vr, r_safe), rel=1e-10, abs=1e-12)

    cond = rotor_condition(x, l, kappa, lambda qs, qds, dt: ref_h(*ref_relative(qs, qds, ob, t0 + dt, safe_extra),
                                                                   r_safe))
    check_row_is_linearisation(G[0], b[0], cond, f0, 4, atol=5e-5)


# ----------------------------------------------------------------------------- the cone as a set
@settings(max_examples=400, deadline=None)
@given(seeds)
def test_h_nonnegative_exactly_outside_the_collision_cone(seed):
    """Unsmoothed (eps = 0): h >= 0 iff the vehicle's velocity relative to the obstacle misses the cone.

    The cone: directions w = -v_rel = q' - c' within the half-angle asin(r/|p|) of p_rel; equivalently the
    straight relative path q + tau w, tau > 0, enters the ball of radius r (both tests computed here).
    Samples within 1e-9 of the boundary (|h| relative) are skipped.
    """
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.3, 1.5)
    p = unit(rng) * r * rng.uniform(1.01, 8.0)
    v = rng.normal(size=3) * rng.uniform(0.05, 4.0)
    h = collision_cone(p, v, r, 0.0)[0]
    if abs(h) <= 1e-9 * np.linalg.norm(p) * np.linalg.norm(v):
        return
    w = -v
    angle = np.arccos(np.clip(p @ w / (np.linalg.norm(p) * np.linalg.norm(w)), -1, 1))
    in_cone = angle < np.arcsin(r / np.linalg.norm(p))
    tau = max(p @ w / (w @ w), 0.0)  # closest approach along the relative ray
    ray_hits = np.linalg.norm(tau * w - p) < r
    assert in_cone == ray_hits
    assert (h >= 0) == (not in_cone)


@settings(max_examples=200, deadline=None)
@given(seeds)
def test_smoothing_only_enlarges_h_by_at_most_eps_s(seed):
    """With the filter's eps: h_exact <= h_eps <= h_exact + eps sqrt(|p|^2 - r^2)."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.3, 1.5)
    p = unit(rng) * r * rng.uniform(1.01, 8.0)
    v = rng.normal(size=3) * rng.uniform(0.0, 4.0)
    s = np.sqrt(p @ p - r * r)
    exact = p @ v + np.linalg.norm(v) * s
    h = collision_cone(p, v, r, EPS)[0]
    assert exact - 1e-12 <= h <= exact + EPS * s + 1e-12


@pytest.mark.parametrize("distance_m", [0.9, 1.5, 4.0])
def test_smoothed_cone_allows_head_on_closing_only_below_eps_s_over_r(distance_m):
    """The documented envelope (rows.py): head-on closing is allowed only at |v_rel| <= eps s / r."""
    r = 0.8
    p = np.array([distance_m, 0.0, 0.0])
    s = np.sqrt(distance_m**2 - r**2)
    bound = EPS * s / r
    closing = -p / distance_m  # v_rel pointing from the obstacle to the vehicle
    assert collision_cone(p, 0.99 * bound * closing, r, EPS)[0] > 0.0
    assert collision_cone(p, 1.01 * bound * closing, r, EPS)[0] < 0.0


def test_h_at_rest_beside_a_static_obstacle_is_the_smoothing_floor():
    """Vehicle at rest, obstacle static: h = eps sqrt(|p|^2 - r^2) (0 for the unsmoothed barrier).

    With the filter's eps = SMOOTHING_EPS_M_S this floor is eps * s, not ~0: stated, and checked exactly.
    """
    obs = [sphere([2.0, 0.5, 1.0], 0.5), cylinder([0.0, -1.5, 0.5], 0.4, 2.0), cylinder([0.0, 0.0, 3.5], 0.4, 2.0)]
    x = initial_state([0.0, 0.0, 1.0])
    _, _, h, inside = velocity_rows(x, 0.0, np.zeros(3), pack(obs), flat_filter(KIND_C3BF, 1.0, 0.3), KV_OVER_M)
    # sphere: |p| = |(2, 0.5, 0)|; side of the vertical cylinder: radial 1.5; top cylinder: its end face at
    # z = 2.5, the segment end 0.3 m lower (lengthened by the inflation) at z = 2.2
    dists = np.array([np.hypot(2.0, 0.5), 1.5, 1.2])
    radii = np.array([0.8, 0.7, 0.7])
    np.testing.assert_allclose(h, EPS * np.sqrt(dists**2 - radii**2), rtol=1e-12)
    assert not inside.any()
    # the unsmoothed barrier at an arbitrarily small relative speed tends to 0
    p = np.array([2.0, 0.5, 0.0])
    assert abs(collision_cone(p, np.array([1e-9, 0.0, 0.0]), 0.8, 0.0)[0]) < 1e-8


# ----------------------------------------------------------------------------- degenerate inputs
def rows_both_levels(x, obs, safe_extra=0.3):
    packed = pack(obs)
    out = []
    for kind in (KIND_C3BF, KIND_DISTANCE):
        out.append(velocity_rows(x, 0.0, np.zeros(3), packed, flat_filter(kind, 1.0, safe_extra), KV_OVER_M))
    out.append(rotor_rows(x, 0.0, packed, flat_filter(KIND_C3BF_ROTOR, 1.0, safe_extra, 0.0), VEH))
    return out


def assert_finite(rows):
    for G, b, h, _ in rows:
        assert np.all(np.isfinite(G)) and np.all(np.isfinite(b)) and np.all(np.isfinite(h))


def test_zero_relative_velocity_gives_finite_rows():
    """Vehicle moving with the obstacle (v_rel = 0 exactly): |v_rel| is smoothed, the rows stay finite."""
    vel = np.array([0.7, -0.2, 0.1])
    obs = [sphere([2.0, 0.0, 1.0], 0.5, vel), cylinder([0.0, 2.0, 1.0], 0.4, 2.0, velocity=vel)]
    x = initial_state([0.0, 0.0, 1.0], vel)
    rows = rows_both_levels(x, obs)
    assert_finite(rows)
    G, _, h, inside = rows[0]
    assert not inside.any()
    np.testing.assert_allclose(h, EPS * np.sqrt(np.array([2.0, 2.0]) ** 2 - np.array([0.8, 0.7]) ** 2), rtol=1e-12)
    # at v_rel = 0 dh/dv_rel = p_rel: the row forbids commanding towards the obstacle (u . p_rel <= ~0)
    np.testing.assert_allclose(G[0], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(G[1], [0.0, 1.0, 0.0], atol=1e-12)


@pytest.mark.parametrize("case", ["centre-at-vehicle", "on-cylinder-axis", "inside-sphere", "inside-cylinder-end"])
def test_inside_the_safe_radius_rows_are_finite_and_demand_separation(case):
    q = np.array([0.0, 0.0, 1.0])
    if case == "centre-at-vehicle":
        ob = sphere(q, 0.5)
    elif case == "on-cylinder-axis":
        ob = cylinder([0.0, 0.0, 0.0], 0.4, 4.0, axis=(0.0, 0.0, 1.0))
    elif case == "inside-sphere":
        ob = sphere([0.3, 0.2, 1.1], 0.5)
    else:  # beyond the top of a vertical cylinder, closer to its end centre than r + 0.3
        ob = cylinder([0.1, 0.0, 0.0], 0.4, 1.6)
    x = initial_state(q, [0.0, 0.0, 0.0])
    rows = rows_both_levels(x, [ob])
    assert_finite(rows)
    for _, _, h, inside in rows:
        assert inside[0]
        assert h[0] == pytest.approx(-ESCAPE_SPEED_M_S)  # at rest: separation rate 0 minus v_escape
    # velocity level: u = 0 (stay) violates the escape row; the separation direction satisfies it
    G, b, _, _ = rows[0]
    assert G[0] @ np.zeros(3) > b[0]
    away = -G[0] / np.linalg.norm(G[0])
    centre_point = q + ref_relative(q, np.zeros(3), ob, 0.0, 0.3)[0]  # nearest obstacle (axis) point
    if np.linalg.norm(centre_point - q) > 1e-9:  # a direction exists: the row points at the obstacle point
        toward = (centre_point - q) / np.linalg.norm(centre_point - q)
        np.testing.assert_allclose(G[0], toward, atol=1e-12)
    elif ob.shape == "cylinder":  # fallback direction perpendicular to the axis
        assert abs(G[0] @ ob.axis) < 1e-12
    # the required separation rate: G u <= b with b = -(m/k_v) k_e v_escape at rest, zero a_d,
    # k_e = max(kappa, ESCAPE_GAIN_1_S) the escape gain
    assert b[0] == pytest.approx(-max(1.0, ESCAPE_GAIN_1_S) * ESCAPE_SPEED_M_S / KV_OVER_M)
    assert G[0] @ (2.0 * away) <= b[0]
    # rotor level at hover: the hover thrusts violate the escape row too (no separation acceleration)
    Gr, br, _, _ = rows[2]
    assert Gr[0] @ iris().hover_thrusts_n > br[0]


# ----------------------------------------------------------------------------- obstacle validation
@pytest.mark.parametrize("axis", [(0.0, 0.0, 0.0), (np.nan, 0.0, 1.0), (np.inf, 0.0, 0.0), (1e-12, 0.0, 0.0)])
def test_degenerate_cylinder_axis_is_rejected(axis):
    with pytest.raises(ValueError, match="axis"):
        cylinder([0.0, 0.0, 0.0], 0.5, 2.0, axis=axis)
    with pytest.raises(ValueError, match="axis"):
        Obstacle("cylinder", [0.0, 0.0, 0.0], 0.5, axis=axis)


def test_cylinder_axis_is_normalised():
    ob = cylinder([0.0, 0.0, 0.0], 0.5, 2.0, axis=(0.0, 3.0, 4.0))
    np.testing.assert_allclose(ob.axis, [0.0, 0.6, 0.8])
