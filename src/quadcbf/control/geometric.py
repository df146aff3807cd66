"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch 2010), ENU z-up, velocity form.

    v_nom = v_d - (k_x/k_v) e_x - (k_i/k_v) e_i    (nominal velocity; a safety filter may replace it)
    F_d   = k_v (v_cmd - v) + m a_d + m g e3 + F_drag_ff
    f     = F_d . R e3
    e_R   = 1/2 vee(R_d^T R - R^T R_d),  e_Omega = Omega - R^T R_d Omega_d
    M     = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d')
With v_cmd = v_nom, F_d is exactly Lee's -k_x e_x - k_v e_v + m g e3 + m a_d.
The drag feed-forward cancels the known body drag at the measured velocity, so that the
closed velocity loop is v' = a_d + (k_v/m)(v_cmd - v), the model the safety filters use.
Omega_d and Omega_d' come from F_d' = m j_d and F_d'' = m s_d (differential flatness).
e_i is the integral of the position error (control/integral.py; k_i = 0 by default). Without the moment
feed-forward (``moment_feedforward`` off, the Pegasus example the seed flew) M = -k_R e_R - k_Omega e_Omega.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf import math3d as V
from quadcbf.control.allocation import allocate_thrusts_into, thrusts_to_rotor_speeds_into
from quadcbf.control.flatness import attitude_from_force
from quadcbf.trajectories.base import (  # the reference row's columns, also re-exported from here
    REF_ACC,
    REF_JERK,
    REF_POS,
    REF_SNAP,
    REF_VEL,
    REF_WIDTH,
    REF_YAW,
    REF_YAW_ACC,
    REF_YAW_RATE,
)
from quadcbf.vehicle import GRAVITY_M_S2

FEEDFORWARD_FADE_WEIGHTS = 0.1
"""Below this fraction of the weight m g, |F_d|, the rate feed-forward fades as (|F_d| / (0.1 m g))^2.
Omega_d grows like |F_d'| / |F_d| as the desired force vanishes (a free-fall reference, where b3d is
undefined); the fade bounds it and leaves every flight with |F_d| above 0.1 m g unchanged."""


def reference_table(trajectory, times_s: np.ndarray) -> np.ndarray:
    """Sample a trajectory at the control ticks into the flat (n, REF_WIDTH) table the loop reads."""
    table = np.empty((len(times_s), REF_WIDTH))
    reference_table_into(trajectory, times_s, table)
    return table


def reference_table_into(trajectory, times_s: np.ndarray, table: np.ndarray) -> None:
    """``reference_table`` written into ``table`` (n, REF_WIDTH): by the trajectory's own ``reference_into``
    where it has one (minimum snap: one compiled pass), else from its ``sample``."""
    into = getattr(trajectory, "reference_into", None)
    if into is not None:
        into(times_s, table)
        return
    ref = trajectory.sample(np.asarray(times_s, dtype=float))
    table[:, REF_POS:REF_POS + 3] = ref.position
    table[:, REF_VEL:REF_VEL + 3] = ref.velocity
    table[:, REF_ACC:REF_ACC + 3] = ref.acceleration
    table[:, REF_JERK:REF_JERK + 3] = ref.jerk
    table[:, REF_SNAP:REF_SNAP + 3] = ref.snap
    table[:, REF_YAW] = ref.yaw
    table[:, REF_YAW_RATE] = ref.yaw_rate
    table[:, REF_YAW_ACC] = ref.yaw_acceleration


@njit(cache=True)
def nominal_velocity(x, ref_row, gains):
    """v_nom = v_d - (k_x / k_v) (p - p_d), world frame (m/s)."""
    out = np.empty(3)
    nominal_velocity_into(x, ref_row, gains, out)
    return out


@njit(cache=True, inline="always")
def nominal_velocity_into(x, ref_row, gains, out):
    """nominal_velocity written into ``out`` (3,): the flight loop's form, without an allocation."""
    pull = gains.k_position / gains.k_velocity
    for a in range(3):
        out[a] = ref_row[REF_VEL + a] - pull * (x[a] - ref_row[REF_POS + a])


@njit(cache=True, inline="always")
def _columns(x):
    """Columns of R (body to world) from the row-major state entries 6:15, as tuples."""
    return (x[6], x[9], x[12]), (x[7], x[10], x[13]), (x[8], x[11], x[14])


@njit(cache=True, inline="always")
def _drag_world(r0, r1, r2, drag, v):
    """R D R^T v: the world-frame drag matrix applied to v (drag force is its negative)."""
    vb = V.mat_t_vec(r0, r1, r2, v)
    return V.mat_vec(r0, r1, r2, (drag[0] * vb[0], drag[1] * vb[1], drag[2] * vb[2]))


@njit(cache=True, inline="always")
def desired_force(x, ref_row, v_cmd, gains, veh):
    """F_d (N, world, a 3-tuple) for a commanded velocity, with the optional drag feed-forward."""
    m = veh.mass_kg
    kv = gains.k_velocity
    F = (kv * (v_cmd[0] - x[3]) + m * ref_row[REF_ACC], kv * (v_cmd[1] - x[4]) + m * ref_row[REF_ACC + 1],
         kv * (v_cmd[2] - x[5]) + m * ref_row[REF_ACC + 2] + m * GRAVITY_M_S2)
    if gains.drag_feedforward:
        r0, r1, r2 = _columns(x)
        F = V.add(F, _drag_world(r0, r1, r2, veh.drag_body, (x[3], x[4], x[5])))
    return F


@njit(cache=True, inline="always")
def attitude_control(x, F, ref_row, gains, veh):
    """Collective thrust f (N) and body moments M (N m, a 3-tuple) for a desired force F_d."""
    r0, r1, r2 = _columns(x)
    w = (x[15], x[16], x[17])
    J = veh.inertia_kg_m2
    m = veh.mass_kg
    Ft = V.tup(F)
    if gains.flatness_feedforward:
        F1 = V.scale(m, V.tup(ref_row[REF_JERK:REF_JERK + 3]))
        F2 = V.scale(m, V.tup(ref_row[REF_SNAP:REF_SNAP + 3]))
        if gains.drag_feedforward:  # derivative of the drag feed-forward along the reference
            F1 = V.add(F1, _drag_world(r0, r1, r2, veh.drag_body, V.tup(ref_row[REF_ACC:REF_ACC + 3])))
            F2 = V.add(F2, _drag_world(r0, r1, r2, veh.drag_body, V.tup(ref_row[REF_JERK:REF_JERK + 3])))
        fade = min(1.0, (V.norm3(Ft) / (FEEDFORWARD_FADE_WEIGHTS * m * GRAVITY_M_S2)) ** 2)
        F1, F2 = V.scale(fade, F1), V.scale(fade, F2)
        yaw_rate, yaw_acc = ref_row[REF_YAW_RATE], ref_row[REF_YAW_ACC]
    else:
        F1 = F2 = (0.0, 0.0, 0.0)
        yaw_rate, yaw_acc = 0.0, 0.0
    d0, d1, d2, omega_d, omega_d_dot = attitude_from_force(Ft, F1, F2, ref_row[REF_YAW], yaw_rate, yaw_acc,
                                                           r2, r0)
    f = V.dot3(Ft, r2)
    # e_R = 1/2 vee(Rd^T R - R^T Rd); (Rd^T R)_{ij} = d_i . r_j
    e_R = (0.5 * (V.dot3(d2, r1) - V.dot3(d1, r2)),
           0.5 * (V.dot3(d0, r2) - V.dot3(d2, r0)),
           0.5 * (V.dot3(d1, r0) - V.dot3(d0, r1)))
    # R^T Rd Omega_d: Rd Omega_d in the world, then into the body
    w_d = V.mat_t_vec(r0, r1, r2, V.mat_vec(d0, d1, d2, omega_d))
    w_d_dot = V.mat_t_vec(r0, r1, r2, V.mat_vec(d0, d1, d2, omega_d_dot))
    e_w = V.sub(w, w_d)
    Jw = (J[0, 0] * w[0] + J[0, 1] * w[1] + J[0, 2] * w[2],
          J[1, 0] * w[0] + J[1, 1] * w[1] + J[1, 2] * w[2],
          J[2, 0] * w[0] + J[2, 1] * w[1] + J[2, 2] * w[2])
    if not gains.moment_feedforward:  # the Pegasus example's law: -k_R e_R - k_Omega e_Omega only
        return f, V.sub(V.scale(-gains.k_attitude, e_R), V.scale(gains.k_angular_rate, e_w))
    ff = V.sub(V.cross(w, w_d), w_d_dot)
    Jff = (J[0, 0] * ff[0] + J[0, 1] * ff[1] + J[0, 2] * ff[2],
           J[1, 0] * ff[0] + J[1, 1] * ff[1] + J[1, 2] * ff[2],
           J[2, 0] * ff[0] + J[2, 1] * ff[1] + J[2, 2] * ff[2])
    M = V.sub(V.add(V.scale(-gains.k_attitude, e_R), V.sub(V.cross(w, Jw), V.scale(gains.k_angular_rate, e_w))), Jff)
    return f, M


@njit(cache=True)
def control_step(x, ref_row, v_cmd, gains, veh):
    """Full law for a commanded velocity: returns (rotor speed command rad/s, thrusts N, f N, M N m)."""
    rotor, thrusts = np.empty(4), np.empty(4)
    f, M = control_step_into(x, ref_row, v_cmd, gains, veh, rotor, thrusts)
    return rotor, thrusts, f, V.arr(M)


@njit(cache=True, inline="always")
def control_step_into(x, ref_row, v_cmd, gains, veh, rotor_out, thrusts_out):
    """control_step into the flight's buffers ``rotor_out`` and ``thrusts_out`` (4,); returns (f, M 3-tuple).
    The law's arithmetic runs on tuples and scalars: no heap allocation in the tick."""
    F = desired_force(x, ref_row, v_cmd, gains, veh)
    f, M = attitude_control(x, F, ref_row, gains, veh)
    allocate_thrusts_into(f, M, veh, thrusts_out)
    thrusts_to_rotor_speeds_into(thrusts_out, veh, rotor_out)
    return f, M
