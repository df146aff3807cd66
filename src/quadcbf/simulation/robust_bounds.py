"""The declared uncertainty a scenario's filter uses: what ``[safety]`` gives, and with ``robust = "auto"``
what the scenario's own imperfections imply for the bounds it leaves out (safety/robust.py derives how each
bound tightens the rows).

The rule of "auto", bound by bound (m the believed mass, D_b the largest body-drag coefficient, v_max the
filter's speed bound):

- disturbance_accel, the additive part of what the model v' = a_d + (k_v/m)(u - v) leaves out, with a
  horizontal bound D_h and a vertical one D_v: the wind, D_b (|w_mean| + 3 sigma_u) / m horizontally (the
  drag of the mean wind and a 3-sigma gust at the level's near-ground intensity, disturbances/dryden.py) and
  half of that vertically (the Iris has no body-z drag: a body tilted by up to 30 deg turns at most half of
  its x/y drag vertical); a drag error, |drag_scale - 1| D_b v_max / m, split the same way; and the velocity
  loop's own model error from the attitude lag, MODEL_ACCEL_M_S2 (measured, see below), on both.
- the thrust-gain interval (no key of its own: "auto" only): beta = thrust_scale / mass_scale is the
  thrust's effect relative to the model's, and the rows hold at both ends of [min(1, beta), max(1, beta)]
  (safety/robust.py), between the model and the declared plant: a vehicle declared 25 % heavier is covered
  from the model's mass to 1.25 times it, not also 20 % lighter, which nothing declared. (The interval
  centred on 1, [1 - |beta - 1|, 1 + |beta - 1|], held as well but its lighter end, a thrust 1.2 times the
  model's, made the rows of obstacles above a sagging vehicle push it further down; measured on the robust
  study's fields with c3bf: goal 70 -> 88 % at +25 % mass, 86 -> 82 % at +10 %, no collision either way.)
- position_error and velocity_error: live from the estimator, 3 sqrt(lambda_max) of its position and
  velocity covariance at every tick (sensing/estimator.py; for "noisy", the declared noise), 0 for "perfect".
- latency: sensing.latency plus the motor time constant (a first-order lag delays the thrust by about tau).
- obstacle_error: sensing.obstacle_error.
A bound given in [safety] is used as given (a disturbance_accel as an isotropic bound), and "off" uses only
the given ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from quadcbf.disturbances.dryden import KNOT_M_S, W20_KNOTS, dryden_scales
from quadcbf.scenarios.model import Scenario
from quadcbf.vehicle import GRAVITY_M_S2

MODEL_ACCEL_M_S2 = 0.0
"""The velocity-level model's error from the attitude loop (a bound "auto" adds to D; see module docstring)."""
TURBULENCE_SIGMAS = 3.0
VERTICAL_SHARE = 0.5
"""The vertical share of the additive bound: sin 30 deg, the x/y drag a body tilted by 30 deg turns vertical."""
ESTIMATE_SIGMAS = 3.0


@dataclass(frozen=True)
class RobustBounds:
    """The bounds the filter uses and, per bound, where it came from (for the report)."""

    disturbance_accel_m_s2: float = 0.0  # horizontal (isotropic when given)
    disturbance_vertical_m_s2: float = 0.0
    gain_error: float = 0.0  # half the thrust-gain interval's width
    gain_center: float = 1.0  # and its middle
    position_error_m: float = 0.0
    velocity_error_m_s: float = 0.0
    latency_s: float = 0.0
    obstacle_error_m: float = 0.0
    live_position_error: bool = False  # add the estimator's 3-sigma position error, read every tick
    live_velocity_error: bool = False  # and its velocity error
    sources: dict = field(default_factory=dict)

    @property
    def any(self) -> bool:
        return self.live_position_error or self.live_velocity_error or any(v > 0.0 for v in (
            self.disturbance_accel_m_s2, self.position_error_m, self.velocity_error_m_s, self.latency_s,
            self.obstacle_error_m))


def _additive_accel(scenario: Scenario) -> tuple[float, str]:
    """D_h of the wind and the drag error (module docstring), and how it was found."""
    wind, vehicle = scenario.wind, scenario.vehicle
    sigma_u = 0.0
    if wind.turbulence != "none":
        sigma_u = float(dryden_scales(0.0, W20_KNOTS[wind.turbulence] * KNOT_M_S)[0])
    speed = float(np.linalg.norm(wind.mean_m_s)) + TURBULENCE_SIGMAS * sigma_u
    drag = float(np.max(vehicle.drag_body)) / vehicle.mass_kg
    wind_part = drag * speed
    drag_part = abs(scenario.plant.drag_scale - 1.0) * drag * scenario.safety.v_max_m_s
    total = wind_part + drag_part + MODEL_ACCEL_M_S2
    return total, (f"auto: wind {wind_part:.2f} (mean + 3 sigma gust, {speed:.2f} m/s, through the drag) + drag "
                   f"error {drag_part:.2f} + model {MODEL_ACCEL_M_S2:.2f} m/s^2 horizontally, half vertically")


def resolve_bounds(scenario: Scenario) -> RobustBounds:
    """The filter's bounds for the scenario (module docstring); ``robust = "off"`` uses only the given ones."""
    safety, sensing = scenario.safety, scenario.sensing
    auto = safety.robust == "auto"
    given = {name: getattr(safety, name) for name in ("disturbance_accel_m_s2", "position_error_m",
                                                      "velocity_error_m_s", "latency_s", "obstacle_error_m")}
    values, sources = {}, {}
    for name, value in given.items():
        if value is not None:
            values[name], sources[name] = float(value), "given"
    live = {"position_error_m": False, "velocity_error_m_s": False}
    vertical = values.get("disturbance_accel_m_s2", 0.0)  # a given bound is isotropic
    gain_error, gain_center = 0.0, 1.0
    if auto:
        if "disturbance_accel_m_s2" not in values:
            values["disturbance_accel_m_s2"], sources["disturbance_accel_m_s2"] = _additive_accel(scenario)
            vertical = VERTICAL_SHARE * values["disturbance_accel_m_s2"]
        beta = scenario.plant.thrust_scale / scenario.plant.mass_scale
        lo, hi = min(1.0, beta), max(1.0, beta)  # between the model's gain and the declared plant's
        gain_error, gain_center = 0.5 * (hi - lo), 0.5 * (hi + lo)
        if gain_error > 0.0:
            sources["gain_error"] = (f"auto: thrust effect {beta:.3f} of the model's (thrust_scale / mass_scale), "
                                     f"rows at {lo:.3f} and {hi:.3f}")
        if sensing.estimator != "perfect":
            for name in live:
                if name not in values:
                    live[name] = True
                    sources[name] = f"auto: live, {ESTIMATE_SIGMAS:g} sigma of the {sensing.estimator} estimate"
        if "latency_s" not in values:
            values["latency_s"] = sensing.latency_s + scenario.vehicle.motor_time_constant_s
            sources["latency_s"] = "auto: sensing latency + motor time constant"
        if "obstacle_error_m" not in values:
            values["obstacle_error_m"] = sensing.obstacle_error_m
            sources["obstacle_error_m"] = "auto: sensing.obstacle_error"
    return RobustBounds(**{k: values.get(k, 0.0) for k in given}, disturbance_vertical_m_s2=vertical,
                        gain_error=gain_error, gain_center=gain_center, live_position_error=live["position_error_m"],
                        live_velocity_error=live["velocity_error_m_s"], sources=sources)


def vehicle_accel_bound(scenario: Scenario) -> float:
    """a_max of the latency bound: the believed vehicle's full thrust over its mass, plus gravity."""
    return 4.0 * scenario.vehicle.max_rotor_thrust_n / scenario.vehicle.mass_kg + GRAVITY_M_S2
