"""6-DoF quadrotor dynamics in ENU with rotor thrusts, body drag and an optional motor lag.

    p' = v
    m v' = -m g e3 + (sum f_i) R e3 + R F_body(R^T v),   F_body = -D v_body
    R' = R hat(Omega)
    J Omega' = M - Omega x J Omega,   [f, M] = A thrusts,  f_i = k_f w_i^2
    w' = (clip(w_cmd) - w) / tau          (tau > 0; with tau = 0 the rotors follow at once)

Integrated with classical RK4 (4th order), the rotor command held over the step, and R
projected back onto SO(3) after every step. Written as scalar loops: at this size numpy's
per-call overhead, not arithmetic, is the cost.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import mtv3, mv3, orthonormalize
from quadcbf.vehicle import GRAVITY_M_S2


@njit(cache=True)
def clip_rotor_speeds(rotor_cmd, veh):
    return np.minimum(np.maximum(rotor_cmd, veh.rotor_speed_min_rad_s), veh.rotor_speed_max_rad_s)


@njit(cache=True)
def body_wrench(rotor_speeds, veh):
    """Collective thrust (N) and body moments (N m) produced by the rotor speeds."""
    A = veh.allocation
    wrench = np.zeros(4)
    for j in range(4):
        fj = veh.thrust_coefficient * rotor_speeds[j] * rotor_speeds[j]
        for i in range(4):
            wrench[i] += A[i, j] * fj
    return wrench[0], wrench[1:4].copy()


@njit(cache=True)
def drag_force_world(R, v_world, veh):
    """Linear body drag, F_body = -D R^T v, expressed in the world frame."""
    return mv3(R, -veh.drag_body * mtv3(R, v_world))


@njit(cache=True)
def state_derivative_into(x, rotor_cmd, veh, dx):
    """Write the time derivative of the 22-element state for a held rotor command (rad/s) into dx."""
    R = x[6:15].reshape(3, 3)
    w = x[15:18]
    f, M = body_wrench(x[18:22], veh)
    drag = drag_force_world(R, x[3:6], veh)
    inv_m = 1.0 / veh.mass_kg
    for i in range(3):
        dx[i] = x[3 + i]
        dx[3 + i] = (f * R[i, 2] + drag[i]) * inv_m
        dx[6 + 3 * i] = R[i, 1] * w[2] - R[i, 2] * w[1]  # R hat(omega)
        dx[7 + 3 * i] = R[i, 2] * w[0] - R[i, 0] * w[2]
        dx[8 + 3 * i] = R[i, 0] * w[1] - R[i, 1] * w[0]
    dx[5] -= GRAVITY_M_S2
    J, Ji = veh.inertia_kg_m2, veh.inertia_inv
    Jw = mv3(J, w)
    gyro0 = M[0] - (w[1] * Jw[2] - w[2] * Jw[1])
    gyro1 = M[1] - (w[2] * Jw[0] - w[0] * Jw[2])
    gyro2 = M[2] - (w[0] * Jw[1] - w[1] * Jw[0])
    for i in range(3):
        dx[15 + i] = Ji[i, 0] * gyro0 + Ji[i, 1] * gyro1 + Ji[i, 2] * gyro2
    tau = veh.motor_time_constant_s
    for i in range(4):
        if tau > 0.0:
            target = min(max(rotor_cmd[i], veh.rotor_speed_min_rad_s), veh.rotor_speed_max_rad_s)
            dx[18 + i] = (target - x[18 + i]) / tau
        else:
            dx[18 + i] = 0.0


@njit(cache=True)
def state_derivative(x, rotor_cmd, veh):
    """Time derivative of the 22-element state for a held rotor-speed command (rad/s)."""
    dx = np.empty(22)
    state_derivative_into(x, rotor_cmd, veh, dx)
    return dx


@njit(cache=True)
def rk4_step(x, rotor_cmd, dt, veh):
    """One RK4 step of length dt (s) with the rotor command held; returns the new state."""
    x0 = x.copy()
    if veh.motor_time_constant_s <= 0.0:
        x0[18:22] = clip_rotor_speeds(rotor_cmd, veh)
    k = np.empty((4, 22))
    xs = np.empty(22)
    state_derivative_into(x0, rotor_cmd, veh, k[0])
    for stage, frac in ((1, 0.5), (2, 0.5), (3, 1.0)):
        for i in range(22):
            xs[i] = x0[i] + frac * dt * k[stage - 1, i]
        state_derivative_into(xs, rotor_cmd, veh, k[stage])
    out = np.empty(22)
    for i in range(22):
        out[i] = x0[i] + (dt / 6.0) * (k[0, i] + 2.0 * k[1, i] + 2.0 * k[2, i] + k[3, i])
    out[6:15] = orthonormalize(out[6:15].reshape(3, 3)).reshape(9)
    return out
