"""The small-vector and rotation library of the whole package (compiled, pure functions).

3-vectors two ways, one set of names: ``add``, ``sub``, ``scale``, ``cross``, ``mat_vec``, ``mat_t_vec``,
``tup`` take arrays or tuples and return 3-tuples, which numba keeps in registers (the per-tick kernels use
them: every small numpy array is a heap allocation); ``cross3``, ``mv3``, ``mtv3``, ``mm3`` and ``vee`` return
arrays, for code off the per-tick path; ``dot3`` and ``norm3`` take either. A matrix for the tuple
functions is its three columns.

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
def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b as an array."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit(cache=True, inline="always")
def dot3(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def norm3(a) -> float:
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True, inline="always")
def tup(a):
    return (a[0], a[1], a[2])


@njit(cache=True, inline="always")
def arr(a):
    """A 3-vector (tuple or array) as a new array."""
    out = np.empty(3)
    for i in range(3):
        out[i] = a[i]
    return out


@njit(cache=True, inline="always")
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit(cache=True, inline="always")
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit(cache=True, inline="always")
def scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit(cache=True, inline="always")
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def mat_t_vec(c0, c1, c2, v):
    """M^T v for M with columns c0, c1, c2."""
    return (dot3(c0, v), dot3(c1, v), dot3(c2, v))


@njit(cache=True, inline="always")
def mat_vec(c0, c1, c2, v):
    """M v for M with columns c0, c1, c2."""
    return add(add(scale(v[0], c0), scale(v[1], c1)), scale(v[2], c2))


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
    bc, ca, ab = cross3(b, c), cross3(c, a), cross3(a, b)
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


@njit(cache=True, error_model="numpy")
def exp_so3_into(w0: float, w1: float, w2: float, out: np.ndarray) -> None:
    """out (3, 3) = exp(hat(w)), Rodrigues' formula with half-angle factors (accurate down to w = 0).

    exp(hat(w)) = I + a hat(w) + b hat(w)^2, a = sin(t)/t, b = (1 - cos t)/t^2 = 2 sin^2(t/2)/t^2, t = |w|.
    """
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    if t2 < 1e-12:  # the series: the next terms are t^4/120 and t^4/720
        a = 1.0 - t2 / 6.0
        b = 0.5 - t2 / 24.0
    else:
        t = np.sqrt(t2)
        s, c = np.sin(0.5 * t), np.cos(0.5 * t)
        a = 2.0 * s * c / t
        b = 2.0 * s * s / t2
    out[0, 0] = 1.0 + b * (w0 * w0 - t2)
    out[0, 1] = -a * w2 + b * w0 * w1
    out[0, 2] = a * w1 + b * w0 * w2
    out[1, 0] = a * w2 + b * w0 * w1
    out[1, 1] = 1.0 + b * (w1 * w1 - t2)
    out[1, 2] = -a * w0 + b * w1 * w2
    out[2, 0] = -a * w1 + b * w0 * w2
    out[2, 1] = a * w0 + b * w1 * w2
    out[2, 2] = 1.0 + b * (w2 * w2 - t2)


@njit(cache=True, error_model="numpy")
def log_so3(R: np.ndarray) -> tuple[float, float, float]:
    """The rotation vector w (|w| <= pi) with exp(hat(w)) = R, for a (3, 3) rotation matrix.

    From the skew part sin(t) n and the trace cos(t) by atan2 (accurate at small angles); within
    about 8 deg of a half turn, where the skew part vanishes, the axis comes from the symmetric part.
    """
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    s0, s1, s2 = 0.5 * (R[2, 1] - R[1, 2]), 0.5 * (R[0, 2] - R[2, 0]), 0.5 * (R[1, 0] - R[0, 1])
    sn = np.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    t = np.arctan2(sn, c)
    if c > -0.99:
        k = 1.0 + t * t / 6.0 if sn < 1e-6 else t / sn  # t / sin t
        return k * s0, k * s1, k * s2
    # near a half turn: (R + R^T)/2 = c I + (1 - c) n n^T; the largest diagonal entry gives a stable axis
    i = 0
    if R[1, 1] > R[i, i]:
        i = 1
    if R[2, 2] > R[i, i]:
        i = 2
    ni = np.sqrt(max((R[i, i] - c) / (1.0 - c), 0.0))
    d = 2.0 * (1.0 - c) * ni
    n0 = ni if i == 0 else (R[i, 0] + R[0, i]) / d
    n1 = ni if i == 1 else (R[i, 1] + R[1, i]) / d
    n2 = ni if i == 2 else (R[i, 2] + R[2, i]) / d
    if n0 * s0 + n1 * s1 + n2 * s2 < 0.0:  # the skew part fixes the sign (sin t >= 0)
        t = -t
    return t * n0, t * n1, t * n2
