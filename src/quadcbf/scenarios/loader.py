"""Load a scenario TOML file into a validated :class:`Scenario` (schema: docs/scenarios.md).

Everything wrong with a file is reported as a :class:`ScenarioError` naming the file, the dotted key
and the reason, so a command-line tool can print it and exit without a traceback. Sections are read in
an order that lets every check rely on the ones before it: vehicle, sim, controller, safety,
obstacles, trajectory, then the initial state (whose default is the trajectory start) and last the
check that the vehicle does not start inside an obstacle. The sections that are values of their own table
alone ([vehicle], rates, [controller], [safety], [world], [wind], [plant], [sensing]) are validated once
per distinct table and remembered (scenarios/section_memo.py): a campaign's flights share them.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
from typing import Any

import numpy as np

from quadcbf.control.gains import CONTROLLER_PRESETS, ControllerGains
from quadcbf.disturbances.config import TURBULENCE_LEVELS, Push, WindConfig
from quadcbf.plant import PlantConfig
from quadcbf.random_streams import MAX_SEED
from quadcbf.safety.config import FILTERS, ROBUST_MODES, SOLVERS, SafetyConfig
from quadcbf.safety.geometry import surface_distance_m
from quadcbf.safety.ground import WorldConfig
from quadcbf.safety.obstacles import Obstacle
from quadcbf.scenarios import limits
from quadcbf.scenarios.library import missing_hint, resolve_scenario
from quadcbf.scenarios.model import BACKENDS, Scenario, physics_substeps
from quadcbf.scenarios.section_memo import section
from quadcbf.scenarios.toml_files import read_toml, tomllib  # noqa: F401 (tomllib: callers parse TOML text with it)
from quadcbf.scenarios.validation import ScenarioError, Table, fmt, reraise_as
from quadcbf.sensing.config import ESTIMATORS, SensingConfig
from quadcbf.trajectories.base import Trajectory
from quadcbf.trajectories.progress import PROGRESS_MODES, ProgressConfig
from quadcbf.trajectories.waypoints import WaypointMission
from quadcbf.vehicle import PRESETS, Vehicle, preset

__all__ = ["ScenarioError", "load_scenario", "parse_scenario", "read_scenario_data"]

TOP_KEYS = ("name", "description", "duration", "vehicle", "sim", "initial", "trajectory", "obstacles",
            "controller", "safety", "world", "wind", "disturbance", "plant", "sensing")
VEHICLE_KEYS = ("preset", "radius", "motor_time_constant")
SIM_KEYS = ("physics_hz", "control_hz", "backend", "contacts")
INITIAL_KEYS = ("position", "attitude_rpy_deg", "velocity")
TRAJECTORY_KEYS = {
    "minsnap": ("kind", "waypoints", "speed", "durations", "yaw_deg", "progress", "progress_error"),
    "hover": ("kind", "position", "yaw_deg"),
    "csv": ("kind", "file", "progress", "progress_error"),
    "waypoints": ("kind", "waypoints", "speed", "gain", "reach_radius", "yaw_deg"),
}
OBSTACLE_KEYS = {
    "sphere": ("shape", "center", "radius", "velocity"),
    "cylinder": ("shape", "center", "radius", "velocity", "height", "axis"),
    "box": ("shape", "center", "size", "yaw_deg", "velocity"),
}
MISPLACED_OBSTACLE_KEYS = {
    "radius": "a box has a size (its full edge lengths), not a radius",
    "height": "only a cylinder has a height",
    "axis": "only a cylinder has an axis",
    "size": "only a box has a size",
    "yaw_deg": "only a box has a yaw",
}
CONTROLLER_KEYS = ("preset", "k_position", "k_velocity", "k_attitude", "k_angular_rate", "flatness_feedforward",
                   "drag_feedforward", "moment_feedforward", "k_integral", "integral_limit")
# TOML key -> ControllerGains field, where they differ.
CONTROLLER_FIELDS = {"integral_limit": "integral_limit_n"}
# TOML key -> SafetyConfig field.
SAFETY_FIELDS = {"filter": "filter", "kappa": "kappa", "margin": "margin_m", "v_max": "v_max_m_s",
                 "offset_l": "offset_l_m", "solver": "solver", "robust": "robust",
                 "disturbance_accel": "disturbance_accel_m_s2", "position_error": "position_error_m",
                 "velocity_error": "velocity_error_m_s", "latency": "latency_s", "obstacle_error": "obstacle_error_m"}
ROBUST_RANGES = {"disturbance_accel": (limits.MAX_ROBUST_ACCEL_M_S2, "m/s^2"), "position_error": (100.0, "m"),
                 "velocity_error": (limits.MAX_SPEED_M_S, "m/s"), "latency": (limits.MAX_LATENCY_S, "s"),
                 "obstacle_error": (limits.MAX_LENGTH_M, "m")}
WORLD_KEYS = ("ground", "ground_z")
WIND_KEYS = ("mean", "turbulence", "seed")
DISTURBANCE_KEYS = ("time", "duration", "force", "torque")
PLANT_KEYS = ("mass_scale", "inertia_scale", "drag_scale", "thrust_scale")
SENSING_KEYS = ("estimator", "position_noise", "velocity_noise", "attitude_noise_deg", "rate_noise", "accel_noise",
                "accel_bias_walk", "rate_bias_walk", "position_rate", "latency", "obstacle_error",
                "detection_range", "seed")
# TOML key -> SensingConfig field, for the noise keys (attitude in degrees in the file, radians inside).
SENSING_NOISE_FIELDS = {"position_noise": "position_noise_m", "velocity_noise": "velocity_noise_m_s",
                        "attitude_noise_deg": "attitude_noise_rad", "rate_noise": "rate_noise_rad_s",
                        "accel_noise": "accel_noise_m_s2", "accel_bias_walk": "accel_bias_walk",
                        "rate_bias_walk": "rate_bias_walk"}
SEEDS = (0, MAX_SEED)
MIN_WAYPOINT_SEPARATION_M = 1e-6
COORDINATES = (-limits.MAX_COORDINATE_M, limits.MAX_COORDINATE_M)
ANGLES = (-limits.MAX_ANGLE_DEG, limits.MAX_ANGLE_DEG)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file, or a shipped scenario by name (``"sec6_two_spheres"``).

    A bare name that is not a file in the working directory is looked up among the shipped scenarios
    (``quadcbf scenarios`` lists them), so the same call works from any directory. Every problem is
    raised as a :class:`ScenarioError`.
    """
    data, path = read_scenario_data(path)
    return parse_scenario(data, path)


def read_scenario_data(path: str | Path) -> tuple[dict[str, Any], Path]:
    """The parsed (not yet validated) TOML of a scenario file or shipped name, and the file's path."""
    given, path = path, resolve_scenario(path)
    data = read_toml(path, what="scenario file", not_found=f"scenario file not found{missing_hint(given)}")
    return data, path


def parse_scenario(data: dict[str, Any], source: Path | None = None) -> Scenario:
    """Validate parsed TOML ``data`` into a Scenario; ``source`` names the file and anchors relative paths.

    Every problem is a ScenarioError; a ValueError or ArithmeticError that a check missed still becomes
    one (naming the file, without a key), never a traceback."""
    source = Path(source) if source is not None else None
    if not isinstance(data, dict):
        raise ScenarioError(source, "", f"expected a table of keys, got {type(data).__name__}")
    try:
        return _parse(data, source)
    except ScenarioError:
        raise
    except (ValueError, ArithmeticError) as exc:  # a safety net: each check should have named its key
        raise ScenarioError(source, "", f"cannot be used: {exc}") from exc


def _parse(data: dict[str, Any], source: Path | None) -> Scenario:
    """parse_scenario's body, section by section (module docstring)."""
    root = Table(data, "", source)
    root.check_keys(TOP_KEYS)
    name = root.string("name")
    if not name.strip():
        raise root.error("name", "must not be empty")
    description = root.string("description", "")
    duration_s = root.number("duration", positive=True)

    vehicle, vehicle_radius_m = section(_vehicle, root.table("vehicle"))
    physics_hz, control_hz = section(_sim, root.table("sim"))
    backend, contacts = _engine(root.table("sim"))  # not remembered: it asks whether mujoco is installed
    too_big = limits.flight_size_problem(duration_s, control_hz, physics_hz)
    if too_big:
        raise root.error("duration", too_big)
    gains = section(_controller, root.table("controller"), vehicle)
    safety = section(_safety, root.table("safety"))
    obstacles = tuple(_obstacle(t) for t in root.tables("obstacles"))
    too_big = limits.flight_size_problem(duration_s, control_hz, physics_hz, len(obstacles))
    if too_big:
        raise root.error("obstacles", too_big)
    trajectory_table = root.table("trajectory", required=True)
    trajectory = _trajectory(trajectory_table, duration_s)
    progress = _progress(trajectory_table)
    world = section(_world, root.table("world"))
    wind = section(_wind, root.table("wind"))
    pushes = tuple(_push(t, duration_s) for t in root.tables("disturbance"))
    plant = section(_plant, root.table("plant"))
    sensing = section(_sensing, root.table("sensing"), control_hz)

    initial = root.table("initial")
    initial.check_keys(INITIAL_KEYS)
    if initial.has("position"):
        position = np.array(initial.vector("position", within=COORDINATES, unit="m"))
    elif isinstance(trajectory, WaypointMission):
        if len(trajectory.waypoints_m) < 2:
            raise initial.error("position", "required key is missing: with a single waypoint the start is "
                                            "[initial] position (with more, it defaults to the first waypoint)")
        position = np.array(trajectory.waypoints_m[0])
    else:
        with reraise_as(source, "trajectory"):
            position = np.array(trajectory.sample(0.0).position, dtype=float).reshape(3)
    attitude = np.array(initial.vector("attitude_rpy_deg", [0.0, 0.0, 0.0], within=ANGLES, unit="deg"))
    velocity = np.array(_velocity(initial, "velocity", "initial speed"))
    _check_start(initial, position, obstacles, vehicle_radius_m, defaulted=not initial.has("position"))
    _check_above_ground(initial, position, world, vehicle_radius_m, defaulted=not initial.has("position"))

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
        world=world,
        wind=wind,
        pushes=pushes,
        plant=plant,
        sensing=sensing,
        progress=progress,
        backend=backend,
        contacts=contacts,
    )


def _vehicle(t: Table) -> tuple[Vehicle, float]:
    """[vehicle]: the airframe preset, its collision radius and an optional motor lag."""
    t.check_keys(VEHICLE_KEYS)
    name = t.string("preset", "iris", choices=tuple(PRESETS))
    with reraise_as(t.source, t.key("preset")):
        vehicle = preset(name)
    radius = t.number("radius", vehicle.envelope_radius_m, positive=True, within=(0.0, limits.MAX_LENGTH_M), unit="m")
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


def _engine(t: Table) -> tuple[str, bool]:
    """[sim] backend and contacts: the physics engine (MuJoCo must be installed) and its physical contacts."""
    backend = t.string("backend", "embedded", choices=BACKENDS)
    contacts = t.boolean("contacts", False)
    if backend == "mujoco" and importlib.util.find_spec("mujoco") is None:
        raise t.error("backend", "\"mujoco\" needs the mujoco package, which is not installed; install it with: "
                                 "pip install 'quadcbf[mujoco]'")
    if contacts and backend != "mujoco":
        raise t.error("contacts", "true needs sim.backend = \"mujoco\" (the embedded engine has no contact forces: "
                                  "it measures collisions without stopping the vehicle)")
    return backend, contacts


def _controller(t: Table, vehicle: Vehicle) -> ControllerGains:
    """[controller]: SE(3) gains (> 0) and the feed-forward switches; absent keys keep the defaults,
    the Pegasus Iris gains scaled to the vehicle (ControllerGains.scaled_for)."""
    t.check_keys(CONTROLLER_KEYS)
    preset_name = t.string("preset", "lee", choices=tuple(CONTROLLER_PRESETS))
    kwargs: dict[str, Any] = {}
    for name in CONTROLLER_KEYS[1:]:
        if not t.has(name):
            continue
        field_name = CONTROLLER_FIELDS.get(name, name)
        if name.endswith("feedforward"):
            kwargs[field_name] = t.boolean(name)
        elif name == "k_integral":
            kwargs[field_name] = t.number(name, nonnegative=True, within=(0.0, limits.MAX_GAIN), unit="N/(m s)")
        else:
            kwargs[field_name] = t.number(name, positive=True, within=(0.0, limits.MAX_GAIN))
    with reraise_as(t.source, t.prefix):
        return ControllerGains.preset(preset_name, vehicle, **kwargs)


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
    kwargs["robust"] = t.string("robust", "off", choices=ROBUST_MODES)
    for key, (hi, unit) in ROBUST_RANGES.items():
        if t.has(key):
            kwargs[SAFETY_FIELDS[key]] = t.number(key, nonnegative=True, within=(0.0, hi), unit=unit)
    with reraise_as(t.source, t.prefix):
        return SafetyConfig(**kwargs)


def _world(t: Table) -> WorldConfig:
    """[world]: the ground plane (on by default, at z = 0)."""
    t.check_keys(WORLD_KEYS)
    return WorldConfig(ground=t.boolean("ground", True),
                       ground_z_m=t.number("ground_z", 0.0, within=COORDINATES, unit="m"))


def _wind(t: Table) -> WindConfig:
    """[wind]: a steady mean (world, m/s) and Dryden turbulence of a named level, seeded."""
    t.check_keys(WIND_KEYS)
    mean = t.vector("mean", [0.0, 0.0, 0.0], within=(-limits.MAX_WIND_M_S, limits.MAX_WIND_M_S), unit="m/s")
    if math.hypot(*mean) > limits.MAX_WIND_M_S:
        raise t.error("mean", f"wind speed {fmt(math.hypot(*mean))} m/s is more than the {limits.MAX_WIND_M_S:g} m/s "
                              f"allowed")
    with reraise_as(t.source, t.prefix):
        return WindConfig(mean, t.string("turbulence", "none", choices=TURBULENCE_LEVELS),
                          t.integer("seed", 0, within=SEEDS))


def _push(t: Table, duration_s: float) -> Push:
    """One [[disturbance]]: a force (world, N) and torque (body, N m) held from ``time`` for ``duration``."""
    t.check_keys(DISTURBANCE_KEYS)
    start = t.number("time", nonnegative=True, within=(0.0, limits.MAX_SEGMENT_S), unit="s")
    if start >= duration_s:
        raise t.error("time", f"the push starts at {fmt(start)} s, after the flight ends ({fmt(duration_s)} s)")
    length = t.number("duration", positive=True, within=(0.0, limits.MAX_SEGMENT_S), unit="s")
    force = t.vector("force", [0.0, 0.0, 0.0], within=(-limits.MAX_PUSH_FORCE_N, limits.MAX_PUSH_FORCE_N), unit="N")
    torque = t.vector("torque", [0.0, 0.0, 0.0],
                      within=(-limits.MAX_PUSH_TORQUE_N_M, limits.MAX_PUSH_TORQUE_N_M), unit="N m")
    with reraise_as(t.source, t.prefix):
        return Push(start, length, force, torque)


def _plant(t: Table) -> PlantConfig:
    """[plant]: the true vehicle as factors on [vehicle] (which the controller and the filters believe)."""
    t.check_keys(PLANT_KEYS)
    kwargs = {}
    for key in PLANT_KEYS:
        if t.has(key):
            lo = 0.0 if key == "drag_scale" else 0.1
            kwargs[key] = t.number(key, within=(lo, limits.MAX_PLANT_SCALE))
    with reraise_as(t.source, t.prefix):
        return PlantConfig(**kwargs)


def _sensing(t: Table, control_hz: float) -> SensingConfig:
    """[sensing]: the estimator and its sensors, latency, and what the filter knows of the obstacles."""
    t.check_keys(SENSING_KEYS)
    kwargs: dict[str, Any] = {"estimator": t.string("estimator", "perfect", choices=ESTIMATORS)}
    for key, field_name in SENSING_NOISE_FIELDS.items():
        if t.has(key):
            unit = "deg" if key.endswith("_deg") else ""
            value = t.number(key, nonnegative=True, within=(0.0, limits.MAX_NOISE[key]), unit=unit)
            kwargs[field_name] = math.radians(value) if key.endswith("_deg") else value
    if t.has("position_rate"):
        kwargs["position_rate_hz"] = t.number("position_rate", positive=True, within=(0.01, control_hz), unit="Hz")
    kwargs["latency_s"] = t.number("latency", 0.0, nonnegative=True, within=(0.0, limits.MAX_LATENCY_S), unit="s")
    kwargs["obstacle_error_m"] = t.number("obstacle_error", 0.0, nonnegative=True,
                                          within=(0.0, limits.MAX_LENGTH_M), unit="m")
    kwargs["detection_range_m"] = t.number("detection_range", math.inf, positive=True, allow_inf=True,
                                           within=(0.0, limits.MAX_LENGTH_M), unit="m")
    kwargs["seed"] = t.integer("seed", 0, within=SEEDS)
    with reraise_as(t.source, t.prefix):
        return SensingConfig(**kwargs)


def _obstacle(t: Table) -> Obstacle:
    """One [[obstacles]] entry: a sphere, a (possibly finite) cylinder or a box, with constant velocity."""
    shape = t.string("shape", choices=tuple(OBSTACLE_KEYS))
    misplaced = {key: reason for key, reason in MISPLACED_OBSTACLE_KEYS.items() if key not in OBSTACLE_KEYS[shape]}
    t.check_keys(OBSTACLE_KEYS[shape], misplaced)
    center = t.vector("center", within=COORDINATES, unit="m")
    lengths = (limits.MIN_LENGTH_M, limits.MAX_LENGTH_M)
    velocity = _velocity(t, "velocity", "obstacle speed")
    if shape == "box":
        t.vector("size")  # three finite numbers, then each a length
        size = t.numbers("size", positive=True, within=lengths, unit="m")
        yaw = t.number("yaw_deg", 0.0, within=ANGLES, unit="deg")
        with reraise_as(t.source, t.prefix):
            return Obstacle(shape, center, 0.0, velocity, size_m=size, yaw_deg=yaw)
    radius = t.number("radius", positive=True, within=lengths, unit="m")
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
    users: dict[str, list[str]] = {}
    for other, keys in TRAJECTORY_KEYS.items():
        for key in keys:
            if other != kind and key not in TRAJECTORY_KEYS[kind]:
                users.setdefault(key, []).append(repr(other))
    misplaced = {key: f"not used by kind {kind!r} (used by kind{'s' if len(who) > 1 else ''} {', '.join(who)})"
                 for key, who in users.items()}
    t.check_keys(TRAJECTORY_KEYS[kind], misplaced)
    if kind == "minsnap":
        return _minsnap(t)
    if kind == "waypoints":
        return _waypoints(t)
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


def _waypoints(t: Table) -> WaypointMission:
    """The seed's waypoint policy: >= 1 waypoint, flown at a saturated proportional velocity."""
    from quadcbf.trajectories import waypoints as wp

    points = t.vectors("waypoints", within=COORDINATES, unit="m")
    if not points:
        raise t.error("waypoints", "needs at least 1 waypoint")
    speed = t.number("speed", wp.DEFAULT_SPEED_M_S, positive=True,
                     within=(limits.MIN_SPEED_M_S, limits.MAX_SPEED_M_S), unit="m/s")
    gain = t.number("gain", wp.DEFAULT_GAIN_1_S, positive=True, within=(0.0, limits.MAX_WAYPOINT_GAIN_1_S),
                    unit="1/s")
    reach = t.number("reach_radius", wp.DEFAULT_REACH_RADIUS_M, positive=True, within=(0.0, limits.MAX_LENGTH_M),
                     unit="m")
    yaw = float(np.deg2rad(t.number("yaw_deg", 0.0, within=ANGLES, unit="deg")))
    with reraise_as(t.source, t.prefix):
        return WaypointMission(points, speed, gain, reach, yaw)


def _progress(t: Table) -> ProgressConfig:
    """[trajectory] progress ("time" or "path") and progress_error for the time-parametrised kinds."""
    mode = t.string("progress", "time", choices=PROGRESS_MODES)
    error = t.number("progress_error", 0.3, positive=True, within=(0.0, limits.MAX_LENGTH_M), unit="m")
    with reraise_as(t.source, t.prefix):
        return ProgressConfig(mode, error)


def _csv(t: Table) -> Trajectory:
    """A Pegasus 15-column CSV, its path relative to the scenario file (or the working directory)."""
    name = t.string("file")
    try:
        path = Path(name).expanduser()
    except RuntimeError as exc:  # "~nobody/x": no such user's home
        raise t.error("file", f"cannot expand {name!r}: {exc}") from None
    if not path.is_absolute() and t.source is not None:
        path = t.source.parent / path
    try:
        if path.is_dir():
            raise t.error("file", f"is a directory, not a trajectory file: {path}")
        exists = path.exists() or path.is_symlink()
    except OSError as exc:  # a name too long, say
        raise t.error("file", f"cannot read trajectory file {path}: {exc.strerror or exc}") from None
    if not exists:
        raise t.error("file", f"trajectory file not found: {path}")
    from quadcbf.trajectories.csv_file import CsvTrajectory

    try:
        trajectory = CsvTrajectory.from_file(path)
    except (ValueError, OSError) as exc:
        raise t.error("file", f"invalid trajectory file: {exc}") from exc
    _check_csv_ranges(t, path, trajectory)
    return trajectory


def _check_above_ground(initial: Table, position: np.ndarray, world: WorldConfig, radius_m: float,
                        defaulted: bool) -> None:
    """Refuse a start whose bounding sphere touches the ground (``world.ground``) at t = 0."""
    if world.ground and position[2] - radius_m <= world.ground_z_m:
        note = "; the start defaults to the trajectory's first point" if defaulted else ""
        raise initial.error("position", f"starts on or below the ground: z = {fmt(position[2])} m with a "
                                        f"{fmt(radius_m)} m vehicle radius and world.ground_z = "
                                        f"{fmt(world.ground_z_m)} m (set [world] ground = false to fly without "
                                        f"one){note}")


CSV_RANGES = (  # (what, unit, limit, values per row, the rows' names: rows or the gaps between rows)
    ("a position coordinate", "m", limits.MAX_COORDINATE_M, lambda c: np.abs(c.positions).max(axis=1), "row"),
    ("a speed", "m/s", limits.MAX_REFERENCE_SPEED_M_S, lambda c: np.hypot.reduce(c.velocities, axis=1), "row"),
    ("an acceleration", "m/s^2", limits.MAX_REFERENCE_ACCELERATION_M_S2,
     lambda c: np.hypot.reduce(c.accelerations, axis=1), "row"),
    ("a jerk", "m/s^3", limits.MAX_REFERENCE_JERK_M_S3, lambda c: np.hypot.reduce(c.jerks, axis=1), "row"),
    ("a yaw", "rad", limits.MAX_REFERENCE_YAW_RAD, lambda c: np.abs(c.yaws), "row"),
    ("a yaw rate", "rad/s", limits.MAX_REFERENCE_YAW_RATE_RAD_S, lambda c: np.abs(c.yaw_rates), "row"),
    ("a snap (the jerk's slope)", "m/s^4", limits.MAX_REFERENCE_SNAP_M_S4,
     lambda c: np.hypot.reduce(c.snaps, axis=1), "gap"),
    ("a yaw acceleration (the yaw rate's slope)", "rad/s^2", limits.MAX_REFERENCE_YAW_ACCELERATION_RAD_S2,
     lambda c: np.abs(c.yaw_accelerations), "gap"),
)


def _check_csv_ranges(t: Table, path: Path, trajectory: Any) -> None:
    """Refuse CSV rows beyond the physical ranges of limits.py, naming the line (docs/scenarios.md, Ranges)."""
    names = trajectory.row_names
    gaps = np.diff(trajectory.times_s)
    if gaps.min() < limits.MIN_CSV_STEP_S:
        i = int(np.argmin(gaps))
        raise t.error("file", f"{path}: {names[i]} and {names[i + 1]} are {gaps[i]:.3g} s apart, less than the "
                              f"{limits.MIN_CSV_STEP_S:g} s rows may be (closer rows make the slopes overflow)")
    with np.errstate(over="ignore", invalid="ignore"):
        for what, unit, limit, values, per in CSV_RANGES:
            v = values(trajectory)
            bad = ~(v <= limit)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                where = names[i] if per == "row" else f"between {names[i]} and {names[i + 1]}"
                raise t.error("file", f"{path}: {where}: {what} of {fmt(float(v[i]))} {unit} is beyond the "
                                      f"{fmt(limit)} {unit} any mission needs")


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
