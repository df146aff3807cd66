"""The safety filter's projection QP: active-set solver against quadprog, OSQP, KKT and edge cases."""

from __future__ import annotations

import numpy as np
import pytest
import quadprog
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from numba import njit
from scipy.optimize import linprog, nnls

from quadcbf.safety.qp import STATUS_RELAXED, STATUS_SOLVED, solve_projection_qp
from quadcbf.safety.qp_solvers import (
    DEFAULT_SLACK_WEIGHT,
    ActiveSetSolver,
    OsqpSolver,
    ProjectionSolver,
    make_solver,
)

W = DEFAULT_SLACK_WEIGHT
SETTINGS = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def solve(x_nom, G, b, lo, hi, w=W):
    n = len(x_nom)
    G = np.asarray(G, dtype=float).reshape(-1, n)
    x, status, slack = solve_projection_qp(np.asarray(x_nom, float), G, np.asarray(b, float),
                                           np.asarray(lo, float), np.asarray(hi, float), w)
    return x, int(status), float(slack)


# ----------------------------------------------------------------------------- problem generator
def make_problem(n: int, m: int, seed: int, dup: bool, near: bool, box_has_nom: bool, feasible_pt: bool):
    """Random rows of mixed scale, optionally duplicated / near-parallel, and a random box."""
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(m, n)) * 10.0 ** rng.uniform(-2, 2, size=(m, 1))
    lo = -rng.uniform(0.5, 3.0, n)
    hi = rng.uniform(0.5, 3.0, n)
    xf = rng.uniform(lo, hi)
    margin = rng.uniform(0.0 if feasible_pt else -0.8, 1.5, m) * np.linalg.norm(G, axis=1)
    b = G @ xf + margin
    if m >= 2 and dup:  # exact duplicate (positively rescaled) of row 0
        c = 10.0 ** rng.uniform(-1, 1)
        G[1], b[1] = c * G[0], c * b[0]
    if m >= 3 and near:  # row 2 nearly parallel to row 0, slightly different offset
        G[2] = G[0] + 1e-5 * np.linalg.norm(G[0]) * rng.normal(size=n)
        b[2] = b[0] + 1e-3 * rng.normal() * np.linalg.norm(G[0])
    x_nom = rng.uniform(lo, hi) if box_has_nom else rng.normal(size=n) * 4.0
    return x_nom, G, b, lo, hi


def max_margin(G, b, lo, hi) -> float:
    """Largest t with G_i x + t |G_i| <= b_i inside the box (t capped at 1): > 0 iff strictly feasible."""
    m, n = G.shape
    if m == 0:
        return 1.0
    A = np.hstack([G, np.linalg.norm(G, axis=1)[:, None]])
    c = np.zeros(n + 1)
    c[-1] = -1.0
    res = linprog(c, A_ub=A, b_ub=b, bounds=[*zip(lo, hi, strict=True), (None, 1.0)], method="highs")
    assert res.status == 0
    return float(res.x[-1])


problems = st.builds(
    make_problem,
    n=st.sampled_from([3, 4]),
    m=st.integers(0, 8),
    seed=st.integers(0, 2**32 - 1),
    dup=st.booleans(),
    near=st.booleans(),
    box_has_nom=st.booleans(),
    feasible_pt=st.booleans(),
)


# ----------------------------------------------------------------------------- references
def quadprog_projection(x_nom, C, d, lo, hi):
    """min |y - x_nom|^2 s.t. C y <= d, lo <= y <= hi, with quadprog's C^T y >= b convention."""
    nv = len(x_nom)
    # quadprog can cycle forever on exactly duplicated rows: keep the tightest of each parallel group
    # (and drop zero rows, which callers only pass with d >= 0).
    nrm = np.linalg.norm(C, axis=1)
    keep = nrm > 0
    C, d = C[keep] / nrm[keep, None], np.asarray(d, float)[keep] / nrm[keep]
    dup = np.zeros(len(d), dtype=bool)
    for i in range(len(d)):
        for j in range(i):
            if not dup[j] and C[i] @ C[j] > 1 - 1e-12:
                dup[i if d[i] >= d[j] else j] = True
                if dup[i]:
                    break
    C, d = C[~dup], d[~dup]
    I = np.eye(nv)
    fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
    Ct = np.vstack([-C, I[fin_lo], -I[fin_hi]]).T
    bq = np.concatenate([-d, lo[fin_lo], -hi[fin_hi]])
    return quadprog.solve_qp(I, np.asarray(x_nom, float), Ct, bq, 0)[0]


def relaxed_reference(x_nom, G, b, lo, hi, w=W):
    """The slack-relaxed problem in (x, sqrt(w) s) solved by quadprog: returns (x, s)."""
    m, n = G.shape
    C = np.hstack([G, np.full((m, 1), -1.0 / np.sqrt(w))])
    y = quadprog_projection(np.append(x_nom, 0.0), C, b, np.append(lo, 0.0), np.append(hi, np.inf))
    return y[:n], y[n] / np.sqrt(w)


def assert_kkt(x_nom, G, b, lo, hi, x, tol=1e-7):
    """x_nom - x must be a nonnegative combination of the unit normals of the rows active at x."""
    n = len(x)
    nrm = np.linalg.norm(G, axis=1)
    keep = nrm > 0
    U = G[keep] / nrm[keep, None]
    res = U @ x - b[keep] / nrm[keep]
    normals = [U[i] for i in range(len(U)) if res[i] > -1e-8 * (1 + np.abs(x).max())]
    normals += [np.eye(n)[j] for j in range(n) if x[j] >= hi[j] - 1e-12]
    normals += [-np.eye(n)[j] for j in range(n) if x[j] <= lo[j] + 1e-12]
    g = x_nom - x
    if not normals:
        assert np.linalg.norm(g) <= tol
        return
    _, rnorm = nnls(np.array(normals).T, g)
    assert rnorm <= tol * (1 + np.linalg.norm(g))


def scaled_violation(G, b, x) -> float:
    nrm = np.linalg.norm(G, axis=1)
    keep = nrm > 0
    if not keep.any():
        return 0.0
    return float(np.max((G[keep] @ x - b[keep]) / nrm[keep]))


# ----------------------------------------------------------------------------- property tests
@SETTINGS
@given(problems)
def test_active_set_matches_references(prob):
    x_nom, G, b, lo, hi = prob
    t = max_margin(G, b, lo, hi)
    assume(abs(t) > 1e-7)
    x, status, slack = solve(x_nom, G, b, lo, hi)
    assert np.all(np.isfinite(x)) and np.isfinite(slack)
    assert np.all(lo <= x) and np.all(x <= hi)
    scale = 1.0 + np.abs(x_nom).max()
    if t > 0:  # feasible
        assert status == STATUS_SOLVED and slack == 0.0
        assert scaled_violation(G, b, x) <= 1e-9 * scale
        ref = quadprog_projection(x_nom, G, b, lo, hi)
        np.testing.assert_allclose(x, ref, rtol=0, atol=1e-6 * scale)
        assert np.sum((x - x_nom) ** 2) <= np.sum((ref - x_nom) ** 2) * (1 + 1e-9) + 1e-12
        assert_kkt(x_nom, G, b, lo, hi, x)
        if scaled_violation(G, b, x_nom) <= 0 and np.all(lo <= x_nom) and np.all(x_nom <= hi):
            assert np.array_equal(x, x_nom)
    else:  # infeasible: relaxed problem, least violating command
        assert status == STATUS_RELAXED and slack > 0
        xr, sr = relaxed_reference(x_nom, G, b, lo, hi)
        np.testing.assert_allclose(x, xr, rtol=0, atol=1e-6 * scale)
        assert abs(slack - sr) <= 1e-6 * (1 + sr)
        assert np.max(G @ x - slack - b) <= 1e-9 * (1 + np.abs(b).max() + slack)
        if np.abs(xr - x_nom).max() > 1e-6:
            assert not np.allclose(x, x_nom, rtol=0, atol=1e-9)


@SETTINGS
@given(
    n=st.sampled_from([3, 4]),
    m=st.integers(0, 8),
    seed=st.integers(0, 2**32 - 1),
    on_boundary=st.booleans(),
)
def test_feasible_nominal_returned_exactly(n, m, seed, on_boundary):
    rng = np.random.default_rng(seed)
    lo, hi = -rng.uniform(0.5, 3, n), rng.uniform(0.5, 3, n)
    x_nom = rng.uniform(lo, hi)
    G = rng.normal(size=(m, n))
    b = G @ x_nom + (0.0 if on_boundary else rng.uniform(0, 1, m))
    x, status, slack = solve(x_nom, G, b, lo, hi)
    assert status == STATUS_SOLVED and slack == 0.0
    assert np.array_equal(x, x_nom)


_osqp = OsqpSolver()


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems)
def test_osqp_agrees_with_active_set(prob):
    """Feasible: OSQP equals active-set to 1e-6. Infeasible: equal whenever OSQP's relaxed solve
    converged (it does not always at w = 1e6, see OsqpSolver); never better than active-set."""
    x_nom, G, b, lo, hi = prob
    assume(abs(max_margin(G, b, lo, hi)) > 1e-6)
    x, status, slack = solve(x_nom, G, b, lo, hi)
    xo, so, sl = _osqp.solve(x_nom, G, b, lo, hi)
    assert np.all(np.isfinite(xo)) and np.all(lo <= xo) and np.all(xo <= hi) and np.isfinite(sl)
    if so == STATUS_RELAXED:
        assert sl == max(0.0, float(np.max(G @ xo - b)) if len(b) else 0.0)
    if status == STATUS_RELAXED:
        penalised = np.sum((xo - x_nom) ** 2) + W * sl**2
        assert penalised >= (np.sum((x - x_nom) ** 2) + W * slack**2) * (1 - 1e-9)
    if not _osqp.converged:
        return
    assert so == status
    tol = 1e-6 * (1 + np.abs(x_nom).max())
    np.testing.assert_allclose(xo, x, rtol=0, atol=tol)
    assert abs(sl - slack) <= 1e-6 * (1 + slack)


# ----------------------------------------------------------------------------- edge cases
BOX = (-np.full(3, 10.0), np.full(3, 10.0))


def test_no_rows_is_box_clip():
    lo, hi = np.array([-1.0, -1, -1]), np.array([1.0, 1, 1])
    x, status, slack = solve([2.0, 0.5, -3.0], np.zeros((0, 3)), [], lo, hi)
    assert status == STATUS_SOLVED and slack == 0.0
    np.testing.assert_array_equal(x, [1.0, 0.5, -1.0])
    x_nom = np.array([0.1, 0.2, 0.3])
    assert np.array_equal(solve(x_nom, np.zeros((0, 3)), [], lo, hi)[0], x_nom)


def test_box_only_with_degenerate_and_infinite_bounds():
    lo = np.array([0.5, -np.inf, -1.0, 0.0])
    hi = np.array([0.5, np.inf, 1.0, 0.0])
    x, status, _ = solve([3.0, -1e3, 0.2, 4.0], np.zeros((0, 4)), [], lo, hi)
    assert status == STATUS_SOLVED
    np.testing.assert_array_equal(x, [0.5, -1e3, 0.2, 0.0])


def test_zero_rows():
    x_nom = np.array([1.0, 2.0, 3.0])
    G = np.array([[0.0, 0, 0], [1, 0, 0]])
    x, status, _ = solve(x_nom, G, [0.0, 0.0], *BOX)  # zero row with b >= 0 is skipped
    assert status == STATUS_SOLVED
    np.testing.assert_allclose(x, [0.0, 2, 3], atol=1e-15)
    x, status, slack = solve(x_nom, G[:1], [-1.0], *BOX)  # 0 <= -1: infeasible, slack takes it all
    assert status == STATUS_RELAXED
    np.testing.assert_allclose(x, x_nom)  # here x_nom itself is the least-violating command
    assert slack == pytest.approx(1.0)


def test_duplicated_and_opposite_rows():
    x_nom = np.array([1.0, 2.0, 3.0])
    a = np.array([1.0, 1.0, 0.0])
    single = solve(x_nom, a[None], [1.0], *BOX)[0]
    for G, b in [(np.array([a, a]), [1.0, 1.0]), (np.array([a, 3 * a, a]), [1.0, 3.0, 5.0])]:
        x, status, _ = solve(x_nom, G, b, *BOX)
        assert status == STATUS_SOLVED
        np.testing.assert_allclose(x, single, atol=1e-14)
    # a.x <= 1 and a.x >= 1: a hyperplane (feasible, equality through two inequalities)
    x, status, _ = solve(x_nom, np.array([a, -a]), [1.0, -1.0], *BOX)
    assert status == STATUS_SOLVED
    np.testing.assert_allclose(x, single, atol=1e-14)


def test_three_rows_at_a_vertex_and_redundant_fourth():
    rng = np.random.default_rng(7)
    G = rng.normal(size=(3, 3))
    v = np.array([0.3, -0.2, 0.5])
    b = G @ v
    x_nom = v + G.T @ np.array([0.5, 1.0, 2.0])  # positive multipliers on all three
    x, status, _ = solve(x_nom, G, b, *BOX)
    assert status == STATUS_SOLVED
    np.testing.assert_allclose(x, v, atol=1e-12)
    G4 = np.vstack([G, G[0] + G[1]])  # weakly redundant, also active at v (degenerate)
    x, status, _ = solve(x_nom, G4, np.append(b, b[0] + b[1]), *BOX)
    assert status == STATUS_SOLVED
    np.testing.assert_allclose(x, v, atol=1e-12)
    G4 = np.vstack([G, G[0] + G[1]])  # strictly redundant (inactive)
    x, status, _ = solve(x_nom, G4, np.append(b, b[0] + b[1] + 1.0), *BOX)
    np.testing.assert_allclose(x, v, atol=1e-12)


@pytest.mark.parametrize("sx", [1e-8, 1.0, 1e8])
@pytest.mark.parametrize("sg", [1e-9, 1e9])
def test_scale_invariance(sx, sg):
    rng = np.random.default_rng(3)
    x_nom = rng.normal(size=3) * 3
    G = rng.normal(size=(3, 3))
    b = rng.uniform(-1, 1, 3)
    lo, hi = -np.full(3, 2.0), np.full(3, 2.0)
    x1, s1, _ = solve(x_nom, G, b, lo, hi)
    x2, s2, _ = solve(sx * x_nom, sg * G, sg * sx * b, sx * lo, sx * hi)
    assert s1 == s2 == STATUS_SOLVED
    np.testing.assert_allclose(x2 / sx, x1, rtol=0, atol=1e-12)


def test_infeasible_is_least_violating_not_nominal():
    x_nom = np.array([1.0, 2.0, 3.0])
    G = np.array([[1.0, 0, 0], [-1.0, 0, 0]])  # x0 <= 0 and x0 >= 1
    x, status, slack = solve(x_nom, G, [0.0, -1.0], *BOX)
    assert status == STATUS_RELAXED
    np.testing.assert_allclose(x, [0.5, 2.0, 3.0], atol=1e-12)
    assert slack == pytest.approx(0.5, abs=1e-12)
    # infeasible only because of the box: x0 >= 2 with x0 <= 1; the box stays hard
    lo, hi = -np.ones(3), np.ones(3)
    x, status, slack = solve(np.array([0.0, 5.0, 0.0]), np.array([[-1.0, 0, 0]]), [-2.0], lo, hi)
    assert status == STATUS_RELAXED
    np.testing.assert_allclose(x, [1.0, 1.0, 0.0], atol=1e-12)
    assert slack == pytest.approx(1.0, abs=1e-5)


def test_infinite_rhs_rows_are_ignored():
    x_nom = np.array([1.0, 2.0, 3.0])
    x, status, _ = solve(x_nom, np.array([[1.0, 0, 0]]), [np.inf], *BOX)
    assert status == STATUS_SOLVED and np.array_equal(x, x_nom)


def test_callable_from_njit_and_bad_input():
    @njit
    def inner(x_nom, G, b, lo, hi):
        return solve_projection_qp(x_nom, G, b, lo, hi, 1e6)

    x, status, _ = inner(np.ones(3), np.eye(3), np.zeros(3), *BOX)
    assert status == 0 and np.allclose(x, 0.0)
    with pytest.raises(ValueError):
        solve_projection_qp(np.ones(3), np.eye(3), np.zeros(2), *BOX, 1e6)
    with pytest.raises(ValueError):
        solve_projection_qp(np.ones(3), np.eye(3), np.zeros(3), *BOX, 0.0)


def test_make_solver():
    for name in ("active-set", "osqp"):
        s: ProjectionSolver = make_solver(name)
        assert s.name == name
        x, status, slack = s.solve([1.0, 2.0, 3.0], [[1.0, 0, 0]], [0.0], *BOX)
        assert status == 0 and slack == 0.0
        np.testing.assert_allclose(x, [0.0, 2.0, 3.0], atol=1e-8)
    assert isinstance(make_solver("active-set"), ActiveSetSolver)
    with pytest.raises(ValueError, match="active-set, osqp"):
        make_solver("cvxpy")


def test_osqp_resetup_on_shape_change_and_zero_entries():
    s = OsqpSolver()
    x_nom = np.array([1.0, 2.0, 3.0])
    for G, b in [(np.array([[1.0, 0, 0]]), [0.0]), (np.array([[0.0, 1, 0]]), [0.0]),
                 (np.array([[0.0, 1, 0], [1, 0, 0]]), [0.0, 0.0]), (np.zeros((0, 3)), []),
                 (np.array([[1.0, 0, 0], [-1, 0, 0]]), [0.0, -1.0])]:
        ref = solve(x_nom, G, b, *BOX)
        got = s.solve(x_nom, G, b, *BOX)
        assert got[1] == ref[1]
        np.testing.assert_allclose(got[0], ref[0], atol=1e-8)
        assert got[2] == pytest.approx(ref[2], abs=1e-8)


@pytest.mark.parametrize("w", [1.0, 1e3, 1e9])
def test_other_slack_weights_match_reference(w):
    rng = np.random.default_rng(11)
    done = 0
    while done < 20:
        x_nom, G, b, lo, hi = make_problem(3, 5, int(rng.integers(2**32)), False, False, False, False)
        if max_margin(G, b, lo, hi) > -1e-6:
            continue
        x, status, slack = solve(x_nom, G, b, lo, hi, w)
        xr, sr = relaxed_reference(x_nom, G, b, lo, hi, w)
        assert status == STATUS_RELAXED
        np.testing.assert_allclose(x, xr, rtol=0, atol=1e-7 * (1 + np.abs(x_nom).max()))
        assert abs(slack - sr) <= 1e-7 * (1 + sr)
        done += 1
    with pytest.raises(ValueError):
        ActiveSetSolver(1e13)
