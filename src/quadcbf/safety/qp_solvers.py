"""Pick the safety filter's projection-QP solver by name ("active-set" default, "osqp" as in the paper).

Every solver answers the same question (see `quadcbf.safety.qp.solve_projection_qp`):

    min |x - x_nom|^2  s.t.  G x <= b,  lo <= x <= hi          -> status 0, slack 0.0
    if that is infeasible: min |x - x_nom|^2 + w s^2  s.t.  G x - s <= b, s >= 0, lo <= x <= hi
                                                                -> status 1, slack s
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import osqp
import scipy.sparse as sp

from quadcbf.safety.qp import DEFAULT_SLACK_WEIGHT as _W
from quadcbf.safety.qp import STATUS_RELAXED, STATUS_SOLVED, solve_projection_qp

DEFAULT_SLACK_WEIGHT: float = _W
"""Default w = 1e6. At the relaxed optimum 2 w s equals the sum of the row multipliers, which are of the
order of the command correction |x - x_nom| (m/s or N), so s exceeds the least possible violation only
by ~|dx| / w ~ 1e-6..1e-5 row units: the answer is the least-violating command for any practical purpose.
Much larger weights buy nothing and make the scaled slack column (1/sqrt(w) against unit rows) small
enough to hurt conditioning; much smaller ones let the filter trade safety for tracking."""

SOLVER_NAMES: tuple[str, ...] = ("active-set", "osqp")

_OSQP_LEGACY = osqp.__version__.startswith("0.")
_OSQP_SOLVED = 1  # status_val of "solved" in both the 0.6.x and 1.x interfaces
_INF = 1e30  # OSQP's infinity


class ProjectionSolver(Protocol):
    """A solver of the filter's projection QP; `solve` returns (x, status, slack)."""

    name: str

    def solve(
        self, x_nom: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, int, float]: ...


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64)


class ActiveSetSolver:
    """Our exact dual active-set solver (numba); the default. Call `solve_projection_qp` from njit code."""

    name = "active-set"

    def __init__(self, slack_weight: float = DEFAULT_SLACK_WEIGHT) -> None:
        if not (slack_weight > 0 and np.isfinite(slack_weight)):
            raise ValueError("slack_weight must be positive and finite")
        self.slack_weight = float(slack_weight)

    def solve(
        self, x_nom: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, int, float]:
        x_nom = _f64(x_nom)
        G = _f64(G).reshape(-1, x_nom.shape[0])
        x, status, slack = solve_projection_qp(x_nom, G, _f64(b), _f64(lo), _f64(hi), self.slack_weight)
        return x, int(status), float(slack)


class _OsqpProjection:
    """One OSQP workspace for min |x - x_nom|^2 s.t. G x <= u_G, lo <= x <= hi, with G of fixed shape.

    A = [G; I] is stored column by column as a fully dense pattern built directly from
    (data, indices, indptr), so entries of G that happen to be 0 stay structural and later
    `update(Ax=...)` calls remain valid for any G of the same shape. P = I, q = -x_nom.
    """

    def __init__(self, m: int, n: int, settings: dict) -> None:
        self.m, self.n = m, n
        rows = np.concatenate([np.tile(np.arange(m), (n, 1)), (m + np.arange(n))[:, None]], axis=1)
        self._indices = rows.ravel().astype(np.int64)
        self._indptr = np.arange(n + 1, dtype=np.int64) * (m + 1)
        self._data = np.zeros((n, m + 1))
        self._data[:, m] = 1.0
        self._solver: osqp.OSQP | None = None
        self._settings = settings

    def solve(self, G: np.ndarray | None, u_G: np.ndarray, x_nom: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
        """Return (x, y_G, solved): y_G >= 0 are OSQP's duals of the G rows (objective 1/2 |x - x_nom|^2).

        The first call sets up; later calls update (A only when G is given) and warm start.
        """
        l = np.concatenate([np.full(self.m, -_INF), np.maximum(lo, -_INF)])
        u = np.minimum(np.concatenate([u_G, hi]), _INF)
        if G is not None:
            self._data[:, : self.m] = G.T
        if self._solver is None:
            A = sp.csc_matrix((self._data.ravel(), self._indices, self._indptr),
                              shape=(self.m + self.n, self.n))
            self._solver = osqp.OSQP()
            self._solver.setup(sp.identity(self.n, format="csc"), -x_nom, A, l, u, **self._settings)
        elif G is not None:
            self._solver.update(q=-x_nom, l=l, u=u, Ax=self._data.ravel())
        else:
            self._solver.update(q=-x_nom, l=l, u=u)
        res = self._solver.solve() if _OSQP_LEGACY else self._solver.solve(raise_error=False)
        x = np.array(res.x, dtype=np.float64, copy=True)
        y = np.array(res.y[: self.m], dtype=np.float64, copy=True)
        solved = res.info.status_val == _OSQP_SOLVED and bool(np.all(np.isfinite(x)))
        return x, y, solved


class OsqpSolver:
    """The paper's solver: OSQP, set up once per (n, m) and warm-started with update + solve.

    eps_abs = eps_rel = 1e-9 with polishing, so it agrees with the active-set solver to ~1e-6 on
    well-scaled data (eps_abs is absolute: data far from unit scale is solved less exactly).
    A feasible x_nom (checked exactly: G x_nom <= b, lo <= x_nom <= hi) is returned without calling
    OSQP: it is the exact optimum, and OSQP 1.x would print "Polishing not needed" to C stdout.

    If OSQP does not report "solved" (primal infeasible, or not converged), the slack-relaxed problem
    is solved and status 1 returned, as for active-set. Posing it to OSQP directly in (x, s) does not
    work at w = 1e6: in the scaled variables the feasible set is a wedge of angle ~1/sqrt(w), and on
    random infeasible problems ADMM stalled (max_iter even at 2e5) in ~11% of cases with errors up to
    O(1), whatever the scaling, rho or tolerances. So OSQP solves it through its slack: the optimum
    is x*(s*), the projection onto {G x <= b + s*, box}, where s* is the root of the increasing function
    g(s) = w s - sum_i y_i(s) (stationarity in s; y = OSQP duals of the G rows). g is piecewise linear
    with slope >= w, so a safeguarded regula falsi (Illinois) on OSQP hard solves finds s* exactly in
    a few warm-started solves (`relaxed_probes` counts them). All solves are well-conditioned ones.
    """

    name = "osqp"

    def __init__(self, slack_weight: float = DEFAULT_SLACK_WEIGHT, eps: float = 1e-9,
                 max_iter: int = 20000, max_probes: int = 60) -> None:
        if not (slack_weight > 0 and np.isfinite(slack_weight)):
            raise ValueError("slack_weight must be positive and finite")
        self.slack_weight = float(slack_weight)
        self.max_probes = max_probes
        self.relaxed_probes = 0
        settings = {"eps_abs": eps, "eps_rel": eps, "eps_prim_inf": 1e-9, "eps_dual_inf": 1e-9,
                    "max_iter": max_iter, "verbose": False, "polish_refine_iter": 10}
        settings.update({"polish": True, "warm_start": True} if _OSQP_LEGACY else
                        {"polishing": True, "warm_starting": True})
        self._settings = settings
        self._ws: _OsqpProjection | None = None

    def _workspace(self, m: int, n: int) -> _OsqpProjection:
        """The cached workspace for (n, m); a new one (a new OSQP setup) when the shape changed."""
        if self._ws is None or self._ws.m != m or self._ws.n != n:
            self._ws = _OsqpProjection(m, n, self._settings)
        return self._ws

    def solve(
        self, x_nom: np.ndarray, G: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> tuple[np.ndarray, int, float]:
        x_nom, lo, hi, b = _f64(x_nom), _f64(lo), _f64(hi), _f64(b)
        n = x_nom.shape[0]
        G = _f64(G).reshape(-1, n)
        m = G.shape[0]
        if np.all(G @ x_nom <= b) and np.all(lo <= x_nom) and np.all(x_nom <= hi):
            return x_nom.copy(), STATUS_SOLVED, 0.0
        ws = self._workspace(m, n)
        x, _, solved = ws.solve(G, b, x_nom, lo, hi)
        if solved:
            return np.clip(x, lo, hi), STATUS_SOLVED, 0.0
        x, s = self._relaxed(ws, G, b, x_nom, lo, hi)
        return np.clip(np.nan_to_num(x), lo, hi), STATUS_RELAXED, s

    def _relaxed(self, ws: _OsqpProjection, G: np.ndarray, b: np.ndarray, x_nom: np.ndarray,
                 lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, float]:
        """min |x - x_nom|^2 + w s^2 s.t. G x - s <= b, s >= 0, box, by root finding on s (see class)."""
        w = self.slack_weight
        zero = ~np.any(G != 0.0, axis=1)
        xc = np.clip(x_nom, lo, hi)
        s_up = max(0.0, float(np.max(G @ xc - b))) if G.shape[0] else 0.0
        s_floor = max(0.0, float(np.max(-b[zero]))) if zero.any() else 0.0

        def probe(s: float) -> tuple[bool, np.ndarray, float]:
            """Hard projection with rows shifted by s: (solved, x, g(s))."""
            self.relaxed_probes += 1
            if np.all(G @ x_nom <= b + s) and np.all(lo <= x_nom) and np.all(x_nom <= hi):
                return True, x_nom.copy(), w * s
            x, y, ok = ws.solve(None, b + s, x_nom, lo, hi)
            return ok, x, w * s - float(np.sum(np.maximum(y, 0.0)[~zero]))

        # phi(s*) <= phi(s_up) <= w s_up^2 + |xc - x_nom|^2 bounds the root from above.
        s_r = max(s_floor, float(np.sqrt(s_up**2 + np.sum((xc - x_nom) ** 2) / w)))
        ok, x_r, g_r = probe(s_r)
        if not ok or g_r <= 0.0:
            return x_r, s_r
        s_l, g_l = s_floor, -np.inf  # left end: the floor (unprobed), or a probe infeasible / with g < 0
        l_probed = False
        prev_r: tuple[float, float] | None = None
        side = 0
        tol_g = 1e-11 * (w * s_r + 1.0)
        for _ in range(self.max_probes):
            if s_r - s_l <= 1e-14 * (1.0 + s_r):
                break
            if np.isfinite(g_l):  # finite bracket: regula falsi
                s = s_r - g_r * (s_r - s_l) / (g_r - g_l)
            else:  # slope >= w, so s_r - g_r / w never passes the root; a secant may do better
                s = s_r - g_r / w
                if prev_r is not None and g_r < prev_r[1]:
                    s = max(s, s_r - g_r * (s_r - prev_r[0]) / (g_r - prev_r[1]))
                if s <= s_l:
                    s = 0.5 * (s_l + s_r) if l_probed else s_l
            s = min(max(s, s_l), s_r)
            ok, x, g = probe(s)
            if ok and abs(g) <= tol_g:
                return x, s
            if ok and g > 0.0:
                prev_r = (s_r, g_r)
                s_r, g_r, x_r = s, g, x
                if side == 1 and np.isfinite(g_l):
                    g_l *= 0.5  # Illinois: halve the stale end
                side = 1
            else:
                s_l, g_l, l_probed = s, (g if ok else -np.inf), True
                if side == -1:
                    g_r *= 0.5
                side = -1
        return x_r, s_r


def make_solver(name: str, slack_weight: float = DEFAULT_SLACK_WEIGHT) -> ProjectionSolver:
    """Return a solver by name: "active-set" (default, exact, numba) or "osqp" (the paper's)."""
    if name == "active-set":
        return ActiveSetSolver(slack_weight)
    if name == "osqp":
        return OsqpSolver(slack_weight)
    raise ValueError(f"unknown QP solver {name!r}; valid names: {', '.join(SOLVER_NAMES)}")
