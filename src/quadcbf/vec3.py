"""3-vectors as tuples for the hot compiled kernels.

Numba keeps tuples in registers, while every small numpy array is a heap allocation; in the
controller that difference is most of the cost. Matrices are tuples of three column vectors.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def tup(a):
    return (a[0], a[1], a[2])


@njit(cache=True, inline="always")
def arr(a):
    out = np.empty(3)
    out[0], out[1], out[2] = a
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
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit(cache=True, inline="always")
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True, inline="always")
def norm(a):
    return np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True, inline="always")
def mat_t_vec(c0, c1, c2, v):
    """M^T v for M with columns c0, c1, c2."""
    return (dot(c0, v), dot(c1, v), dot(c2, v))


@njit(cache=True, inline="always")
def mat_vec(c0, c1, c2, v):
    """M v for M with columns c0, c1, c2."""
    return add(add(scale(v[0], c0), scale(v[1], c1)), scale(v[2], c2))
