"""A scenario's parameters as plain JSON: what a report or a metrics.json shows of the flight's set-up.

``scenario_parameters`` lists the obstacles, the mission, the controller gains, the safety settings and
the world (wind, sensing, plant), each value as the parsed scenario holds it (SI units, the key names
of the dataclasses, e.g. ``radius_m``). Infinities (an unbounded cylinder, no detection range) become the
string ``"inf"`` and NaN ``"nan"``, so the result is strict JSON.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from quadcbf.scenarios.model import Scenario

__all__ = ["jsonable", "mission_parameters", "scenario_parameters"]


_FIELD_NAMES: dict[type, tuple[str, ...] | None] = {}
"""Per class: its dataclass field names, its named-tuple fields, or None (looked up once per class)."""


def _field_names(cls: type) -> tuple[str, ...] | None:
    try:
        return _FIELD_NAMES[cls]
    except KeyError:
        if dataclasses.is_dataclass(cls):
            names: tuple[str, ...] | None = tuple(f.name for f in dataclasses.fields(cls))
        elif issubclass(cls, tuple) and hasattr(cls, "_asdict"):
            names = tuple(cls._fields)
        else:
            names = None
        _FIELD_NAMES[cls] = names
        return names


def jsonable(value: Any) -> Any:
    """``value`` as strict JSON data: dataclasses and named tuples as objects, arrays as lists."""
    cls = type(value)
    if cls is float:  # the commonest leaves first, by exact class (a flight's meta is built per flight)
        return value if math.isfinite(value) else str(value)
    if cls is str or cls is int or cls is bool or value is None:
        return value
    names = _field_names(cls)
    if names is not None:
        return {name: jsonable(getattr(value, name)) for name in names}
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else str(v)
    if isinstance(value, str):
        return value
    if isinstance(value, Path):
        return str(value)
    return repr(value)


def mission_parameters(mission: Any) -> dict[str, Any]:
    """The mission: its kind, waypoints and speed when it has them, start, goal and duration."""
    out: dict[str, Any] = {"kind": type(mission).__name__}
    for attr in ("waypoints_m", "waypoints", "speed_m_s", "durations_s", "gain_1_s", "reach_radius_m", "position",
                 "yaw_rad", "path"):
        value = getattr(mission, attr, None)
        if value is not None and not callable(value):
            out[attr] = jsonable(value)
    duration = getattr(mission, "duration_s", None)
    if duration is not None and not callable(duration):
        out["duration_s"] = jsonable(duration)
    return out


def obstacle_parameters(ob: Any) -> dict[str, Any]:
    """One obstacle's shape and size (only the fields its shape uses)."""
    out: dict[str, Any] = {"shape": ob.shape, "center_m": jsonable(ob.center_m)}
    if ob.shape == "box":
        out |= {"size_m": jsonable(ob.size_m), "yaw_deg": jsonable(ob.yaw_deg)}
    else:
        out["radius_m"] = jsonable(ob.radius_m)
    if ob.shape == "cylinder":
        out |= {"height_m": jsonable(ob.height_m), "axis": jsonable(ob.axis)}
    if np.any(ob.velocity_m_s != 0):
        out["velocity_m_s"] = jsonable(ob.velocity_m_s)
    return out


def scenario_parameters(scenario: Scenario) -> dict[str, Any]:
    """Strict-JSON parameters of the scenario (module docstring)."""
    from quadcbf.control.gains import ControllerGains

    gains = scenario.gains if scenario.gains is not None else ControllerGains.scaled_for(scenario.vehicle)
    return {
        "name": scenario.name, "description": scenario.description,
        "source": str(scenario.source) if scenario.source is not None else None,
        "duration_s": jsonable(scenario.duration_s), "physics_hz": jsonable(scenario.physics_hz),
        "control_hz": jsonable(scenario.control_hz),
        "vehicle": {"name": scenario.vehicle.name, "mass_kg": jsonable(scenario.vehicle.mass_kg),
                    "radius_m": jsonable(scenario.vehicle_radius_m)},
        "initial": {"position_m": jsonable(scenario.initial_position_m),
                    "velocity_m_s": jsonable(scenario.initial_velocity_m_s),
                    "attitude_rpy_deg": jsonable(scenario.initial_attitude_rpy_deg)},
        "mission": mission_parameters(scenario.trajectory),
        "obstacles": [obstacle_parameters(ob) for ob in scenario.obstacles],
        "gains": jsonable(gains),
        "safety": jsonable(scenario.safety),
        "world": jsonable(scenario.world), "wind": jsonable(scenario.wind), "pushes": jsonable(scenario.pushes),
        "plant": jsonable(scenario.plant), "sensing": jsonable(scenario.sensing),
        "progress": jsonable(scenario.progress),
    }
