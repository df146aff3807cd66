"""Load a scenario TOML file into a validated :class:`Scenario` (schema: docs/scenarios.md).

Everything wrong with a file is reported as a :class:`ScenarioError` naming the file, the dotted key
and the reason, so a command-line tool can print it and exit without a traceback. Sections are read in
an order that lets every check rely on the ones before it: vehicle, sim, controller, safety,
obstacles, trajectory, then the initial state (whose default is the trajectory start) and last the
check that the vehicle does not start inside an obstacle.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from quadcbf.control.gains import ControllerGains
from quadcbf.safety.config import FILTERS, SOLVERS, SafetyConfig
from quadcbf.safety.geometry import surface_distance_m
from quadcbf.safety.obstacles import Obstacle
from quadcbf.scenarios import limits
from quadcbf.scenarios.library import missing_hint, resolve_scenario
from quadcbf.scenarios.model import Scenario, physics_substeps
from quadcbf.scenarios.validation import ScenarioError, Table, fmt, reraise_as
from quadcbf.trajectories.base import Trajectory
from quadcbf.vehicle import PRESETS, Vehicle, preset

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["ScenarioError", "load_scenario", "parse_scenario"]

TOP_KEYS = ("name", "description", "duration", "vehicle", "sim", "initial", "trajectory", "obstacles",
            "controller", "safety")
VEHICLE_KEYS = ("preset", "radius", "motor_time_constant")
SIM_KEYS = ("physics_hz", "control_hz")
INITIAL_KEYS = ("position", "attitude_rpy_deg", "velocity")
TRAJECTORY_KEYS = {
    "minsnap": ("kind", "waypoints", "speed", "durations", "yaw_deg"),
    "hover": ("kind", "position", "yaw_deg"),
    "csv": ("kind", "file"),
}
OBSTACLE_KEYS = {
    "sphere": ("shape", "center", "radius", "velocity"),
    "cylinder": ("shape", "center", "radius", "velocity", "height", "axis"),
}
CONTROLLER_KEYS = ("k_position", "k_velocity", "k_attitude", "k_angular_rate", "flatness_feedforward",
                   "drag_feedforward")
# TOML key -> SafetyConfig field.
SAFETY_FIELDS = {"filter": "filter", "kappa": "kappa", "margin": "margin_m", "v_max": "v_max_m_s",
                 "offset_l": "offset_l_m", "solver": "solver"}
MIN_WAYPOINT_SEPARATION_M = 1e-6
COORDINATES = (-limits.MAX_COORDINATE_M, limits.MAX_COORDINATE_M)
ANGLES = (-limits.MAX_ANGLE_DEG, limits.MAX_ANGLE_DEG)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name (``"sec6_two_spheres"``).

    A bare name that is not a file in the working directory is looked up among the shipped scenarios
    (``quadcbf scenarios`` lists them), so the same call works from any directory. Every problem is
    raised as a :class:`ScenarioError`.
    """
    given, path = path, resolve_scenario(path)
    if path.is_dir():
        raise ScenarioError(path, "", "is a directory, not a scenario file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError(path, "", f"scenario file not found{missing_hint(given)}") from None
    except OSError as exc:
        raise ScenarioError(path, "", f"cannot read scenario file: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(path, "", f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "", f"invalid TOML: {exc}") from None
    return parse_scenario(data, path)


def parse_scenario(data: dict[str, Any], source: Path | None = None) -> Scenario:
    """Validate parsed TOML ``data`` into a Scenario; ``source`` names the file and anchors relative paths."""
    source = Path(source) if source is not None else None
    root = Table(data, "", source)
    root.check_keys(TOP_KEYS)
    name = root.string("name")
    if not name.strip():
        raise root.error("name", "must not be empty")
    description = root.string("description", "")
    duration_s = root.number("duration", positive=True)

    vehicle, vehicle_radius_m = _vehicle(root.table("vehicle"))
    physics_hz, control_hz = _sim(root.table("sim"))
    too_big = limits.flight_size_problem(duration_s, control_hz, physics_hz)
    if too_big:
        raise root.error("duration", too_big)
    gains = _controller(root.table("controller"), vehicle)
    safety = _safety(root.table("safety"))
    obstacles = tuple(_obstacle(t) for t in root.tables("obstacles"))
    trajectory = _trajectory(root.table("trajectory", required=True), duration_s)

    initial = root.table("initial")
    initial.check_keys(INITIAL_KEYS)
    if initial.has("position"):
        position = np.array(initial.vector("position", within=COORDINATES, unit="m"))
    else:
        with reraise_as(source, "trajectory"):
            position = np.array(trajectory.sample(0.0).position, dtype=float).reshape(3)
    attitude = np.array(initial.vector("attitude_rpy_deg", [0.0, 0.0, 0.0], within=ANGLES, unit="deg"))
    velocity = np.array(_velocity(initial, "velocity", "initial speed"))
    _check_start(initial, position, obstacles, vehicle_radius_m, defaulted=not initial.has("position"))

    return Scenario(
        name=name,
        duration_s=duration_s,
        vehicle=vehicle,
        vehicle_radius_m=vehicle_radius_m,
        trajectory=trajectory,
        initial_position_m=position,
        initial_attitude_rpy_deg=attitude,
        initial_velocity_m_s=velocity,
        obstacles=obstacles,
        physics_hz=physics_hz,
        control_hz=control_hz,
        safety=safety,
        gains=gains,
        description=description,
        source=source,
    )


def _vehicle(t: Table) -> tuple[Vehicle, float]:
    """[vehicle]: the airframe preset, its collision radius and an optional motor lag."""
    t.check_keys(VEHICLE_KEYS)
    name = t.string("preset", "iris", choices=tuple(PRESETS))
    radius = t.number("radius", 0.2, positive=True)
    with reraise_as(t.source, t.key("preset")):
        vehicle = preset(name)
    if t.has("motor_time_constant"):
        tau = t.number("motor_time_constant", nonnegative=True,
                       within=(0.0, limits.MAX_MOTOR_TIME_CONSTANT_S), unit="s")
        with reraise_as(t.source, t.key("motor_time_constant")):
            vehicle = vehicle.with_motor_lag(tau)
    return vehicle, radius


def _sim(t: Table) -> tuple[float, float]:
    """[sim]: physics and control rates; the physics rate must be an integer multiple of the control rate."""
    t.check_keys(SIM_KEYS)
    rates = (limits.MIN_CONTROL_HZ, limits.MAX_PHYSICS_HZ)
    physics_hz = t.number("physics_hz", 500.0, positive=True, within=rates, unit="Hz")
    control_hz = t.number("control_hz", 500.0, positive=True, within=rates, unit="Hz")
    if physics_substeps(physics_hz, control_hz) is None:
        raise t.error(
            "physics_hz",
            f"must be an integer multiple of sim.control_hz ({fmt(control_hz)}); got {fmt(physics_hz)} "
            f"(ratio {physics_hz / control_hz:.6g})",
        )
    return physics_hz, control_hz


def _controller(t: Table, vehicle: Vehicle) -> ControllerGains:
    """[controller]: SE(3) gains (> 0) and the feed-forward switches; absent keys keep the defaults,
    the Pegasus Iris gains scaled to the vehicle (ControllerGains.scaled_for)."""
    t.check_keys(CONTROLLER_KEYS)
    kwargs: dict[str, Any] = {}
    for name in CONTROLLER_KEYS:
        if t.has(name):
            is_switch = name.endswith("feedforward")
            kwargs[name] = t.boolean(name) if is_switch else t.number(name, positive=True,
                                                                     within=(0.0, limits.MAX_GAIN))
    with reraise_as(t.source, t.prefix):
        return ControllerGains.scaled_for(vehicle, **kwargs)


def _safety(t: Table) -> SafetyConfig:
    """[safety]: filter choice and parameters; the filter defaults to SafetyConfig's, "c3bf"."""
    t.check_keys(tuple(SAFETY_FIELDS))
    kwargs: dict[str, Any] = {"filter": t.string("filter", SafetyConfig().filter, choices=FILTERS)}
    if t.has("solver"):
        kwargs["solver"] = t.string("solver", choices=SOLVERS)
    if t.has("kappa"):
        kwargs["kappa"] = t.number("kappa", positive=True, within=(0.0, limits.MAX_KAPPA_PER_S), unit="1/s")
    if t.has("v_max"):
        kwargs["v_max_m_s"] = t.number("v_max", positive=True, within=(0.0, limits.MAX_SPEED_M_S), unit="m/s")
    if t.has("offset_l"):
        kwargs["offset_l_m"] = t.number("offset_l", positive=True, within=(0.0, limits.MAX_OFFSET_L_M), unit="m")
    if t.has("margin"):
        kwargs["margin_m"] = t.number("margin", nonnegative=True, within=(0.0, limits.MAX_LENGTH_M), unit="m")
    with reraise_as(t.source, t.prefix):
        return SafetyConfig(**kwargs)


def _obstacle(t: Table) -> Obstacle:
    """One [[obstacles]] entry: a sphere or a (possibly finite) cylinder with constant velocity."""
    shape = t.string("shape", choices=tuple(OBSTACLE_KEYS))
    misplaced = {"height": "only a cylinder has a height", "axis": "only a cylinder has an axis"}
    t.check_keys(OBSTACLE_KEYS[shape], misplaced if shape == "sphere" else None)
    center = t.vector("center", within=COORDINATES, unit="m")
    lengths = (0.0, limits.MAX_LENGTH_M)
    radius = t.number("radius", positive=True, within=lengths, unit="m")
    velocity = _velocity(t, "velocity", "obstacle speed")
    height, axis = float("inf"), [0.0, 0.0, 1.0]
    if shape == "cylinder":
        height = t.number("height", float("inf"), positive=True, allow_inf=True, within=lengths, unit="m")
        axis = _axis(t)
    with reraise_as(t.source, t.prefix):
        return Obstacle(shape, center, radius, velocity, height, axis)


def _axis(t: Table) -> list[float]:
    """A cylinder's axis direction, any length but zero (Obstacle normalises it without overflow)."""
    axis = t.vector("axis", [0.0, 0.0, 1.0])
    if max(abs(c) for c in axis) < 1e-9:
        raise t.error("axis", "must be a non-zero vector (it is normalised)")
    return axis


def _velocity(t: Table, name: str, what: str) -> list[float]:
    """A velocity vector (default at rest) whose magnitude is at most limits.MAX_INITIAL_SPEED_M_S."""
    velocity = t.vector(name, [0.0, 0.0, 0.0])
    speed = math.hypot(*velocity)
    if speed > limits.MAX_INITIAL_SPEED_M_S:
        raise t.error(name, f"{what} {fmt(speed)} m/s is more than the {limits.MAX_INITIAL_SPEED_M_S:g} m/s allowed")
    return velocity


def _trajectory(t: Table, duration_s: float) -> Trajectory:
    """[trajectory]: minimum-snap through waypoints, a hover, or a Pegasus CSV file."""
    kind = t.string("kind", choices=tuple(TRAJECTORY_KEYS))
    misplaced = {
        key: f"not used by kind {kind!r} (used by kind {other!r})"
        for other, keys in TRAJECTORY_KEYS.items() if other != kind for key in keys
        if key not in TRAJECTORY_KEYS[kind]
    }
    t.check_keys(TRAJECTORY_KEYS[kind], misplaced)
    if kind == "minsnap":
        return _minsnap(t)
    if kind == "hover":
        from quadcbf.trajectories.hover import Hover

        position = t.vector("position", within=COORDINATES, unit="m")
        yaw = np.deg2rad(t.number("yaw_deg", 0.0, within=ANGLES, unit="deg"))
        with reraise_as(t.source, t.prefix):
            return Hover(position, duration_s, yaw_rad=float(yaw))
    return _csv(t)


def _minsnap(t: Table) -> Trajectory:
    """Minimum-snap through >= 2 distinct waypoints, timed by exactly one of speed / durations."""
    from quadcbf.trajectories.minsnap import MinimumSnap

    waypoints = t.vectors("waypoints", within=COORDINATES, unit="m")
    if len(waypoints) < 2:
        raise t.error("waypoints", f"needs at least 2 waypoints, got {len(waypoints)}")
    points = np.array(waypoints)
    gaps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    for i, gap in enumerate(gaps):
        if gap < MIN_WAYPOINT_SEPARATION_M:
            raise t.error(
                "waypoints",
                f"waypoints {i} and {i + 1} are {gap:.3g} m apart "
                f"(less than {MIN_WAYPOINT_SEPARATION_M:g} m); remove the duplicate",
            )
    has_speed, has_durations = t.has("speed"), t.has("durations")
    if has_speed == has_durations:
        which = "both" if has_speed else "neither"
        raise t.error("", f"give exactly one of 'speed' or 'durations' ({which} given)")
    speed = durations = None
    if has_speed:
        speed = t.number("speed", positive=True, within=(limits.MIN_SPEED_M_S, limits.MAX_SPEED_M_S), unit="m/s")
        longest = int(np.argmax(gaps))
        if gaps[longest] / speed > limits.MAX_SEGMENT_S:
            raise t.error("speed", f"{fmt(speed)} m/s makes segment {longest} ({fmt(gaps[longest])} m) last "
                                   f"{fmt(gaps[longest] / speed)} s, more than the {limits.MAX_SEGMENT_S:g} s allowed")
    else:
        durations = t.numbers("durations", positive=True, within=(limits.MIN_SEGMENT_S, limits.MAX_SEGMENT_S),
                              unit="s")
        if len(durations) != len(waypoints) - 1:
            raise t.error(
                "durations",
                f"expected {len(waypoints) - 1} durations (one per segment between {len(waypoints)} "
                f"waypoints), got {len(durations)}",
            )
    yaw = float(np.deg2rad(t.number("yaw_deg", 0.0, within=ANGLES, unit="deg")))
    with reraise_as(t.source, t.prefix):
        return MinimumSnap(points, durations_s=durations, speed_m_s=speed, yaw_rad=yaw)


def _csv(t: Table) -> Trajectory:
    """A Pegasus 15-column CSV, its path relative to the scenario file (or the working directory)."""
    name = t.string("file")
    path = Path(name).expanduser()
    if not path.is_absolute() and t.source is not None:
        path = t.source.parent / path
    if path.is_dir():
        raise t.error("file", f"is a directory, not a trajectory file: {path}")
    if not path.is_file():
        raise t.error("file", f"trajectory file not found: {path}")
    from quadcbf.trajectories.csv_file import CsvTrajectory

    try:
        trajectory = CsvTrajectory.from_file(path)
    except (ValueError, OSError) as exc:
        raise t.error("file", f"invalid trajectory file: {exc}") from exc
    far = np.abs(trajectory.positions).max()
    if far > limits.MAX_COORDINATE_M:
        raise t.error("file", f"{path}: a position coordinate of {far:.3g} m is beyond the "
                              f"+-{limits.MAX_COORDINATE_M:g} m any mission needs")
    return trajectory


def _check_start(
    initial: Table, position: np.ndarray, obstacles: tuple[Obstacle, ...], radius_m: float, defaulted: bool
) -> None:
    """Refuse a start whose clearance (surface distance minus vehicle radius) is <= 0 at t = 0."""
    hits = []
    for i, obstacle in enumerate(obstacles):
        clearance = float(surface_distance_m(position, obstacle, 0.0)) - radius_m
        if clearance <= 0.0:
            hits.append(f"obstacles[{i}] (clearance {fmt(clearance)} m)")
    if hits:
        note = "; the start defaults to the trajectory's first point" if defaulted else ""
        raise initial.error("position", f"starts inside {', '.join(hits)}{note}")
