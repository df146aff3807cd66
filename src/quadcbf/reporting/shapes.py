"""Obstacle outlines for drawing: 3D wireframe meshes and XY footprints, optionally inflated.

A sphere's footprint is a circle; a cylinder's is the convex hull of its two end discs projected onto
XY (a circle for a vertical axis, a rounded band for a tilted one). Unbounded cylinders are cut to
``extent_m`` about their centre so they can be drawn at all.
"""

from __future__ import annotations

import numpy as np

from quadcbf.safety.obstacles import Obstacle

N_AROUND = 48


def is_vertical(ob: Obstacle) -> bool:
    return ob.shape == "sphere" or abs(abs(float(ob.axis[2])) - 1.0) < 1e-9


def is_moving(ob: Obstacle) -> bool:
    return bool(np.any(ob.velocity_m_s != 0.0))


def half_length_m(ob: Obstacle, extent_m: float) -> float:
    """Half the drawn length of a cylinder: its own, or ``extent_m`` when unbounded."""
    return 0.5 * ob.height_m if np.isfinite(ob.height_m) else extent_m


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``axis`` to an orthonormal frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u)
    return u, np.cross(axis, u)


def _hull_2d(points: np.ndarray) -> np.ndarray:
    """Convex hull (counter-clockwise, monotone chain) of (n, 2) points."""
    pts = sorted(map(tuple, np.round(points, 12)))

    def half(seq):
        out: list = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(reversed(pts))
    return np.array(lower[:-1] + upper[:-1])


def footprint_xy(ob: Obstacle, center: np.ndarray, inflate_m: float = 0.0, extent_m: float = 10.0) -> np.ndarray:
    """Closed outline (k, 2) of the obstacle (radius + inflate_m) seen from above, centred at ``center``."""
    radius = ob.radius_m + inflate_m
    theta = np.linspace(0.0, 2.0 * np.pi, N_AROUND + 1)
    if is_vertical(ob):
        return center[:2] + radius * np.column_stack([np.cos(theta), np.sin(theta)])
    u, w = _basis(ob.axis)
    ring = radius * (np.outer(np.cos(theta), u) + np.outer(np.sin(theta), w))
    h = half_length_m(ob, extent_m) + inflate_m
    ends = np.vstack([center + h * ob.axis + ring, center - h * ob.axis + ring])
    hull = _hull_2d(ends[:, :2])
    return np.vstack([hull, hull[:1]])


def sphere_mesh(center: np.ndarray, radius: float, n_u: int = 16, n_v: int = 9) -> tuple[np.ndarray, ...]:
    """(X, Y, Z) grids of a sphere for a wireframe."""
    u = np.linspace(0.0, 2.0 * np.pi, n_u)
    v = np.linspace(0.0, np.pi, n_v)
    return (center[0] + radius * np.outer(np.cos(u), np.sin(v)),
            center[1] + radius * np.outer(np.sin(u), np.sin(v)),
            center[2] + radius * np.outer(np.ones_like(u), np.cos(v)))


def cylinder_mesh(ob: Obstacle, center: np.ndarray, extent_m: float = 10.0,
                  n_u: int = 16, n_z: int = 4) -> tuple[np.ndarray, ...]:
    """(X, Y, Z) grids of a cylinder's side along its axis, with its true (or cut) length."""
    u, w = _basis(ob.axis)
    theta = np.linspace(0.0, 2.0 * np.pi, n_u)
    h = half_length_m(ob, extent_m)
    s = np.linspace(-h, h, n_z)
    ring = ob.radius_m * (np.outer(np.cos(theta), u) + np.outer(np.sin(theta), w))   # (n_u, 3)
    grid = center + ring[:, None, :] + s[None, :, None] * ob.axis                    # (n_u, n_z, 3)
    return grid[..., 0], grid[..., 1], grid[..., 2]


def obstacle_mesh(ob: Obstacle, center: np.ndarray, extent_m: float = 10.0) -> tuple[np.ndarray, ...]:
    return sphere_mesh(center, ob.radius_m) if ob.shape == "sphere" else cylinder_mesh(ob, center, extent_m)
