"""Declared uncertainty and the rows it tightens: what the filter must hold for every disturbance, estimate
error and delay within the bounds of ``[safety]`` (derivations below; safety/config.py has the keys).

For one obstacle (or the ground) every barrier row is the affine condition g . a_rel + c0 >= 0
(barriers.py). The bounds enter as follows.

- Position and obstacle errors, |p_hat - p| <= E_p and |c_hat - c| <= E_o: the true separation is at least
  the estimated one minus E_p + E_o, so every safe radius grows by E_p + E_o ("inflation_m").
- Latency tau: the command computed now acts from tau on, and until then the vehicle moves by at most
  |v_rel| tau + a_max tau^2 / 2 relative to the obstacle (a_max the vehicle's largest acceleration plus
  gravity's share); each safe radius grows by that amount, evaluated at the tick's relative speed.
- A bounded disturbance, |d| <= D, on the relative acceleration: g . (a_rel + d) + c0 >= 0 for every such d
  iff g . a_rel + c0 >= |g| D, so the right-hand side gives up |g| D.
- A velocity error |v_hat - v| <= E_v: a barrier b(v) with |db/dv| = |g| has b(v) >= b(v_hat) - |g| E_v, so
  keeping b(v_hat) - |g| E_v >= 0 invariant keeps b >= 0: the condition b' + kappa (b - |g| E_v) >= 0 gives
  up kappa |g| E_v more (the variation of |g| itself is neglected).

Why the disturbance does not tighten the collision-cone row itself. The cone h = p.v + |v|_eps s certifies
the direction of the relative velocity, not the distance. For a vehicle at rest h = eps s and |g| = |p| ~ s,
so the row's slack, kappa h / |g| ~ kappa eps (0.5 m/s^2 at kappa = 1, in acceleration units), is the same
at every distance, while the disturbance costs D: with D = 2-4 m/s^2 every obstacle, however far, would push
a hovering vehicle away (measured before this module: flights ended 6-13 m off the goal or flipped). The
robust guarantee is carried instead by a second row per obstacle, the second-order distance CBF
h0 = |p|^2 - r^2, psi = h0' + k h0, with the worst-case terms above:

    psi' + k psi >= |g| (D + k E_v),   g = 2 p,

which keeps psi >= 0, hence h0 >= 0 (the distance itself), forward invariant for every admissible d and
v_hat (continuous time). Its slack at rest grows as k^2 (|p|^2 - r^2) against the 2 |p| (D + k E_v) it must
pay, so it leaves a hovering vehicle alone beyond |p| = D'/k^2 + sqrt(D'^2/k^4 + r^2), D' = D + k E_v: it
fades with distance by construction. With k = ``robust_kappa`` = 4 1/s and D' = 4 m/s^2 that is 0.33 m
beyond a 0.8 m safe radius; the cone row keeps steering early, the distance row is the last line. The
"distance" filter, whose own rows are this barrier, takes the tightening on them directly (with its kappa).
The cone rows are not left at d = 0, though: in a steady wind that biased them into holding the vehicle
downwind of every obstacle (it believed the wind's push was its own braking); they take an estimate d_hat
within the declared set instead (safety/observer.py has the derivation and the measurements), which leaves
the guarantee above, carried by the distance rows for every |d| <= D, as it is.

- A thrust-gain error (a mass error eps, a thrust-coefficient error s): the thrust's effect on the vehicle is
  beta = s / (1 + eps) times what the model assumes, v' = beta (a_cmd + g e3) - g e3 with a_cmd the model's
  acceleration. The condition is affine in beta, so it holds on an interval [c - delta, c + delta] iff it
  holds at both ends: every row is built twice, once per end (exact, no worst-case bound on the thrust).
  "auto" takes the interval between the model's gain 1 and the declared plant's (simulation/robust_bounds.py).
  Far from the ground this costs nothing (beside an obstacle at the vehicle's height the gravity term is
  orthogonal to g); towards the ground it asks for the thrust the heavier vehicle needs, so a sinking vehicle
  brakes. (An additive bound would have to cover |eps| / (1 + eps) of the largest thrust, 5.5 m/s^2 for a 25 %
  mass error on the Iris, and pushed every hovering vehicle off the ground and the obstacles.)

Everything applies on the ground plane too (safety/ground.py: the barrier of the plane's normal coordinate).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from quadcbf.math3d import norm3


@njit(cache=True)
def robust_active(fp):
    """Whether the filter carries robust distance rows (a disturbance or velocity error to pay for)."""
    return fp.disturbance_accel_m_s2 > 0.0 or fp.disturbance_vertical_m_s2 > 0.0 or velocity_error(fp) > 0.0


@njit(cache=True)
def gain_bounds(fp):
    """The thrust-gain interval's ends (c - delta, c + delta), or (1, 1) without a gain error."""
    if fp.gain_error <= 0.0:
        return 1.0, 1.0
    return fp.gain_center - fp.gain_error, fp.gain_center + fp.gain_error


@njit(cache=True)
def velocity_error(fp):
    """E_v: the declared bound plus the live one (the estimator's 3-sigma, with robust = "auto")."""
    return fp.velocity_error_m_s + fp.estimate_bounds[1]


@njit(cache=True)
def extra_radius(fp, relative_speed_m_s):
    """What every safe radius gains for the declared errors at this relative speed (module docstring)."""
    tau = fp.latency_s
    return fp.inflation_m + fp.estimate_bounds[0] + relative_speed_m_s * tau + 0.5 * fp.accel_bound_m_s2 * tau * tau


@njit(cache=True)
def robust_cost(gP, fp, kappa):
    """What the condition's right-hand side gives up for the worst disturbance and velocity error:
    |g| (D + kappa E_v) for an isotropic D, D_h |g_h| + D_v |g_z| + kappa |g| E_v for a horizontal bound
    D_h and a vertical one D_v (the largest g . d over that cylinder of disturbances)."""
    d_h, d_v = fp.disturbance_accel_m_s2, fp.disturbance_vertical_m_s2
    norm = norm3(gP)
    if d_h == d_v:
        return norm * (d_h + kappa * velocity_error(fp))
    horizontal = np.sqrt(gP[0] * gP[0] + gP[1] * gP[1])
    return d_h * horizontal + d_v * abs(gP[2]) + kappa * norm * velocity_error(fp)


@njit(cache=True)
def relative_speed(q_dot, obstacle_velocity):
    d0 = obstacle_velocity[0] - q_dot[0]
    d1 = obstacle_velocity[1] - q_dot[1]
    d2 = obstacle_velocity[2] - q_dot[2]
    return np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
