"""Barrier functions on relative kinematics, as pure compiled functions.

Every barrier here reduces to one condition that is affine in the relative acceleration:
    g . a_rel + c0 >= 0
which the row builders turn into a linear inequality on the decision variable.

Collision cone (Tayal et al. 2023; seed eq. 20), for p_rel = c - q, v_rel = c' - q':
    h = p_rel . v_rel + |v_rel| sqrt(|p_rel|^2 - r^2)
    condition h' + kappa h >= 0  ->  g = dh/dv_rel,  c0 = dh/dp_rel . v_rel + kappa h
|v_rel| is smoothed as sqrt(|v_rel|^2 + eps^2) so the gradient exists at v_rel = 0.

The cone is homogeneous of degree one in the relative speed: at a given direction h grows with |v_rel|, so
h' + kappa h >= 0 lets a fast vehicle shed speed no faster than e-fold per 1/kappa, and counts braking as
losing safety. A vehicle sinking past an obstacle at its height (heavier than modelled, a down-gust) is then
pushed further down: braking the sink shrinks |v_rel| s, so the minimal correction keeps the sink. The
normalised cone h~ = h / |v_rel|_eps = p_rel . v_rel / |v_rel|_eps + s has the same zero set (the same cone)
but depends on the direction of v_rel only: braking never lowers it, and its condition h~' + kappa h~ >= 0 is
h' + kappa h >= h (|v_rel|_eps)' / |v_rel|_eps, i.e. g~ = dh/dv_rel - h v_rel / |v_rel|_eps^2 with the same c0
(after multiplying by |v_rel|_eps > 0). The robust filters use it (safety/robust.py); the nominal filter keeps
the seed's h, so its flights are the paper's.

Distance, second order (HOCBF): h0 = |p_rel|^2 - r^2, psi1 = h0' + kappa h0,
    condition psi1' + kappa psi1 >= 0 -> g = 2 p_rel, c0 = 2|v_rel|^2 + 4 kappa p_rel.v_rel + kappa^2 h0

Inside the safe radius (|p_rel| <= r) h is undefined; both barriers switch to an escape
condition on the separation d = |p_rel|: d'' >= k_e (v_escape - d'), which drives the
separation rate up to v_escape at the escape gain k_e (rows.py), faster than kappa.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf import vec3

# Smoothing of |v_rel| in the collision cone, sqrt(|v_rel|^2 + eps^2). It keeps the row's normal
# well defined near v_rel = 0 (where v_rel/|v_rel| would jump) and stays safe: a head-on approach
# is allowed only at |v_rel| <= eps sqrt(|p_rel|^2 - r^2) / r, which is zero on the safe radius
# (where h = p_rel . v_rel >= 0 forbids closing). The exact cone (eps -> 0) forbids a vehicle at
# rest from accelerating towards any obstacle, however far: with several obstacles ahead that
# stalls the flight (measured on sec7_three_cylinders: 1e-3 stalled for the whole flight, 0.1 left
# 4.9 m to the goal, 0.5 reached it). 0.5 m/s is a braking envelope of s >= 1.6 |v| at r = 0.8 m.
SMOOTHING_EPS_M_S = 0.5


@njit(cache=True)
def collision_cone(p_rel, v_rel, r, eps):
    """h, dh/dp_rel, dh/dv_rel of the collision-cone barrier (requires |p_rel| > r); arrays or 3-tuples in,
    3-tuples out (no allocation: the rows call it every tick)."""
    s = np.sqrt(vec3.dot(p_rel, p_rel) - r * r)
    vn = np.sqrt(vec3.dot(v_rel, v_rel) + eps * eps)
    h = vec3.dot(p_rel, v_rel) + vn * s
    dh_dp = vec3.add(v_rel, vec3.scale(vn / s, p_rel))
    dh_dv = vec3.add(p_rel, vec3.scale(s / vn, v_rel))
    return h, dh_dp, dh_dv


@njit(cache=True)
def cone_condition(p_rel, v_rel, r, kappa, eps, normalized):
    """(h, g, c0) of the collision-cone condition g . a_rel + c0 >= 0, for h or, ``normalized``, for
    h / |v_rel|_eps (module docstring; the row is the same up to the positive factor 1 / |v_rel|_eps, which
    the row builders normalise away). g a 3-tuple."""
    h, dh_dp, dh_dv = collision_cone(p_rel, v_rel, r, eps)
    g = dh_dv
    if normalized:
        vn2 = vec3.dot(v_rel, v_rel) + eps * eps
        g = vec3.sub(dh_dv, vec3.scale(h / vn2, v_rel))
    return h, g, vec3.dot(dh_dp, v_rel) + kappa * h


@njit(cache=True)
def distance_condition(p_rel, v_rel, r, kappa):
    """(h0, g, c0) of the second-order distance condition g . a_rel + c0 >= 0 (g a 3-tuple)."""
    h0 = vec3.dot(p_rel, p_rel) - r * r
    pv = vec3.dot(p_rel, v_rel)
    return h0, vec3.scale(2.0, p_rel), 2.0 * vec3.dot(v_rel, v_rel) + 4.0 * kappa * pv + kappa * kappa * h0


@njit(cache=True)
def escape_condition(p_rel, v_rel, direction, kappa, v_escape):
    """(h, g, c0) of d'' >= kappa (v_escape - d'), with d' = direction . v_rel (g = direction, a 3-tuple).

    ``direction`` is the unit vector from the vehicle towards the obstacle's nearest axis point.
    The returned h is the separation rate minus v_escape (negative while escaping).
    """
    rate = vec3.dot(direction, v_rel)
    return rate - v_escape, vec3.tup(direction), kappa * (rate - v_escape)


@njit(cache=True)
def unit_or_fallback(p, fallback):
    """p/|p| as a 3-tuple, or the unit ``fallback`` (a 3-tuple) when p is too short to have a direction."""
    n = vec3.norm(p)
    if n < 1e-9:
        return vec3.tup(fallback)
    return (p[0] / n, p[1] / n, p[2] / n)
