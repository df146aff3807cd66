"""Trajectory generators: minimum snap (checked against an independent KKT solve and OSQP), hover, Pegasus CSV."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import osqp
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly
from scipy import sparse
from scipy.linalg import null_space

from quadcbf.trajectories.base import Reference, Trajectory
from quadcbf.trajectories.csv_file import CsvTrajectory
from quadcbf.trajectories.hover import Hover
from quadcbf.trajectories.minsnap import (
    MIN_SEGMENT_DURATION_S,
    MinimumSnap,
    peak_acceleration_m_s2,
    peak_speed_m_s,
)

FIELDS = ("position", "velocity", "acceleration", "jerk", "snap", "yaw", "yaw_rate", "yaw_acceleration")


def random_problem(n_waypoints: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return rng.uniform(-4.0, 4.0, (n_waypoints, 3)), rng.uniform(0.5, 3.0, n_waypoints - 1)


def piece_derivatives(coeffs: np.ndarray, tau: float, max_order: int = 6) -> np.ndarray:
    """Derivatives 0..max_order of one segment's (3, 8) tau-power coefficients, via numpy.polynomial."""
    return np.array([[npoly.polyval(tau, npoly.polyder(c, q)) for c in coeffs] for q in range(max_order + 1)])


# ---------------------------------------------------------------------------------------------------
# Independent reference: generic equality-constrained QP over all coefficients, in a different basis
# (powers of s = tau / T on [0, 1]), Hessian by Gauss-Legendre quadrature, solved by the KKT system.
# ---------------------------------------------------------------------------------------------------


def _basis_derivative(r: int, s: float) -> np.ndarray:
    return np.array([npoly.Polynomial.basis(j).deriv(r)(s) if j >= r else 0.0 for j in range(8)])


def _unit_snap_hessian() -> np.ndarray:
    nodes, weights = np.polynomial.legendre.leggauss(8)
    s = 0.5 * (nodes + 1.0)
    B = np.array([_basis_derivative(4, si) for si in s])  # (nodes, 8)
    return 0.5 * (B.T * weights) @ B


def reference_qp(waypoints: np.ndarray, durations_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return (H, A, x): block Hessian, constraint matrix, optimum (m*8, 3) in the s-power basis."""
    m = len(durations_s)
    Hu = _unit_snap_hessian()
    H = np.zeros((8 * m, 8 * m))
    for i, T in enumerate(durations_s):
        H[8 * i : 8 * i + 8, 8 * i : 8 * i + 8] = Hu / T**7
    rows, rhs = [], []

    def add(row: np.ndarray, value: np.ndarray) -> None:
        rows.append(row)
        rhs.append(value)

    for i in range(m):  # every segment starts and ends on its waypoints
        for s, w in ((0.0, waypoints[i]), (1.0, waypoints[i + 1])):
            row = np.zeros(8 * m)
            row[8 * i : 8 * i + 8] = _basis_derivative(0, s)
            add(row, w)
    for r in (1, 2, 3):  # rest at both ends (rows scaled by T^r)
        for i, s in ((0, 0.0), (m - 1, 1.0)):
            row = np.zeros(8 * m)
            row[8 * i : 8 * i + 8] = _basis_derivative(r, s)
            add(row, np.zeros(3))
        for k in range(1, m):  # continuity of velocity, acceleration, jerk
            row = np.zeros(8 * m)
            row[8 * (k - 1) : 8 * k] = _basis_derivative(r, 1.0)
            row[8 * k : 8 * k + 8] = -_basis_derivative(r, 0.0) * (durations_s[k - 1] / durations_s[k]) ** r
            add(row, np.zeros(3))
    A, b = np.array(rows), np.array(rhs)
    kkt = np.block([[H, A.T], [A, np.zeros((len(A), len(A)))]])
    sol = np.linalg.lstsq(kkt, np.vstack([np.zeros((8 * m, 3)), b]), rcond=None)[0]
    return H, A, sol[: 8 * m]


def to_unit_basis(ms: MinimumSnap) -> np.ndarray:
    """Our tau-power coefficients as an (m*8, 3) vector in the s = tau/T power basis."""
    scaled = ms.coefficients * ms.durations_s[:, None, None] ** np.arange(8)
    return scaled.transpose(0, 2, 1).reshape(-1, 3)


# ---------------------------------------------------------------------------------------------------
# Minimum snap
# ---------------------------------------------------------------------------------------------------

CASES = [(2, 0), (3, 1), (5, 2), (10, 3), (10, 4), (5, 5)]


@pytest.mark.parametrize(("n", "seed"), CASES)
def test_min_snap_passes_waypoints_and_rests_at_ends(n: int, seed: int) -> None:
    wp, T = random_problem(n, seed)
    ms = MinimumSnap(wp, durations_s=T)
    assert isinstance(ms, Trajectory)
    np.testing.assert_allclose(ms.sample(ms.breaks_s).position, wp, rtol=0, atol=1e-9)
    for t in (0.0, ms.duration_s):
        ref = ms.sample(t)
        for field in ("velocity", "acceleration", "jerk"):
            np.testing.assert_allclose(getattr(ref, field), 0.0, atol=1e-9)
    assert ms.coefficients.shape == (n - 1, 3, 8)
    assert ms.breaks_s[0] == 0.0
    np.testing.assert_allclose(ms.duration_s, T.sum(), rtol=1e-15)


@pytest.mark.parametrize(("n", "seed"), CASES)
def test_min_snap_continuous_through_pop(n: int, seed: int) -> None:
    wp, T = random_problem(n, seed)
    ms = MinimumSnap(wp, durations_s=T)
    scale = np.abs(np.stack([piece_derivatives(c, 0.0) for c in ms.coefficients])).max(axis=(0, 2)) + 1e-300
    for i in range(ms.n_segments - 1):
        left = piece_derivatives(ms.coefficients[i], ms.durations_s[i])  # limit from the left
        right = piece_derivatives(ms.coefficients[i + 1], 0.0)  # limit from the right
        assert np.all(np.abs(left - right).max(axis=1) <= 1e-9 * scale), (i, left - right)
        # sample() just left of the break agrees with the left limit to first order
        d = ms.derivatives(ms.breaks_s[i + 1] - 1e-10)
        np.testing.assert_allclose(d, left[:5], rtol=0, atol=1e-6 * scale.max())


def test_snap_steps_at_the_ends_by_the_closed_form() -> None:
    """Documented in minsnap.py: v, a, j clamped at the ends, snap not (degree 7 has no room for it).

    Ground truth for one segment: L (35 s^4 - 84 s^5 + 70 s^6 - 20 s^7), s = t / T, whose fourth
    derivative at s = 0 and 1 is +-840 L / T^4. The Section VI mission: 17.9 m/s^4 at both ends.
    """
    p0, p1 = np.array([0.0, 0.0, 1.0]), np.array([6.0, 1.5, 1.2])
    ms = MinimumSnap([p0, p1], speed_m_s=1.5)
    L = float(np.linalg.norm(p1 - p0))
    T_s = ms.duration_s
    assert T_s == pytest.approx(L / 1.5, rel=1e-15)
    unit = (p1 - p0) / L
    step = 840.0 * L / T_s**4
    assert step == pytest.approx(17.948, abs=1e-3)
    for t, sign in ((0.0, 1.0), (T_s, -1.0)):
        ref = ms.sample(t)
        np.testing.assert_allclose(ref.snap, sign * step * unit, rtol=1e-9)
        for field in ("velocity", "acceleration", "jerk"):
            np.testing.assert_allclose(getattr(ref, field), 0.0, atol=1e-9)
    for t in (-1e-9, T_s + 1e-9):  # held at rest outside: snap 0, so it steps there
        assert np.all(ms.sample(t).snap == 0.0)
    # the ends carry the largest snap of the flight
    dense = np.linalg.norm(ms.sample(np.linspace(0.0, T_s, 4001)).snap, axis=1)
    assert dense.max() == pytest.approx(step, rel=1e-9)
    # several segments: still rest (v, a, j = 0) at the ends, snap not zero there, C6 at the waypoints
    wp, durations = random_problem(5, 2)
    multi = MinimumSnap(wp, durations_s=durations)
    for t in (0.0, multi.duration_s):
        d = multi.derivatives(t)
        np.testing.assert_allclose(d[1:4], 0.0, atol=1e-9)
        assert np.linalg.norm(d[4]) > 0.1
    for i in range(multi.n_segments - 1):
        left = piece_derivatives(multi.coefficients[i], multi.durations_s[i])
        right = piece_derivatives(multi.coefficients[i + 1], 0.0)
        assert np.all(np.abs(left - right) <= 1e-9 * np.abs(right).max(axis=1, keepdims=True)), (i, left - right)


@settings(max_examples=25, deadline=None)
@given(
    st.integers(min_value=2, max_value=8).flatmap(
        lambda n: st.tuples(
            st.lists(st.lists(st.floats(-20, 20), min_size=3, max_size=3), min_size=n, max_size=n),
            st.lists(st.floats(0.2, 6.0), min_size=n - 1, max_size=n - 1),
        )
    )
)
def test_min_snap_property(problem: tuple[list[list[float]], list[float]]) -> None:
    wp, T = np.array(problem[0]), np.array(problem[1])
    if np.any(np.linalg.norm(np.diff(wp, axis=0), axis=1) < 1e-3):
        return
    ms = MinimumSnap(wp, durations_s=T)
    # Waypoint k is sampled on segment min(k, m - 1) at tau = 0 (or T at the last one). Horner's rounding
    # error is at most about 2 * 7 * eps * sum_k |c_k| tau^k, which for 20 m jumps in 0.2 s segments
    # followed by a long one reaches 1e7 * eps (a hypothesis-found case: 1.04e-9 m, 0.44 of that bound).
    seg = np.minimum(np.arange(len(wp)), ms.n_segments - 1)
    tau = ms.breaks_s - ms.breaks_s[seg]
    terms = np.abs(ms.coefficients[seg]) * tau[:, None, None] ** np.arange(8)  # (n, 3, 8)
    horner_bound = 16 * np.finfo(float).eps * terms.sum(axis=2)
    err = np.abs(ms.sample(ms.breaks_s).position - wp)
    assert np.all(err <= np.maximum(1e-9, horner_bound)), (err, horner_bound)
    for i in range(ms.n_segments - 1):
        left = piece_derivatives(ms.coefficients[i], T[i], 4)
        right = piece_derivatives(ms.coefficients[i + 1], 0.0, 4)
        np.testing.assert_allclose(left, right, rtol=1e-7, atol=1e-7 * (np.abs(right).max() + 1.0))


@pytest.mark.parametrize(("n", "seed"), CASES)
def test_snap_cost_matches_independent_qp(n: int, seed: int) -> None:
    wp, T = random_problem(n, seed)
    ms = MinimumSnap(wp, durations_s=T)
    H, _, x_ref = reference_qp(wp, T)
    cost_ref = float(np.einsum("ia,ij,ja->", x_ref, H, x_ref))
    assert ms.snap_cost() == pytest.approx(cost_ref, rel=1e-6)
    # same curve, not just the same cost
    x_ours = to_unit_basis(ms)
    np.testing.assert_allclose(x_ours, x_ref, rtol=0, atol=1e-6 * np.abs(x_ref).max())
    # the cost is also the quadrature of the sampled snap (Gauss-Legendre, exact for degree 6)
    nodes, weights = np.polynomial.legendre.leggauss(6)
    quad = 0.0
    for i, Ti in enumerate(ms.durations_s):
        snap = ms.sample(ms.breaks_s[i] + 0.5 * Ti * (nodes + 1.0)).snap
        quad += 0.5 * Ti * float(weights @ np.sum(snap**2, axis=1))
    assert ms.snap_cost() == pytest.approx(quad, rel=1e-9)


def osqp_min_snap(H: np.ndarray, A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """The reference problem solved by OSQP, an off-the-shelf QP solver: one QP per axis (they decouple).

    eps 1e-7 with polishing: ADMM finds the active set (here every row, all equalities) and polishing then
    solves that reduced KKT system with iterative refinement. Returns x (m*8, 3) and (status, polish status)
    per axis. rho starts at 1 and is adapted every 25 iterations: OSQP's default interval (0) times the
    adaptation by the wall clock, so its iterates depend on the machine's load, and from its default rho
    (0.1) OSQP 1.1.3 left one axis of the (5, 2) and (20, 6) cases "solved inaccurate" at the iteration cap.
    """
    P = sparse.csc_matrix(np.triu(2.0 * H))  # OSQP minimises 1/2 x'Px + q'x, upper triangle of P
    legacy = osqp.__version__.startswith("0.")
    polish = {"polish": True} if legacy else {"polishing": True}
    x, status = np.zeros((H.shape[0], 3)), []
    for axis in range(3):
        solver = osqp.OSQP()
        solver.setup(P=P, q=np.zeros(H.shape[0]), A=sparse.csc_matrix(A), l=b[:, axis], u=b[:, axis],
                     eps_abs=1e-7, eps_rel=1e-7, max_iter=100_000, polish_refine_iter=50, verbose=False,
                     rho=1.0, adaptive_rho_interval=25,
                     **polish)
        result = solver.solve() if legacy else solver.solve(raise_error=False)  # status asserted below
        x[:, axis] = result.x
        status.append((int(result.info.status_val), int(result.info.status_polish)))
    return x, status


@pytest.mark.parametrize(("n", "seed"), [*CASES, (20, 6)])
def test_snap_cost_matches_osqp(n: int, seed: int) -> None:
    """The issue's check: the same QP (all coefficients, equality constraints) handed to OSQP."""
    wp, T = random_problem(n, seed)
    ms = MinimumSnap(wp, durations_s=T)
    H, A, x_ref = reference_qp(wp, T)
    b = A @ x_ref  # waypoints, rest and continuity right-hand sides (x_ref is feasible to ~1e-12)
    x_osqp, status = osqp_min_snap(H, A, b)
    assert status == [(1, 1)] * 3  # solved, and polished (the active set was identified)
    cost_osqp = float(np.einsum("ia,ij,ja->", x_osqp, H, x_osqp))
    assert ms.snap_cost() == pytest.approx(cost_osqp, rel=1e-6)  # measured: within 1.5e-10 on these cases
    np.testing.assert_allclose(to_unit_basis(ms), x_osqp, rtol=0, atol=1e-6 * np.abs(x_osqp).max())


@pytest.mark.parametrize(("n", "seed"), [(3, 7), (5, 8), (10, 9)])
def test_min_snap_is_optimal_along_feasible_directions(n: int, seed: int) -> None:
    wp, T = random_problem(n, seed)
    ms = MinimumSnap(wp, durations_s=T)
    H, A, x_ref = reference_qp(wp, T)
    x = to_unit_basis(ms)
    b = A @ x_ref
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-8)  # ours is feasible for the reference
    N = null_space(A)
    assert N.shape[1] == 3 * (n - 2)  # free v, a, j at each interior waypoint
    grad = 2.0 * H @ x
    assert np.abs(N.T @ grad).max() <= 1e-7 * np.abs(grad).max()  # stationary on the feasible set
    cost = float(np.einsum("ia,ij,ja->", x, H, x))
    rng = np.random.default_rng(seed)
    for _ in range(10):
        direction = N @ rng.normal(size=(N.shape[1], 3))
        for eps in (1e-3, 1e-1):
            y = x + eps * direction
            assert float(np.einsum("ia,ij,ja->", y, H, y)) > cost


def test_speed_based_durations() -> None:
    wp = np.array([[0.0, 0.0, 1.0], [4.0, 0.0, 1.0], [4.0, 3.0, 1.0], [4.0, 3.0, 1.2]])
    ms = MinimumSnap(wp, speed_m_s=2.0)
    np.testing.assert_allclose(ms.durations_s, [2.0, 1.5, MIN_SEGMENT_DURATION_S])  # 0.1 s floored
    np.testing.assert_allclose(ms.breaks_s, [0.0, 2.0, 3.5, 4.0])
    assert ms.duration_s == pytest.approx(4.0)
    short = MinimumSnap(wp, speed_m_s=2.0, min_segment_s=0.05)
    np.testing.assert_allclose(short.durations_s, [2.0, 1.5, 0.1])


def test_given_durations_sum_to_duration() -> None:
    wp, T = random_problem(6, 11)
    ms = MinimumSnap(wp, durations_s=T)
    np.testing.assert_allclose(ms.durations_s, T)
    np.testing.assert_allclose(ms.breaks_s, np.concatenate([[0.0], np.cumsum(T)]))
    assert ms.duration_s == pytest.approx(T.sum(), rel=1e-15)


def test_single_segment_peak_speed_is_35_over_16_average() -> None:
    ms = MinimumSnap([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0]], durations_s=[2.0])  # 5 m in 2 s
    assert ms.sample(1.0).velocity == pytest.approx(np.array([0.6, 0.8, 0.0]) * 2.5 * 35 / 16)
    assert ms.peak_speed_m_s() == pytest.approx(2.5 * 35 / 16, rel=1e-6)


def test_vectorised_sample_equals_scalar_sample() -> None:
    wp, T = random_problem(5, 12)
    ms = MinimumSnap(wp, durations_s=T, yaw_rad=0.7)
    ts = np.concatenate([[-1.0, 0.0], np.linspace(0.0, ms.duration_s, 37), ms.breaks_s, [ms.duration_s + 2]])
    vec = ms.sample(ts)
    assert vec.position.shape == (ts.size, 3) and vec.yaw.shape == (ts.size,)
    for k, t in enumerate(ts):
        one = ms.sample(float(t))
        assert one.position.shape == (3,) and isinstance(one.yaw, float)
        for field in FIELDS:
            np.testing.assert_array_equal(np.asarray(getattr(one, field)), np.asarray(getattr(vec, field))[k])
    assert vec.yaw[0] == 0.7 and np.all(vec.yaw_rate == 0.0) and np.all(vec.yaw_acceleration == 0.0)


def test_min_snap_holds_outside_its_interval() -> None:
    wp, T = random_problem(4, 13)
    ms = MinimumSnap(wp, durations_s=T)
    before, after = ms.sample(np.array([-5.0, -1e-9])), ms.sample(np.array([ms.duration_s + 1e-9, 1e6]))
    np.testing.assert_allclose(before.position, np.tile(wp[0], (2, 1)), atol=1e-12)
    np.testing.assert_allclose(after.position, np.tile(wp[-1], (2, 1)), atol=1e-9)
    for ref in (before, after):
        for field in ("velocity", "acceleration", "jerk", "snap"):
            assert np.all(getattr(ref, field) == 0.0)


def aggressive_loop(speed_m_s: float = 3.0) -> MinimumSnap:
    """A closed 8 m square loop at 1-2 m altitude; peak speed about 2.15x ``speed_m_s``."""
    wp = [(0, 0, 1), (8, 0, 2), (8, 8, 1), (0, 8, 2), (0, 0, 1)]
    return MinimumSnap(wp, speed_m_s=speed_m_s)


def test_aggressive_trajectory_reaches_5_m_s() -> None:
    ms = aggressive_loop(3.0)
    peak = ms.peak_speed_m_s()
    assert 6.0 < peak < 7.0
    assert peak_speed_m_s(ms, n_samples=20001) == pytest.approx(peak, rel=1e-4)
    assert peak_acceleration_m_s2(ms) > 5.0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"waypoints": [[0, 0, 0]], "speed_m_s": 1.0}, "at least 2 waypoints"),
        ({"waypoints": [[0, 0], [1, 1]], "speed_m_s": 1.0}, r"shape \(n, 3\)"),
        ({"waypoints": [0, 0, 0], "speed_m_s": 1.0}, r"shape \(n, 3\)"),
        ({"waypoints": [[0, 0, 0], [1, np.nan, 0]], "speed_m_s": 1.0}, "NaN or inf"),
        ({"waypoints": [[0, 0, 0], [np.inf, 1, 0]], "speed_m_s": 1.0}, "NaN or inf"),
        (
            {"waypoints": [[0, 0, 0], [1, 0, 0], [1, 0, 1e-7]], "speed_m_s": 1.0},
            "waypoints 1 and 2 are closer than 1e-06 m",
        ),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]]}, "exactly one of durations_s or speed_m_s"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]], "durations_s": [1.0], "speed_m_s": 1.0}, "exactly one"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]], "speed_m_s": 0.0}, "speed_m_s must be finite and > 0"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]], "speed_m_s": -2.0}, "speed_m_s must be finite and > 0"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]], "durations_s": [0.0]}, "durations_s must be finite and > 0"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0], [2, 0, 0]], "durations_s": [1.0, -1.0]}, "finite and > 0"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0], [2, 0, 0]], "durations_s": [1.0]}, "one entry per segment"),
        ({"waypoints": [[0, 0, 0], [1, 0, 0]], "durations_s": [1.0], "yaw_rad": np.nan}, "yaw_rad"),
    ],
)
def test_min_snap_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        MinimumSnap(**kwargs)


# ---------------------------------------------------------------------------------------------------
# Hover
# ---------------------------------------------------------------------------------------------------


def test_hover_is_constant() -> None:
    hv = Hover([1.0, -2.0, 3.0], duration_s=4.0, yaw_rad=0.3)
    assert isinstance(hv, Trajectory) and hv.duration_s == 4.0
    one = hv.sample(2.0)
    np.testing.assert_array_equal(one.position, [1.0, -2.0, 3.0])
    assert one.yaw == 0.3 and one.yaw_rate == 0.0 and one.yaw_acceleration == 0.0
    many = hv.sample(np.array([-1.0, 0.0, 2.0, 10.0]))
    np.testing.assert_array_equal(many.position, np.tile([1.0, -2.0, 3.0], (4, 1)))
    for field in ("velocity", "acceleration", "jerk", "snap"):
        assert np.all(getattr(one, field) == 0.0) and getattr(many, field).shape == (4, 3)
        assert np.all(getattr(many, field) == 0.0)
    np.testing.assert_array_equal(many.yaw, np.full(4, 0.3))
    with pytest.raises(ValueError, match="shape"):
        Hover([0.0, 0.0], 1.0)
    with pytest.raises(ValueError, match="duration_s"):
        Hover([0.0, 0.0, 0.0], -1.0)


# ---------------------------------------------------------------------------------------------------
# Pegasus CSV
# ---------------------------------------------------------------------------------------------------


def tabulate(ms: MinimumSnap, dt_s: float) -> CsvTrajectory:
    t = np.linspace(0.0, ms.duration_s, round(ms.duration_s / dt_s) + 1)
    ref = ms.sample(t)
    yaw = np.full(t.size, ms.yaw_rad)
    return CsvTrajectory(t, ref.position, ref.velocity, ref.acceleration, ref.jerk, yaw, np.zeros(t.size))


def test_csv_round_trip_descending(tmp_path: Path) -> None:
    ms = aggressive_loop(3.0)
    table = tabulate(ms, 0.02)
    path = tmp_path / "loop.csv"
    table.to_file(path)  # descending, as Pegasus stores them
    raw = np.loadtxt(path, delimiter=",")
    assert raw.shape == (table.times_s.size, 15) and np.all(np.diff(raw[:, 0]) < 0)

    back = CsvTrajectory.from_file(path)
    assert back.source == str(path)
    np.testing.assert_array_equal(back.times_s, table.times_s)
    ref = back.sample(back.times_s)
    np.testing.assert_array_equal(ref.position, ms.sample(back.times_s).position)  # exact at the samples
    np.testing.assert_array_equal(ref.jerk, table.jerks)

    # between samples: linear interpolation error <= h^2/8 max|p''| per axis
    h = np.diff(back.times_s)
    mid = back.times_s[:-1] + 0.5 * h
    dense = ms.sample(np.linspace(0.0, ms.duration_s, 20001))
    bound = h.max() ** 2 / 8.0 * np.abs(dense.acceleration).max(axis=0)
    err = np.abs(back.sample(mid).position - ms.sample(mid).position).max(axis=0)
    assert np.all(err <= bound * (1 + 1e-9)) and np.all(err > 0.05 * bound)

    # snap: piecewise-constant slope of the jerk column, close to the true snap mid-interval
    expected = np.diff(table.jerks, axis=0) / h[:, None]
    np.testing.assert_allclose(back.sample(mid).snap, expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(expected, ms.sample(mid).snap, atol=0.01 * np.abs(dense.snap).max())


def test_csv_ascending_and_descending_read_the_same(tmp_path: Path) -> None:
    table = tabulate(MinimumSnap([[0, 0, 1], [2, 1, 1], [3, 3, 2]], speed_m_s=1.5, yaw_rad=1.0), 0.05)
    table.to_file(tmp_path / "down.csv", descending=True)
    table.to_file(tmp_path / "up.csv", descending=False)
    down, up = CsvTrajectory.from_file(tmp_path / "down.csv"), CsvTrajectory.from_file(tmp_path / "up.csv")
    t = np.linspace(-0.5, table.duration_s + 0.5, 101)
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(down.sample(t), field), getattr(up.sample(t), field))
    assert down.sample(1.0).yaw == pytest.approx(1.0)


def test_csv_time_is_shifted_to_zero_and_held_outside(tmp_path: Path) -> None:
    rows = np.zeros((3, 15))
    rows[:, 0] = [7.0, 6.0, 5.0]  # descending, starting at 5 s
    rows[:, 1] = [2.0, 1.0, 0.0]  # x
    rows[:, 4] = 1.0  # vx
    rows[:, 10] = [4.0, 2.0, 0.0]  # jx: slope 2 m/s^4
    rows[:, 14] = [0.5, 0.0, 0.0]  # yaw rate
    path = tmp_path / "shifted.csv"
    np.savetxt(path, rows, delimiter=",")
    tr = CsvTrajectory.from_file(path)
    assert tr.time_offset_s == 5.0 and tr.duration_s == 2.0
    np.testing.assert_array_equal(tr.times_s, [0.0, 1.0, 2.0])
    ref = tr.sample(0.25)
    assert ref.position == pytest.approx([0.25, 0.0, 0.0]) and ref.snap == pytest.approx([2.0, 0.0, 0.0])
    assert ref.yaw_acceleration == 0.0 and tr.sample(1.5).yaw_acceleration == pytest.approx(0.5)
    out = tr.sample(np.array([-1.0, 3.0]))
    np.testing.assert_array_equal(out.position, [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    assert np.all(out.velocity == 0.0) and np.all(out.snap == 0.0) and np.all(out.yaw_rate == 0.0)


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


ROW = ",".join(["0"] * 15)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (f"1,{ROW[2:]}\n0,1,2\n", r"line 2 has 3 columns, expected 15"),
        (f"1,{ROW[2:]}\n{ROW},0\n", r"line 2 has 16 columns"),
        (f"1,{ROW[2:]}\n0,nan,{ROW[4:]}\n", r"line 2 contains NaN"),
        (f"2,{ROW[2:]}\n1,{ROW[2:]}\n1,{ROW[2:]}\n", r"duplicate time t = 1.0 s at line 3 \(same as line 2"),
        (f"0,{ROW[2:]}\n2,{ROW[2:]}\n1,{ROW[2:]}\n", r"not monotonic at line 3"),
        (f"{ROW}\n", r"at least 2 rows, found 1"),
        (f"1,{ROW[2:]}\n0,x,{ROW[4:]}\n", r"line 2 is not numeric"),
    ],
)
def test_csv_errors_name_the_file(tmp_path: Path, text: str, match: str) -> None:
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError, match=match) as info:
        CsvTrajectory.from_file(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # blank lines make file lines differ from row indices: the message names the file's line
        (f"\n2,{ROW[2:]}\n\n1,nan,{ROW[4:]}\n0,{ROW[2:]}\n", "line 4 contains NaN or inf"),
        (f"\n2,{ROW[2:]}\n\n1,{ROW[2:]}\n\n1,{ROW[2:]}\n", "duplicate time t = 1.0 s at line 6 (same as line 4)"),
        (f"0,{ROW[2:]}\n\n2,{ROW[2:]}\n1,{ROW[2:]}\n", "times are not monotonic at line 4 (t = 2.0 s then 1.0 s)"),
    ],
)
def test_csv_errors_give_the_exact_file_line(tmp_path: Path, text: str, message: str) -> None:
    path = _write(tmp_path / "bad.csv", text)
    with pytest.raises(ValueError) as info:
        CsvTrajectory.from_file(path)
    assert str(info.value) == f"{path}: {message}"


def test_csv_unreadable_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.csv"
    with pytest.raises(ValueError, match="cannot read") as info:
        CsvTrajectory.from_file(missing)
    assert str(missing) in str(info.value)


def test_csv_array_constructor_validates() -> None:
    t, z3 = np.array([0.0, 1.0]), np.zeros((2, 3))
    with pytest.raises(ValueError, match=r"positions must have shape \(2, 3\)"):
        CsvTrajectory(t, np.zeros((3, 3)), z3, z3, z3, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match="row 1 contains NaN"):
        CsvTrajectory(t, z3, z3, z3, z3, np.array([0.0, np.nan]), np.zeros(2))
    with pytest.raises(ValueError, match="duplicate time"):
        CsvTrajectory(np.zeros(2), z3, z3, z3, z3, np.zeros(2), np.zeros(2))
    with pytest.raises(ValueError, match=r"^src: b contains NaN or inf$"):
        CsvTrajectory(t, z3, z3, z3, z3, np.array([0.0, np.nan]), np.zeros(2), source="src", row_names=["a", "b"])
    with pytest.raises(ValueError, match=r"row_names must have one entry per row \(2\), got 1"):
        CsvTrajectory(t, z3, z3, z3, z3, np.zeros(2), np.zeros(2), row_names=["a"])
    p = np.array([[1.0, 0, 0], [0, 0, 0]])
    desc = CsvTrajectory(t[::-1] + 3.0, p, z3, z3, z3, np.zeros(2), np.zeros(2))
    assert desc.time_offset_s == 3.0 and desc.sample(0.0).position[0] == 0.0


def test_sample_returns_reference_type() -> None:
    for tr in (Hover([0, 0, 1], 1.0), MinimumSnap([[0, 0, 0], [1, 1, 1]], durations_s=[1.0])):
        assert isinstance(tr.sample(0.5), Reference)


def test_taylor_check_of_snap_against_position() -> None:
    """Snap from sample() is the 4th derivative of position (finite differences, independent of Horner)."""
    ms = aggressive_loop(3.0)
    h = 1e-2
    t0 = 0.37 * ms.duration_s
    p = ms.sample(t0 + h * np.arange(-2, 3)).position
    fd4 = (p[0] - 4 * p[1] + 6 * p[2] - 4 * p[3] + p[4]) / h**4
    np.testing.assert_allclose(fd4, ms.sample(t0).snap, rtol=1e-3, atol=1e-3 * np.abs(fd4).max())


def test_csv_vectorised_sample_equals_scalar_sample() -> None:
    table = tabulate(MinimumSnap([[0, 0, 1], [2, 1, 1], [3, 3, 2]], speed_m_s=1.5, yaw_rad=-0.4), 0.1)
    assert isinstance(table, Trajectory)
    end = table.duration_s
    ts = np.concatenate([[-1.0], np.linspace(0.0, end, 29), table.times_s, [end, end + 1]])
    vec = table.sample(ts)
    for k, t in enumerate(ts):
        one = table.sample(float(t))
        assert one.position.shape == (3,) and isinstance(one.yaw_acceleration, float)
        for field in FIELDS:
            np.testing.assert_array_equal(np.asarray(getattr(one, field)), np.asarray(getattr(vec, field))[k])


def test_minsnap_reference_table_is_the_sampled_table_bit_for_bit() -> None:
    """The compiled table (MinimumSnap.reference_into) against the table copied from sample(), entry by entry
    as bits, on random multi-segment trajectories and times before, inside and after them."""
    from quadcbf.control.geometric import REF_WIDTH, reference_table

    rng = np.random.default_rng(7)
    for n in range(40):
        wp = rng.uniform(-5.0, 5.0, (int(rng.integers(2, 7)), 3))
        traj = MinimumSnap(wp, speed_m_s=float(rng.uniform(0.5, 3.0)), yaw_rad=float(rng.uniform(-3.0, 3.0)))
        times = np.arange(int((traj.duration_s + 1.0) * 200)) / 200 - 0.5 * (n % 2)
        ref = traj.sample(times)
        expected = np.column_stack([ref.position, ref.velocity, ref.acceleration, ref.jerk, ref.snap, ref.yaw,
                                    ref.yaw_rate, ref.yaw_acceleration])
        table = reference_table(traj, times)
        assert table.shape == (len(times), REF_WIDTH)
        assert np.array_equal(table.view(np.int64), expected.view(np.int64))


@pytest.mark.parametrize("kind", ["minsnap", "csv", "hover"])
def test_the_flight_loops_reference_is_the_table_bit_for_bit(kind) -> None:
    """The loop samples a trajectory's pieces at each tick's time k / control_hz; its logged reference is
    reference_table at the control ticks, bit for bit, also past the trajectory's end (held at rest)."""
    from quadcbf.control.geometric import reference_table
    from quadcbf.safety.config import SafetyConfig
    from quadcbf.scenarios.model import Scenario
    from quadcbf.simulation.inputs import control_times
    from quadcbf.simulation.runner import simulate
    from quadcbf.vehicle import iris

    ms = MinimumSnap(np.array([[0.0, 0.0, 1.0], [1.5, 0.5, 1.2], [3.0, -0.5, 1.0]]), speed_m_s=1.2, yaw_rad=0.4)
    trajectory = {"minsnap": ms, "csv": tabulate(ms, 0.01), "hover": Hover(np.array([0.2, 0.1, 1.0]), 2.0, 0.3)}[kind]
    start = np.asarray(trajectory.sample(0.0).position, dtype=float).reshape(3)
    scenario = Scenario(name=kind, duration_s=trajectory.duration_s + 0.7, vehicle=iris(), vehicle_radius_m=0.2,
                        trajectory=trajectory, initial_position_m=start, control_hz=300.0, physics_hz=900.0,
                        safety=SafetyConfig(filter="none"))
    log = simulate(scenario)
    table = reference_table(trajectory, control_times(scenario))
    assert np.array_equal(log.reference.view(np.int64), table.view(np.int64))
