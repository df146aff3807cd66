"""Small rotation helpers shared by dynamics, control and safety (compiled, pure functions).

Rotation matrices map body (FLU) to world (ENU). Euler angles are roll-pitch-yaw about
fixed x-y-z (R = Rz(yaw) Ry(pitch) Rx(roll)), in radians.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def vee(S: np.ndarray) -> np.ndarray:
    """Inverse of hat for a skew-symmetric matrix."""
    out = np.empty(3)
    out[0] = S[2, 1]
    out[1] = S[0, 2]
    out[2] = S[1, 0]
    return out


@njit(cache=True)
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True)
def dot3(a: np.ndarray, b: np.ndarray) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True)
def norm3(a: np.ndarray) -> float:
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True)
def mv3(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A @ x for a 3x3 matrix, without BLAS (small products are dominated by call overhead)."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2]
    return out


@njit(cache=True)
def mtv3(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A.T @ x for a 3x3 matrix."""
    out = np.empty(3)
    for i in range(3):
        out[i] = A[0, i] * x[0] + A[1, i] * x[1] + A[2, i] * x[2]
    return out


@njit(cache=True)
def mm3(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B for 3x3 matrices."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


@njit(cache=True)
def orthonormalize(R: np.ndarray) -> np.ndarray:
    """Nearest rotation to a nearly orthonormal R (one Newton step of the polar decomposition).

    R <- (R + R^-T) / 2, with R^-T = [b x c, c x a, a x b] / det R for columns a, b, c.
    Quadratically convergent: a drift of 1e-8 per step leaves 1e-16 after the step.
    """
    a, b, c = R[:, 0], R[:, 1], R[:, 2]
    bc, ca, ab = cross(b, c), cross(c, a), cross(a, b)
    det = a[0] * bc[0] + a[1] * bc[1] + a[2] * bc[2]
    out = np.empty((3, 3))
    for i in range(3):
        out[i, 0] = 0.5 * (R[i, 0] + bc[i] / det)
        out[i, 1] = 0.5 * (R[i, 1] + ca[i] / det)
        out[i, 2] = 0.5 * (R[i, 2] + ab[i] / det)
    return out


@njit(cache=True)
def rpy_to_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    R = np.empty((3, 3))
    R[0, 0] = cy * cp
    R[0, 1] = cy * sp * sr - sy * cr
    R[0, 2] = cy * sp * cr + sy * sr
    R[1, 0] = sy * cp
    R[1, 1] = sy * sp * sr + cy * cr
    R[1, 2] = sy * sp * cr - cy * sr
    R[2, 0] = -sp
    R[2, 1] = cp * sr
    R[2, 2] = cp * cr
    return R


def rotation_to_rpy(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (rad) of one matrix (3, 3) or a stack (n, 3, 3)."""
    R = np.asarray(R)
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = -np.arcsin(np.clip(R[..., 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def tilt_angle(R: np.ndarray) -> np.ndarray:
    """Angle (rad) between body z and world z for one matrix or a stack."""
    return np.arccos(np.clip(np.asarray(R)[..., 2, 2], -1.0, 1.0))
