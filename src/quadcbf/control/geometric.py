"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch 2010), ENU z-up, velocity form.

    v_nom = v_d - (k_x/k_v) e_x                    (nominal velocity; a safety filter may replace it)
    F_d   = k_v (v_cmd - v) + m a_d + m g e3 + F_drag_ff
    f     = F_d . R e3
    e_R   = 1/2 vee(R_d^T R - R^T R_d),  e_Omega = Omega - R^T R_d Omega_d
    M     = -k_R e_R - k_Omega e_Omega + Omega x J Omega - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_d')
With v_cmd = v_nom, F_d is exactly Lee's -k_x e_x - k_v e_v + m g e3 + m a_d.
The drag feed-forward cancels the known body drag at the measured velocity, so that the
closed velocity loop is v' = a_d + (k_v/m)(v_cmd - v), the model the safety filters use.
Omega_d and Omega_d' come from F_d' = m j_d and F_d'' = m s_d (differential flatness).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.control.allocation import allocate_thrusts, thrusts_to_rotor_speeds
from quadcbf.control.flatness import desired_attitude
from quadcbf.dynamics.rigid_body import drag_force_world
from quadcbf.math3d import cross, mm3, mtm3, mtv3, mv3
from quadcbf.vehicle import GRAVITY_M_S2

# Columns of the reference row the compiled kernels read (see ``reference_table``).
REF_POS, REF_VEL, REF_ACC, REF_JERK, REF_SNAP, REF_YAW, REF_YAW_RATE, REF_YAW_ACC = 0, 3, 6, 9, 12, 15, 16, 17
REF_WIDTH = 18


def reference_table(trajectory, times_s: np.ndarray) -> np.ndarray:
    """Sample a trajectory at the control ticks into the flat (n, REF_WIDTH) table the loop reads."""
    ref = trajectory.sample(np.asarray(times_s, dtype=float))
    table = np.empty((len(times_s), REF_WIDTH))
    table[:, REF_POS:REF_POS + 3] = ref.position
    table[:, REF_VEL:REF_VEL + 3] = ref.velocity
    table[:, REF_ACC:REF_ACC + 3] = ref.acceleration
    table[:, REF_JERK:REF_JERK + 3] = ref.jerk
    table[:, REF_SNAP:REF_SNAP + 3] = ref.snap
    table[:, REF_YAW] = ref.yaw
    table[:, REF_YAW_RATE] = ref.yaw_rate
    table[:, REF_YAW_ACC] = ref.yaw_acceleration
    return table


@njit(cache=True)
def nominal_velocity(x, ref_row, gains):
    """v_nom = v_d - (k_x / k_v) (p - p_d), world frame (m/s)."""
    return ref_row[REF_VEL:REF_VEL + 3] - (gains[0] / gains[1]) * (x[0:3] - ref_row[REF_POS:REF_POS + 3])


@njit(cache=True)
def desired_force(x, ref_row, v_cmd, gains, veh):
    """F_d (N, world) for a commanded velocity, with the optional drag feed-forward."""
    m = veh.mass_kg
    F = gains[1] * (v_cmd - x[3:6]) + m * ref_row[REF_ACC:REF_ACC + 3]
    F[2] += m * GRAVITY_M_S2
    if gains[5] > 0.0:
        F -= drag_force_world(x[6:15].reshape(3, 3), x[3:6], veh)
    return F


@njit(cache=True)
def attitude_control(x, F, ref_row, gains, veh):
    """Collective thrust f (N) and body moments M (N m) for a desired force F_d."""
    R = x[6:15].reshape(3, 3)
    omega = x[15:18]
    J = veh.inertia_kg_m2
    m = veh.mass_kg
    if gains[4] > 0.0:
        F1 = m * ref_row[REF_JERK:REF_JERK + 3]
        F2 = m * ref_row[REF_SNAP:REF_SNAP + 3]
        if gains[5] > 0.0:  # derivative of the drag feed-forward along the reference
            F1 = F1 + mv3(R, veh.drag_body * mtv3(R, ref_row[REF_ACC:REF_ACC + 3]))
            F2 = F2 + mv3(R, veh.drag_body * mtv3(R, ref_row[REF_JERK:REF_JERK + 3]))
        yaw_rate, yaw_acc = ref_row[REF_YAW_RATE], ref_row[REF_YAW_ACC]
    else:
        F1 = np.zeros(3)
        F2 = np.zeros(3)
        yaw_rate, yaw_acc = 0.0, 0.0
    Rd, omega_d, omega_d_dot = desired_attitude(F, F1, F2, ref_row[REF_YAW], yaw_rate, yaw_acc, R)
    f = F[0] * R[0, 2] + F[1] * R[1, 2] + F[2] * R[2, 2]
    RdtR = mtm3(Rd, R)  # e_R = 1/2 vee(Rd^T R - R^T Rd), and R^T Rd = (Rd^T R)^T
    e_R = np.array([RdtR[2, 1] - RdtR[1, 2], RdtR[0, 2] - RdtR[2, 0], RdtR[1, 0] - RdtR[0, 1]]) * 0.5
    w_d = mtv3(RdtR, omega_d)
    e_omega = omega - w_d
    M = (-gains[2] * e_R - gains[3] * e_omega + cross(omega, mv3(J, omega))
         - mv3(J, cross(omega, w_d) - mtv3(RdtR, omega_d_dot)))
    return f, M


@njit(cache=True)
def control_step(x, ref_row, v_cmd, gains, veh):
    """Full law for a commanded velocity: returns (rotor speed command rad/s, thrusts N, f N, M N m)."""
    F = desired_force(x, ref_row, v_cmd, gains, veh)
    f, M = attitude_control(x, F, ref_row, gains, veh)
    thrusts = allocate_thrusts(f, M, veh)
    return thrusts_to_rotor_speeds(thrusts, veh), thrusts, f, M
