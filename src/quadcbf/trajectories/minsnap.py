"""Minimum-snap piecewise polynomials through 3D waypoints (Mellinger & Kumar 2011).

Each segment is a degree-7 polynomial per axis. A segment is parametrised by the position, velocity,
acceleration and jerk at its two ends, so sharing those values between neighbours makes the curve
C3 by construction. Positions are the waypoints, velocity/acceleration/jerk are zero at the first and
last waypoint, and the velocity/acceleration/jerk at the interior waypoints are the free unknowns. The
snap cost is a quadratic form in them, so the optimum solves one symmetric positive-definite linear
system; it is block tridiagonal (3x3 blocks, one per interior waypoint), solved banded in O(n). The
optimality conditions make the result C6: snap, crackle and pop are continuous too (the clamped
septic spline). No QP solver is involved.

The ends are clamped through jerk only. Degree 7 leaves no freedom to also clamp snap, so snap is
not zero at the ends: it steps from 0 (the held state before t = 0) to s(0+) at t = 0, and from s(T-)
back to 0 after t = T. For one segment of length L and duration T the curve is
L (35 s^4 - 84 s^5 + 70 s^6 - 20 s^7), s = t / T, so the end snaps are +-840 L / T^4, the largest
|snap| of the whole flight. Measured for the seed's Section VI mission (p0 (0, 0, 1) -> p1 (6, 1.5, 1.2),
1.5 m/s: L = 6.19 m, T = 4.13 s): |snap| steps by 17.9 m/s^4 at both ends, so the controller's
feed-forward Omega_d' (from F'' = m s_d) steps by 1.83 rad/s^2 (its interior peak is 1.32 rad/s^2),
a moment step J Omega_d' of 0.053 N m on the Iris. Velocity, acceleration and jerk are zero at the ends,
so the desired attitude and Omega_d stay continuous; only the angular-acceleration feed-forward jumps.
"""

from __future__ import annotations

from bisect import bisect_right
from math import factorial

import numpy as np
from scipy.linalg import solveh_banded

from quadcbf.trajectories.base import (
    REF_POS,
    REF_VEL,
    REF_WIDTH,
    REF_YAW,
    REF_YAW_ACC,
    REF_YAW_RATE,
    Pieces,
    Reference,
    Trajectory,
)
from quadcbf.trajectories.horner import horner_table_into

DEGREE = 7
N_COEFFS = DEGREE + 1
MIN_SEGMENT_DURATION_S = 0.5
"""Floor on speed-derived segment durations (s): keeps short hops from demanding huge accelerations."""
MIN_WAYPOINT_SEPARATION_M = 1e-6
N_DERIVATIVES = 5  # position, velocity, acceleration, jerk, snap


def _unit_interval_matrices() -> tuple[np.ndarray, np.ndarray]:
    """Endpoint-derivative -> coefficient map and snap Hessian in endpoint derivatives, on s in [0, 1].

    Returns ``(A_inv, Q)``: ``c = A_inv @ e`` gives the power-basis coefficients of the polynomial whose
    derivatives 0..3 at s = 0 and s = 1 are ``e`` (8,), and ``e @ Q @ e`` is its integral of
    (d^4 p / ds^4)^2 over [0, 1].
    """
    k = np.arange(N_COEFFS)
    A = np.zeros((N_COEFFS, N_COEFFS))
    for r in range(4):
        A[r, r] = factorial(r)
        falling = np.array([factorial(j) / factorial(j - r) if j >= r else 0.0 for j in k])
        A[4 + r] = falling
    falling4 = np.array([factorial(j) / factorial(j - 4) if j >= 4 else 0.0 for j in k])
    expo = k[:, None] + k[None, :] - 7
    with np.errstate(divide="ignore", invalid="ignore"):
        H = np.where(expo > 0, np.outer(falling4, falling4) / np.where(expo > 0, expo, 1), 0.0)
    A_inv = np.linalg.inv(A)
    return A_inv, A_inv.T @ H @ A_inv


_A_INV_UNIT, _Q_UNIT = _unit_interval_matrices()
_ORDER = np.array([0, 1, 2, 3, 0, 1, 2, 3])  # derivative order of each endpoint-vector entry
_Q_TIME_EXPONENT = _ORDER[:, None] + _ORDER[None, :] - 7

# Upper banded storage (bandwidth 5) of the block-tridiagonal system with 3x3 blocks.
_BAND_U = 5
_DIAG_A, _DIAG_B = np.triu_indices(3)
_OFF_A, _OFF_B = (g.ravel() for g in np.meshgrid(np.arange(3), np.arange(3), indexing="ij"))

# Derivative q of tau^k is k!/(k-q)! tau^(k-q): factor table (q, k) for the Horner tables.
_DERIV_FACTOR = np.array(
    [
        [factorial(k + q) / factorial(k) if k + q < N_COEFFS else 0.0 for k in range(N_COEFFS)]
        for q in range(N_DERIVATIVES)
    ]
)


def speed_durations_s(
    waypoints: np.ndarray, speed_m_s: float, min_segment_s: float = MIN_SEGMENT_DURATION_S
) -> np.ndarray:
    """Segment durations (s) from an average speed: straight-line length / speed, floored."""
    lengths_m = np.linalg.norm(np.diff(waypoints, axis=0), axis=1)
    return np.maximum(lengths_m / speed_m_s, min_segment_s)


def _validate_waypoints(waypoints: np.ndarray) -> np.ndarray:
    wp = np.array(waypoints, dtype=float)  # a copy: frozen below without touching the caller's array
    if wp.ndim != 2 or wp.shape[1] != 3:
        raise ValueError(f"waypoints must have shape (n, 3), got {wp.shape}")
    if wp.shape[0] < 2:
        raise ValueError(f"need at least 2 waypoints, got {wp.shape[0]}")
    if not np.all(np.isfinite(wp)):
        row = int(np.argwhere(~np.isfinite(wp))[0, 0])
        raise ValueError(f"waypoints contain NaN or inf (waypoint {row})")
    gaps_m = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    close = np.flatnonzero(gaps_m < MIN_WAYPOINT_SEPARATION_M)
    if close.size:
        i = int(close[0])
        raise ValueError(
            f"waypoints {i} and {i + 1} are closer than {MIN_WAYPOINT_SEPARATION_M:g} m "
            f"({gaps_m[i]:.3g} m); remove the duplicate"
        )
    return wp


def _validate_durations(durations_s: np.ndarray, n_segments: int) -> np.ndarray:
    T = np.array(durations_s, dtype=float)
    if T.shape != (n_segments,):
        raise ValueError(f"durations_s must have one entry per segment ({n_segments},), got {T.shape}")
    if not np.all(np.isfinite(T)) or np.any(T <= 0.0):
        raise ValueError(f"durations_s must be finite and > 0, got {T.tolist()}")
    return T


def solve_min_snap(waypoints: np.ndarray, durations_s: np.ndarray) -> np.ndarray:
    """Coefficients (n_segments, 3, 8) of the rest-to-rest minimum-snap curve; see module docstring.

    ``coefficients[i, axis, k]`` multiplies ``tau**k`` with ``tau = t - t_i`` (s) on segment i.
    Inputs are assumed validated: waypoints (n, 3), durations (n - 1,) positive.
    """
    p = waypoints
    T = durations_s
    m = T.shape[0]
    # Per-segment snap Hessian in physical endpoint derivatives: Q_unit scaled by T^(r_a + r_b - 7).
    Q = _Q_UNIT[None] * T[:, None, None] ** _Q_TIME_EXPONENT[None]

    knots = np.zeros((m + 1, 4, 3))  # (waypoint, derivative order 0..3, axis)
    knots[:, 0, :] = p
    if m > 1:
        Qa, Qb = Q[:-1], Q[1:]  # segment ending at / starting from interior knot k = 1..m-1
        diag = Qa[:, 5:8, 5:8] + Qb[:, 1:4, 1:4]
        rhs = -(
            Qa[:, 5:8, 0, None] * p[:-2, None, :]
            + (Qa[:, 5:8, 4, None] + Qb[:, 1:4, 0, None]) * p[1:-1, None, :]
            + Qb[:, 1:4, 4, None] * p[2:, None, :]
        )
        n = 3 * (m - 1)
        band = np.zeros((_BAND_U + 1, n))
        base = 3 * np.arange(m - 1)[:, None]
        band[_BAND_U + _DIAG_A - _DIAG_B, base + _DIAG_B] = diag[:, _DIAG_A, _DIAG_B]
        if m > 2:
            off = Q[1:-1, 1:4, 5:8]  # coupling knot k (rows) with knot k + 1 (columns)
            band[_BAND_U + _OFF_A - 3 - _OFF_B, base[:-1] + 3 + _OFF_B] = off[:, _OFF_A, _OFF_B]
        free = solveh_banded(band, rhs.reshape(n, 3), lower=False, check_finite=False)
        knots[1:-1, 1:, :] = free.reshape(m - 1, 3, 3)

    ends = np.concatenate([knots[:-1], knots[1:]], axis=1)  # (m, 8, 3) endpoint derivatives
    powers = T[:, None] ** np.arange(N_COEFFS)[None, :]  # T^k
    unit = np.einsum("ij,mjx->mxi", _A_INV_UNIT, ends * powers[:, _ORDER, None])
    return unit / powers[:, None, :]


class MinimumSnap:
    """Rest-to-rest minimum-snap trajectory through ``waypoints`` (m, ENU), constant yaw.

    Give exactly one of ``durations_s`` (one per segment, s) or ``speed_m_s`` (average speed: segment
    time = straight-line length / speed, floored at ``min_segment_s``). Starting and stopping at rest
    makes the peak speed exceed ``speed_m_s``: 35/16 = 2.19x for a single segment, about 2x for a loop.

    ``coefficients[i, axis, k]`` is the coefficient of ``tau**k``, ``tau = t - breaks_s[i]`` (s).
    """

    def __init__(
        self,
        waypoints: np.ndarray,
        durations_s: np.ndarray | None = None,
        speed_m_s: float | None = None,
        yaw_rad: float = 0.0,
        *,
        min_segment_s: float = MIN_SEGMENT_DURATION_S,
    ) -> None:
        wp = _validate_waypoints(waypoints)
        if (durations_s is None) == (speed_m_s is None):
            raise ValueError("give exactly one of durations_s or speed_m_s")
        if durations_s is None:
            if not np.isfinite(speed_m_s) or speed_m_s <= 0.0:
                raise ValueError(f"speed_m_s must be finite and > 0, got {speed_m_s}")
            if not np.isfinite(min_segment_s) or min_segment_s <= 0.0:
                raise ValueError(f"min_segment_s must be finite and > 0, got {min_segment_s}")
            durations_s = speed_durations_s(wp, float(speed_m_s), float(min_segment_s))
        T = _validate_durations(durations_s, wp.shape[0] - 1)
        if not np.isfinite(yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad}")

        self.waypoints: np.ndarray = wp
        self.durations_s: np.ndarray = T
        self.breaks_s: np.ndarray = np.concatenate([[0.0], np.cumsum(T)])
        self.yaw_rad: float = float(yaw_rad)
        self.coefficients: np.ndarray = solve_min_snap(wp, T)
        # Coefficients of derivatives 0..4, zero-padded to 8: (segment, derivative, axis, power).
        shifted = np.zeros((T.shape[0], N_DERIVATIVES, 3, N_COEFFS))
        for q in range(N_DERIVATIVES):
            shifted[:, q, :, : N_COEFFS - q] = self.coefficients[:, :, q:] * _DERIV_FACTOR[q, : N_COEFFS - q]
        self._horner = shifted
        # The same, entries side by side per power (segment, power, entry 3 q + axis): the compiled sampler's.
        self._by_power = np.ascontiguousarray(shifted.reshape(T.shape[0], 3 * N_DERIVATIVES, N_COEFFS)
                                              .transpose(0, 2, 1))
        self._breaks: list[float] = self.breaks_s.tolist()
        # Where it ends: sample(duration_s).position, the same bits (the last waypoint, to rounding).
        self.goal_m: np.ndarray = self._derivatives_scalar(self._breaks[-1])[0].copy()
        for arr in (self.waypoints, self.durations_s, self.breaks_s, self.coefficients, self.goal_m):
            arr.setflags(write=False)

    @property
    def duration_s(self) -> float:
        """Total duration (s), the sum of the segment durations."""
        return float(self.breaks_s[-1])

    @property
    def n_segments(self) -> int:
        return int(self.durations_s.shape[0])

    def derivatives(self, t: float | np.ndarray) -> np.ndarray:
        """Derivatives 0..4 at times t: (5, 3) for scalar t, (n, 5, 3) for an array; held outside."""
        if np.ndim(t) == 0:
            return self._derivatives_scalar(float(t))
        ts = np.asarray(t, dtype=float)
        if ts.ndim != 1:
            raise ValueError(f"t must be a scalar or 1-D array, got shape {ts.shape}")
        out = np.empty((ts.shape[0], 3 * N_DERIVATIVES))
        horner_table_into(self._by_power, self.breaks_s, np.ascontiguousarray(ts), 3, out)  # 3: derivatives 1..
        return out.reshape(ts.shape[0], N_DERIVATIVES, 3)

    def _derivatives_scalar(self, t: float) -> np.ndarray:
        """Same arithmetic as the array path (bit-identical results), without the array overhead."""
        tc = min(max(t, 0.0), self._breaks[-1])
        i = min(max(bisect_right(self._breaks, tc) - 1, 0), len(self._breaks) - 2)
        tau = tc - self._breaks[i]
        C = self._horner[i]
        out = C[..., -1]
        for k in range(N_COEFFS - 2, -1, -1):
            out = out * tau + C[..., k]
        if t < 0.0 or t > self._breaks[-1]:
            out[1:, :] = 0.0
        return out

    def sample(self, t: float | np.ndarray) -> Reference:
        """Reference at time(s) t (s); before 0 / after ``duration_s`` held at rest at the end points."""
        d = self.derivatives(t)
        if d.ndim == 2:
            yaw: np.ndarray | float = self.yaw_rad
            zero: np.ndarray | float = 0.0
        else:
            yaw = np.full(d.shape[0], self.yaw_rad)
            zero = np.zeros(d.shape[0])
        return Reference(
            position=d[..., 0, :],
            velocity=d[..., 1, :],
            acceleration=d[..., 2, :],
            jerk=d[..., 3, :],
            snap=d[..., 4, :],
            yaw=yaw,
            yaw_rate=zero,
            yaw_acceleration=zero.copy() if isinstance(zero, np.ndarray) else zero,
        )

    def reference_into(self, t: np.ndarray, out: np.ndarray) -> None:
        """``sample(t)`` as the rows of a reference table ``out`` (n, REF_WIDTH), written in place, the same
        bits as ``control.geometric.reference_table`` copies from ``sample`` (one compiled pass)."""
        times = np.ascontiguousarray(t, dtype=float)
        horner_table_into(self._by_power, self.breaks_s, times, REF_VEL, out)
        out[:, REF_YAW] = self.yaw_rad
        out[:, REF_YAW_RATE] = 0.0
        out[:, REF_YAW_ACC] = 0.0

    def pieces(self) -> Pieces:
        """The reference as piecewise polynomials (base.Pieces) for sampling inside the compiled kernels."""
        coeffs = np.zeros((self.n_segments, REF_WIDTH, N_COEFFS))
        for q in range(N_DERIVATIVES):  # position, velocity, ... snap: REF_POS + 3 q
            coeffs[:, REF_POS + 3 * q:REF_POS + 3 * q + 3, :] = self._horner[:, q]
        coeffs[:, REF_YAW, 0] = self.yaw_rad
        return Pieces(self.breaks_s.copy(), coeffs)

    def snap_cost(self) -> float:
        """Integral over [0, duration_s] of |snap|^2 (m^2/s^7), exact from the coefficients."""
        snap = self._horner[:, 4, :, :4]  # (m, 3, 4): snap polynomial in tau
        e = np.arange(4)[:, None] + np.arange(4)[None, :] + 1
        gram = self.durations_s[:, None, None] ** e[None] / e[None]  # integral of tau^(k+l)
        return float(np.einsum("mak,mkl,mal->", snap, gram, snap))

    def peak_speed_m_s(self, samples_per_segment: int = 200) -> float:
        """Largest speed (m/s), from dense sampling of every segment."""
        return peak_speed_m_s(self, n_samples=samples_per_segment * self.n_segments + 1)


def peak_speed_m_s(trajectory: Trajectory, n_samples: int = 2001) -> float:
    """Largest speed (m/s) of any trajectory, sampled at ``n_samples`` uniform times."""
    t = np.linspace(0.0, trajectory.duration_s, n_samples)
    return float(np.max(np.linalg.norm(trajectory.sample(t).velocity, axis=1)))


def peak_acceleration_m_s2(trajectory: Trajectory, n_samples: int = 2001) -> float:
    """Largest acceleration norm (m/s^2, gravity excluded), sampled at ``n_samples`` uniform times."""
    t = np.linspace(0.0, trajectory.duration_s, n_samples)
    return float(np.max(np.linalg.norm(trajectory.sample(t).acceleration, axis=1)))
