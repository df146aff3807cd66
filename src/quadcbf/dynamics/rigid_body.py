"""6-DoF quadrotor dynamics in ENU with rotor thrusts, body drag and an optional motor lag.

    p' = v
    m v' = -m g e3 + (sum f_i) R e3 + R F_body + F_ext,   F_body = -D R^T (v - w_wind)
    R' = R hat(Omega)
    J Omega' = M + M_ext - Omega x J Omega,   [f, M] = A thrusts,  f_i = k_f w_i^2
    w' = (clip(w_cmd) - w) / tau          (tau > 0; with tau = 0 the rotors follow at once)

The ``Forcing`` record carries what the world adds, held over a step: the wind velocity w_wind (world, m/s;
the drag acts on the air-relative velocity), an external force F_ext (world, N) and torque M_ext (body, N m)
(disturbances/pushes.py). ``rk4_step`` is the unforced case.

Integrated with classical RK4 (4th order), the rotor command held over the step, and R
projected back onto SO(3) after every step. The motor lag is linear with a held target, so the
rotor speeds are taken from its exact solution at each stage time, w(t) = c + (w0 - c) exp(-t/tau):
no step-size limit from a fast motor (RK4 on the lag alone diverges once dt > 2.785 tau), and RK4
stays 4th order for the rest, now a non-autonomous ODE in t. Written as scalar loops: at this size numpy's
per-call overhead, not arithmetic, is the cost.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadcbf.vehicle import GRAVITY_M_S2


@njit(cache=True)
def clip_rotor_speeds(rotor_cmd, veh):
    return np.minimum(np.maximum(rotor_cmd, veh.rotor_speed_min_rad_s), veh.rotor_speed_max_rad_s)


@njit(cache=True)
def _lagged_rotor_speeds(w0, target, t, tau):
    """Exact first-order lag: rotor speeds t seconds after w0 with the target held."""
    return target + (w0 - target) * np.exp(-t / tau)


class Forcing(NamedTuple):
    """What the world adds to the vehicle over a step (preallocated (3,) arrays, updated in place)."""

    wind_world: np.ndarray  # m/s, the air's velocity
    force_world: np.ndarray  # N
    torque_body: np.ndarray  # N m, body FLU


def no_forcing() -> Forcing:
    return Forcing(np.zeros(3), np.zeros(3), np.zeros(3))


@njit(cache=True, inline="always")
def state_derivative_into(x, veh, forcing, dx):
    """Write the time derivative of the 22-element state into dx (rotor entries 0: see rk4_step)."""
    A, J, Ji, D = veh.allocation, veh.inertia_kg_m2, veh.inertia_inv, veh.drag_body
    wind, F_ext, M_ext = forcing.wind_world, forcing.force_world, forcing.torque_body
    f = mx = my = mz = 0.0
    for j in range(4):
        fj = veh.thrust_coefficient * x[18 + j] * x[18 + j]
        f += A[0, j] * fj
        mx += A[1, j] * fj
        my += A[2, j] * fj
        mz += A[3, j] * fj
    mx += M_ext[0]
    my += M_ext[1]
    mz += M_ext[2]
    # x[6:15] is R row-major: R[i, j] = x[6 + 3 i + j]
    va0, va1, va2 = x[3] - wind[0], x[4] - wind[1], x[5] - wind[2]  # air-relative velocity
    vb0 = x[6] * va0 + x[9] * va1 + x[12] * va2  # v_body = R^T v_air
    vb1 = x[7] * va0 + x[10] * va1 + x[13] * va2
    vb2 = x[8] * va0 + x[11] * va1 + x[14] * va2
    db0, db1, db2 = -D[0] * vb0, -D[1] * vb1, -D[2] * vb2
    inv_m = 1.0 / veh.mass_kg
    w0, w1, w2 = x[15], x[16], x[17]
    for i in range(3):
        r0, r1, r2 = x[6 + 3 * i], x[7 + 3 * i], x[8 + 3 * i]
        dx[i] = x[3 + i]
        dx[3 + i] = (f * r2 + r0 * db0 + r1 * db1 + r2 * db2 + F_ext[i]) * inv_m
        dx[6 + 3 * i] = r1 * w2 - r2 * w1  # R hat(omega)
        dx[7 + 3 * i] = r2 * w0 - r0 * w2
        dx[8 + 3 * i] = r0 * w1 - r1 * w0
    dx[5] -= GRAVITY_M_S2
    Jw0 = J[0, 0] * w0 + J[0, 1] * w1 + J[0, 2] * w2
    Jw1 = J[1, 0] * w0 + J[1, 1] * w1 + J[1, 2] * w2
    Jw2 = J[2, 0] * w0 + J[2, 1] * w1 + J[2, 2] * w2
    g0 = mx - (w1 * Jw2 - w2 * Jw1)
    g1 = my - (w2 * Jw0 - w0 * Jw2)
    g2 = mz - (w0 * Jw1 - w1 * Jw0)
    for i in range(3):
        dx[15 + i] = Ji[i, 0] * g0 + Ji[i, 1] * g1 + Ji[i, 2] * g2
    for i in range(4):
        dx[18 + i] = 0.0  # rotor speeds are set by rk4_step from the lag's exact solution


@njit(cache=True)
def state_derivative(x, rotor_cmd, veh):
    """Time derivative of the 22-element state at its rotor speeds, unforced (rotor entries 0; rotor_cmd
    only sets a motor lag's target, which rk4_step applies)."""
    dx = np.empty(22)
    zero = np.zeros(3)
    state_derivative_into(x, veh, Forcing(zero, zero, zero), dx)
    return dx


RK4_SCRATCH_ROWS = 6
"""Rows of rk4_step_into's (6, 22) scratch: the four stage slopes, the stage state, the step's start."""


def rk4_scratch() -> np.ndarray:
    """The scratch rk4_step_into works in (allocated once per flight)."""
    return np.zeros((RK4_SCRATCH_ROWS, 22))


@njit(cache=True, inline="always")
def _clip_into(rotor_cmd, veh, out):
    """out = np.minimum(np.maximum(rotor_cmd, lo), hi), element by element (NaN kept as numpy keeps it)."""
    lo, hi = veh.rotor_speed_min_rad_s, veh.rotor_speed_max_rad_s
    for i in range(4):
        c = rotor_cmd[i]
        c = c if (c >= lo or np.isnan(c)) else lo
        out[i] = c if (c <= hi or np.isnan(c)) else hi


@njit(cache=True, inline="always")
def _lag_into(w0, target, t, tau, out):
    """out = _lagged_rotor_speeds(w0, target, t, tau), without allocating."""
    decay = np.exp(-t / tau)
    for i in range(4):
        out[i] = target[i] + (w0[i] - target[i]) * decay


@njit(cache=True, inline="always")
def orthonormalize_state(x):
    """math3d.orthonormalize of the rotation x[6:15] (row-major), in place, with the same arithmetic."""
    a0, a1, a2 = x[6], x[9], x[12]  # columns a, b, c of R
    b0, b1, b2 = x[7], x[10], x[13]
    c0, c1, c2 = x[8], x[11], x[14]
    bc0, bc1, bc2 = b1 * c2 - b2 * c1, b2 * c0 - b0 * c2, b0 * c1 - b1 * c0
    ca0, ca1, ca2 = c1 * a2 - c2 * a1, c2 * a0 - c0 * a2, c0 * a1 - c1 * a0
    ab0, ab1, ab2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    det = a0 * bc0 + a1 * bc1 + a2 * bc2
    x[6], x[7], x[8] = 0.5 * (a0 + bc0 / det), 0.5 * (b0 + ca0 / det), 0.5 * (c0 + ab0 / det)
    x[9], x[10], x[11] = 0.5 * (a1 + bc1 / det), 0.5 * (b1 + ca1 / det), 0.5 * (c1 + ab1 / det)
    x[12], x[13], x[14] = 0.5 * (a2 + bc2 / det), 0.5 * (b2 + ca2 / det), 0.5 * (c2 + ab2 / det)


@njit(cache=True, inline="always")
def rk4_step_into(x, rotor_cmd, dt, veh, forcing, scratch, target):
    """rk4_step_forced in place: x (22,) becomes the state after the step; ``scratch`` (rk4_scratch) and
    ``target`` (4,) are work space. No allocation; the same arithmetic, so the same numbers to the last bit."""
    k = scratch[0:4]
    xs, x0 = scratch[4], scratch[5]
    x0[:] = x
    _clip_into(rotor_cmd, veh, target)
    tau = veh.motor_time_constant_s
    if tau <= 0.0:
        x0[18:22] = target
    state_derivative_into(x0, veh, forcing, k[0])
    for stage in range(1, 4):
        frac = 1.0 if stage == 3 else 0.5
        for i in range(22):
            xs[i] = x0[i] + frac * dt * k[stage - 1, i]
        if tau > 0.0:
            _lag_into(x0[18:22], target, frac * dt, tau, xs[18:22])
        state_derivative_into(xs, veh, forcing, k[stage])
    for i in range(22):
        x[i] = x0[i] + (dt / 6.0) * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    if tau > 0.0:
        _lag_into(x0[18:22], target, dt, tau, x[18:22])
    orthonormalize_state(x)


@njit(cache=True)
def rk4_step_forced(x, rotor_cmd, dt, veh, forcing):
    """One RK4 step of length dt (s) with the rotor command and the forcing held; returns the new state."""
    out = x.copy()
    rk4_step_into(out, rotor_cmd, dt, veh, forcing, np.empty((RK4_SCRATCH_ROWS, 22)), np.empty(4))
    return out


@njit(cache=True)
def rk4_step(x, rotor_cmd, dt, veh):
    """One unforced RK4 step of length dt (s) with the rotor command held; returns the new state."""
    zero = np.zeros(3)
    return rk4_step_forced(x, rotor_cmd, dt, veh, Forcing(zero, zero, zero))
