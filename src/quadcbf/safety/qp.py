"""Exact dual active-set solver for the safety filter's tiny projection QP (numba, njit-callable).

The filter solves, every control step,

    min |x - x_nom|^2   s.t.   G x <= b,   lo <= x <= hi,

with n = 3 or 4 variables and a handful of rows. The Hessian is the identity, so the unconstrained
minimiser is x_nom and the Goldfarb-Idnani dual method starts there with an empty active set: a
feasible x_nom is returned untouched (after one exact check, no workspace). See `solve_projection_qp`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

STATUS_SOLVED = 0
"""Hard problem feasible; x is its exact optimum (slack 0)."""
STATUS_RELAXED = 1
"""Hard problem infeasible; x is the optimum of the slack-relaxed problem (slack > 0 in general)."""
STATUS_MAX_ITER = 2
"""Numerical failure (iteration cap, or the always-feasible relaxed problem judged infeasible); never seen
in tests. x is the last iterate clipped to the box, finite."""

TOL_FEAS = 1e-12
"""Relative feasibility tolerance: a unit row is violated if a.x - b > TOL_FEAS (S + sum_j |a_j x_j|)."""
TOL_DEP = 1e-10
"""A new unit row whose component orthogonal to the active normals is below this is treated as dependent."""

DEFAULT_SLACK_WEIGHT = 1e6
"""Default w = 1e6. Stationarity in s gives 2 w s* = sum of the row multipliers, so the relaxed slack s*
equals the least violation s_min achievable inside the box when the rows squeeze x from opposite sides
(the usual infeasible case) and otherwise exceeds it by O(1/w): on 150 random infeasible problems (row
norms 0.01..100) the excess was 0 in the median and at most 4e-4 row units. Larger weights gain
little and shrink the scaled slack column 1/sqrt(w) of the active-set solver towards its dependency
tolerance (w <= 1e12 is enforced); smaller ones let the filter trade violation for tracking."""


@njit(cache=True)
def _qr_rebuild(A, act, k, nv, Q, R) -> None:
    """Orthonormalise the active unit rows A[act[:k]] (Gram-Schmidt twice): a_act[j] = sum_i R[i,j] Q[i]."""
    for j in range(k):
        row = act[j]
        for c in range(nv):
            Q[j, c] = A[row, c]
        for i in range(j + 1):
            R[i, j] = 0.0
        for _ in range(2):
            for i in range(j):
                s = 0.0
                for c in range(nv):
                    s += Q[i, c] * Q[j, c]
                R[i, j] += s
                for c in range(nv):
                    Q[j, c] -= s * Q[i, c]
        nrm = 0.0
        for c in range(nv):
            nrm += Q[j, c] * Q[j, c]
        nrm = np.sqrt(nrm)
        R[j, j] = nrm
        for c in range(nv):
            Q[j, c] /= nrm


@njit(cache=True, inline="always")
def _dual_active_set(x0, A, bb, use, nr, nv, scale, tol_dep, maxit, x, Q, R, act, u, d, r, z):
    """Goldfarb-Idnani dual active-set projection of x0 onto {y: A[i] y <= bb[i] for used rows i}.

    Rows must be unit-normalised. Returns (code, iterations): 0 optimal, 1 infeasible, 2 cap hit.
    x holds the final primal iterate; the multipliers of the k active rows act[:k] are u[:k].
    """
    for c in range(nv):
        x[c] = x0[c]
    k = 0
    it = 0
    while True:
        # Most violated inactive row (rows are unit: the violation is a Euclidean distance).
        p = -1
        worst = 0.0
        for i in range(nr):
            if not use[i]:
                continue
            is_act = False
            for j in range(k):
                if act[j] == i:
                    is_act = True
                    break
            if is_act:
                continue
            ax = 0.0
            mag = 0.0
            for c in range(nv):
                t = A[i, c] * x[c]
                ax += t
                mag += abs(t)
            v = ax - bb[i]
            if v > TOL_FEAS * (scale + mag) and v > worst:
                worst = v
                p = i
        if p < 0:
            return 0, it
        up = 0.0
        while True:
            if it >= maxit:
                return 2, it
            it += 1
            # d = Q a_p (coordinates in the active span), z = a_p - Q^T d (orthogonal part), twice.
            for c in range(nv):
                z[c] = A[p, c]
            for i in range(k):
                d[i] = 0.0
            for _ in range(2):
                for i in range(k):
                    s = 0.0
                    for c in range(nv):
                        s += Q[i, c] * z[c]
                    d[i] += s
                    for c in range(nv):
                        z[c] -= s * Q[i, c]
            zz = 0.0
            for c in range(nv):
                zz += z[c] * z[c]
            moving = np.sqrt(zz) > tol_dep
            # r = R^{-1} d: how the active multipliers must change per unit of u_p.
            for i in range(k - 1, -1, -1):
                s = d[i]
                for j in range(i + 1, k):
                    s -= R[i, j] * r[j]
                r[i] = s / R[i, i]
            # Dual (partial) step limit: first active multiplier to reach zero.
            t1 = np.inf
            drop = -1
            for j in range(k):
                if r[j] > 0.0:
                    tj = u[j] / r[j]
                    if tj < t1:
                        t1 = tj
                        drop = j
            # Primal (full) step: makes row p active.
            t2 = np.inf
            if moving:
                viol = -bb[p]
                for c in range(nv):
                    viol += A[p, c] * x[c]
                t2 = max(viol, 0.0) / zz
            if drop < 0 and not moving:
                return 1, it  # a_p is in the active span and no multiplier can give way: inconsistent rows
            t = min(t1, t2)
            if moving:
                for c in range(nv):
                    x[c] -= t * z[c]
            for j in range(k):
                u[j] -= t * r[j]
            up += t
            if moving and t2 <= t1:
                for i in range(k):
                    R[i, k] = d[i]
                nz = np.sqrt(zz)
                R[k, k] = nz
                for c in range(nv):
                    Q[k, c] = z[c] / nz
                act[k] = p
                u[k] = up
                k += 1
                break
            # Partial step: drop the blocking row and retry row p against the smaller active set.
            for j in range(drop, k - 1):
                act[j] = act[j + 1]
                u[j] = u[j + 1]
            k -= 1
            _qr_rebuild(A, act, k, nv, Q, R)


@njit(cache=True)
def _unit_row(g, out) -> float:
    """Copy g into out[:len(g)] scaled to unit norm (overflow-safe); returns the norm (0 for a zero row)."""
    amax = 0.0
    for c in range(g.shape[0]):
        amax = max(amax, abs(g[c]))
    if amax == 0.0:
        return 0.0
    s = 0.0
    for c in range(g.shape[0]):
        s += (g[c] / amax) ** 2
    nrm = amax * np.sqrt(s)
    for c in range(g.shape[0]):
        out[c] = g[c] / nrm
    return nrm


@njit(cache=True)
def _fill_box(lo, hi, n, nv, row0, A, bb, use) -> None:
    """Rows row0.. row0+2n-1: x_j <= hi_j and -x_j <= -lo_j (skipped when the bound is infinite)."""
    for j in range(n):
        iu = row0 + 2 * j
        il = iu + 1
        for c in range(nv):
            A[iu, c] = 0.0
            A[il, c] = 0.0
        A[iu, j] = 1.0
        A[il, j] = -1.0
        bb[iu] = hi[j]
        bb[il] = -lo[j]
        use[iu] = np.isfinite(hi[j])
        use[il] = np.isfinite(lo[j])


@njit(cache=True)
def _nominal_feasible(x_nom, G, b, lo, hi) -> bool:
    """Exact check that x_nom satisfies every row and the box (then it is the optimum)."""
    for j in range(x_nom.shape[0]):
        if not (lo[j] <= x_nom[j] <= hi[j]):
            return False
    for i in range(G.shape[0]):  # noqa: SIM110 (a loop: numba compiles no generator for all())
        if not row_dot(G, i, x_nom) <= b[i]:
            return False
    return True


@njit(cache=True, inline="always")
def row_dot(G, k, w):
    """G[k] @ w as a loop, in the same order and to the same bits as numba's @ on these short rows (a BLAS call,
    with its overhead, per row)."""
    total = 0.0
    for j in range(w.shape[0]):
        total += G[k, j] * w[j]
    return total


@njit(cache=True)
def solve_projection_qp(x_nom, G, b, lo, hi, slack_weight):
    """Project x_nom onto {G x <= b, lo <= x <= hi}; relax G x <= b with one slack if that set is empty.

    Returns (x, status, slack): status 0 (STATUS_SOLVED) = exact optimum of the hard problem, slack 0.0;
    status 1 (STATUS_RELAXED) = hard problem infeasible, x and slack s >= 0 solve
        min |x - x_nom|^2 + slack_weight s^2   s.t.   G x - s <= b,  lo <= x <= hi  (box hard);
    status 2 (STATUS_MAX_ITER) = numerical failure (not observed), x = last iterate clipped to the box.
    x is always finite (for finite inputs) and within [lo, hi] (it is clipped, which moves it by at most
    the feasibility tolerance). A feasible x_nom is returned bitwise unchanged.

    Algorithm: Goldfarb-Idnani dual active set with H = I. Start at x = x_nom with no active rows; add
    the most violated row p, moving x along z (a_p projected orthogonally to the active normals) while
    the active multipliers change by -t R^{-1} Q a_p; if a multiplier reaches zero first, drop that row
    (partial step) and retry p. If a_p lies in the active span (|z| <= TOL_DEP for unit rows) and no
    multiplier can decrease, the rows are inconsistent: the hard problem is infeasible. The box enters
    as 2n unit rows. Rows are unit-normalised first, so parallel/duplicate rows are simply dependent
    rows the method never adds together; a zero row with b_i >= 0 (or b_i = +inf, lo = -inf, hi = +inf)
    is skipped, a zero row with b_i < 0 makes the hard problem infeasible. The relaxed problem is the
    same projection in (x, s') with s' = sqrt(slack_weight) s, rows [G_i, -1/sqrt(w)] and s' >= 0; it
    is always feasible because lo <= hi.

    Tolerances: a unit row is violated when a.x - b > TOL_FEAS (S + sum_j |a_j x_j|), S = max of
    |x_nom|, finite |lo|, |hi| and |b_i|/|G_i| (scale-invariant); dependency threshold TOL_DEP on |z|
    (relaxed problem: down to 1e-3 of its smallest unit slack entry, not below 1e-14);
    iteration cap 10 (rows + n) + 20. Inputs must be finite except b_i = +inf, lo_j = -inf, hi_j = +inf;
    0 < slack_weight <= 1e12. Rows of very different norms make the relaxed problem ill-conditioned
    (its slack is in raw row units): normalise rows upstream.
    The slack is in the units of the rows as given (normalise rows upstream for a metric meaning).
    """
    n, m = x_nom.shape[0], G.shape[0]
    out = np.empty(n)
    status, slack = solve_projection_qp_into(x_nom, G, b, lo, hi, slack_weight, out, qp_workspace(m, n))
    return out, status, slack


class QPWork(NamedTuple):
    """The workspace of solve_projection_qp_into for up to m rows on n variables (nv = n + 1 columns, the
    relaxed problem's slack included; r = m + 2 n + 1 rows: G's, the box's, and s' >= 0), each array
    shaped once so that a solve takes views of them without reshaping."""

    A: np.ndarray  # (r, nv) unit rows
    b_unit: np.ndarray  # (r,) their right-hand sides
    Q: np.ndarray  # (nv, nv) the active normals' orthonormal basis
    R: np.ndarray  # (nv, nv) and its triangular factor
    vectors: np.ndarray  # (6, nv): x0, x, u, d, r, z
    use: np.ndarray  # (r,) bool: rows that take part
    active: np.ndarray  # (nv,) int64: the active set


@njit(cache=True)
def qp_workspace(m, n):
    """A QPWork for m rows on n variables, allocated once per flight by the flight loop (allocation dominates
    the cost of these tiny problems)."""
    nvm = n + 1
    nrm_ = m + 2 * n + 1
    return QPWork(np.empty((nrm_, nvm)), np.empty(nrm_), np.empty((nvm, nvm)), np.empty((nvm, nvm)),
                  np.empty((6, nvm)), np.empty(nrm_, dtype=np.bool_), np.empty(nvm, dtype=np.int64))


@njit(cache=True, inline="always")
def solve_projection_qp_into(x_nom, G, b, lo, hi, slack_weight, out, work):
    """solve_projection_qp with its result written into ``out`` (n,) and the workspace ``work`` (a QPWork from
    qp_workspace, for at least these m rows, on these n variables); returns (status, slack)."""
    n = x_nom.shape[0]
    m = G.shape[0]
    if b.shape[0] != m or lo.shape[0] != n or hi.shape[0] != n or (m > 0 and G.shape[1] != n):
        raise ValueError("solve_projection_qp: inconsistent shapes")
    if not (0.0 < slack_weight <= 1e12):
        raise ValueError("solve_projection_qp: slack_weight must be in (0, 1e12]")
    if _nominal_feasible(x_nom, G, b, lo, hi):  # common case: nothing to do
        for j in range(n):
            out[j] = x_nom[j]
        return STATUS_SOLVED, 0.0
    nvm = n + 1
    nrm_ = m + 2 * n + 1
    if (work.A.shape[0] < nrm_ or work.A.shape[1] != nvm or work.b_unit.shape[0] < nrm_ or work.use.shape[0] < nrm_
            or work.Q.shape != (nvm, nvm) or work.R.shape != (nvm, nvm) or work.vectors.shape != (6, nvm)
            or work.active.shape[0] != nvm):
        raise ValueError("solve_projection_qp_into: the workspace does not fit qp_workspace(m, n)'s shapes")
    A, bb, Q, R, vec, use, act = work.A, work.b_unit, work.Q, work.R, work.vectors, work.use, work.active
    x0 = vec[0]
    x = vec[1]

    scale = 0.0
    for j in range(n):
        x0[j] = x_nom[j]
        scale = max(scale, abs(x_nom[j]))
        if np.isfinite(lo[j]):
            scale = max(scale, abs(lo[j]))
        if np.isfinite(hi[j]):
            scale = max(scale, abs(hi[j]))
    x0[n] = 0.0

    # Hard problem: unit rows of G, then the box.
    hard_infeasible = False
    for i in range(m):
        nrm = _unit_row(G[i], A[i])
        if nrm == 0.0:
            use[i] = False
            hard_infeasible = hard_infeasible or b[i] < 0.0
            continue
        bb[i] = b[i] / nrm
        use[i] = bb[i] != np.inf
        hard_infeasible = hard_infeasible or bb[i] == -np.inf
        if use[i]:
            scale = max(scale, abs(bb[i]))
    _fill_box(lo, hi, n, n, m, A, bb, use)
    nr = m + 2 * n
    maxit = 10 * (nr + nvm) + 20
    code, status, slack = 1, STATUS_MAX_ITER, 0.0
    rows, cols, tol_dep, isw = nr, n, TOL_DEP, 0.0
    for phase in range(2):  # the hard problem, then, if it is infeasible, the relaxed one: one call site
        relaxed = phase == 1
        if relaxed:
            if code != 1:
                break
            # Relaxed problem in (x, s'), s' = sqrt(w) s: rows [G_i, -1/sqrt(w)] <= b_i, box, -s' <= 0.
            isw = 1.0 / np.sqrt(slack_weight)
            tol_dep = TOL_DEP  # lowered below the smallest unit slack entry: rows [G_i, -eps] and
            row = np.empty(nvm)  # [-G_i, -eps] differ by ~eps and must not look dependent
            for i in range(m):
                for c in range(n):
                    row[c] = G[i, c]
                row[n] = -isw
                nrm = _unit_row(row, A[i])
                tol_dep = max(min(tol_dep, 1e-3 * isw / nrm), 1e-14)
                bb[i] = b[i] / nrm
                zero_g = True
                for c in range(n):
                    zero_g = zero_g and G[i, c] == 0.0
                use[i] = b[i] != np.inf and not (zero_g and b[i] >= 0.0)  # else implied by s' >= 0
            _fill_box(lo, hi, n, nvm, m, A, bb, use)
            for c in range(nvm):
                A[nr, c] = 0.0
            A[nr, n] = -1.0
            bb[nr] = 0.0
            use[nr] = True
            rows, cols = nr + 1, nvm
        elif hard_infeasible:
            continue
        code, _ = _dual_active_set(x0, A, bb, use, rows, cols, scale, tol_dep, maxit, x, Q, R, act, vec[2], vec[3],
                                   vec[4], vec[5])
        if relaxed:
            status = STATUS_RELAXED if code == 0 else STATUS_MAX_ITER
            slack = max(x[n], 0.0) * isw
        else:
            status = STATUS_SOLVED if code == 0 else STATUS_MAX_ITER
    for j in range(n):
        out[j] = min(max(x[j], lo[j]), hi[j])
    return status, slack
