"""From a Scenario to the records the flight loops take (simulation/tick.py): what the flight is, what it
carries from tick to tick, and the log buffers it fills."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from quadcbf.control.gains import ControllerGains
from quadcbf.control.geometric import REF_WIDTH, reference_table_into
from quadcbf.disturbances.dryden import turbulence_params, turbulence_reset, turbulence_state
from quadcbf.disturbances.pushes import pack_pushes
from quadcbf.dynamics.rigid_body import no_forcing, rk4_scratch
from quadcbf.dynamics.state import STATE_SIZE, initial_state
from quadcbf.random_streams import STREAM_OBSTACLE_ERROR, normal
from quadcbf.safety.config import FILTER_KINDS, KIND_C3BF_ROTOR, KIND_NONE, SafetyConfig
from quadcbf.safety.filters import SafetyFilter, make_filter
from quadcbf.safety.ground import WorldConfig
from quadcbf.safety.kernel import N_FLAGS, FilterParams
from quadcbf.safety.observer import observer_state
from quadcbf.safety.obstacles import COL_CENTER, pack
from quadcbf.safety.qp import DEFAULT_SLACK_WEIGHT
from quadcbf.safety.workspace import rotor_work, velocity_work
from quadcbf.scenarios.limits import control_ticks
from quadcbf.scenarios.model import Scenario
from quadcbf.sensing.delay import delay_buffer, delay_steps
from quadcbf.sensing.estimator import estimator_params, estimator_reset, workspace_array
from quadcbf.simulation.guidance import (
    GUIDE_PATH,
    GUIDE_TIME,
    GUIDE_WAYPOINTS,
    GuidanceData,
    GuidanceParams,
    new_state,
)
from quadcbf.simulation.log import CMD_WIDTH
from quadcbf.simulation.robust_bounds import RobustBounds, resolve_bounds, vehicle_accel_bound
from quadcbf.simulation.tick import FlightBuffers, FlightInputs, FlightWork
from quadcbf.trajectories.waypoints import WaypointMission
from quadcbf.vehicle import copy_arrays


def filter_params(safety: SafetyConfig, vehicle_radius_m: float, gains: ControllerGains | None = None,
                  world: WorldConfig | None = None) -> FilterParams:
    """The compiled filter's settings; ``gains`` (default: the Iris gains) give the nominal's k_v / k_x, the
    time over which the box detour looks ahead for the nominal's target (safety/box.py, rule 6); ``world``
    (default: none) the ground plane the filter keeps off."""
    gains = gains or ControllerGains()
    ground = world is not None and world.ground
    return FilterParams(FILTER_KINDS[safety.filter], float(safety.kappa), float(vehicle_radius_m + safety.margin_m),
                        float(safety.v_max_m_s), float(safety.offset_l_m), DEFAULT_SLACK_WEIGHT,
                        float(gains.k_velocity / gains.k_position), ground=ground,
                        ground_z_m=float(world.ground_z_m) if ground else 0.0)


def scenario_filter_params(scenario: Scenario) -> tuple[FilterParams, RobustBounds]:
    """The scenario's filter settings with its ground and its declared (or "auto") uncertainty, and the
    bounds with where each came from."""
    bounds = resolve_bounds(scenario)
    base = filter_params(scenario.safety, scenario.vehicle_radius_m, scenario.gains, scenario.world)
    return base._replace(disturbance_accel_m_s2=bounds.disturbance_accel_m_s2,
                         disturbance_vertical_m_s2=bounds.disturbance_vertical_m_s2, gain_error=bounds.gain_error,
                         gain_center=bounds.gain_center,
                         velocity_error_m_s=bounds.velocity_error_m_s,
                         inflation_m=bounds.position_error_m + bounds.obstacle_error_m,
                         latency_s=bounds.latency_s, accel_bound_m_s2=vehicle_accel_bound(scenario),
                         estimate_bounds=np.zeros(2), normalized_cone=scenario.safety.robust != "off",
                         observer=observer_state()), bounds


def scenario_filter(scenario: Scenario, solver: str = "active-set") -> SafetyFilter:
    """The scenario's built-in filter as a plug-in object (what the Python loop flies): the obstacles as the
    filter knows them, its ground and its declared uncertainty (live estimate errors are the compiled loop's)."""
    fp, _ = scenario_filter_params(scenario)
    return make_filter(fp, believed_obstacles(scenario), scenario.vehicle.arrays(), scenario.gains.k_velocity,
                       solver)


_estimator_params = lru_cache(maxsize=256)(estimator_params)
"""estimator_params of a (hashable, frozen) SensingConfig and period, once per distinct pair: a NamedTuple of
numbers, shared by the flights that sense alike."""


def control_times(scenario: Scenario) -> np.ndarray:
    return np.arange(control_ticks(scenario.duration_s, scenario.control_hz)) / scenario.control_hz


def initial_vector(scenario: Scenario) -> np.ndarray:
    return initial_state(scenario.initial_position_m, scenario.initial_velocity_m_s,
                         np.radians(scenario.initial_attitude_rpy_deg), scenario.vehicle.hover_rotor_speeds_rad_s)


def believed_obstacles(scenario: Scenario) -> np.ndarray:
    """The obstacles packed as the filter knows them: each centre moved by sensing.obstacle_error in a
    direction drawn once per flight from sensing.seed (an isotropic unit vector per obstacle)."""
    packed = pack(scenario.obstacles)
    error = scenario.sensing.obstacle_error_m
    if error > 0.0:
        for i in range(len(packed)):
            direction = np.array([normal(scenario.sensing.seed, STREAM_OBSTACLE_ERROR, 3 * i + a) for a in range(3)])
            packed[i, COL_CENTER:COL_CENTER + 3] += error * direction / np.linalg.norm(direction)
    return packed


def in_loop_reference(trajectory) -> bool:
    """Whether the flight loop samples this trajectory from its pieces (no table before the flight)."""
    return hasattr(trajectory, "reference_into") and hasattr(trajectory, "pieces")


def _guidance(scenario: Scenario, log_reference: np.ndarray, streamed: bool) -> tuple[GuidanceParams, GuidanceData]:
    """Guidance records. A minimum-snap trajectory (one whose table is its pieces' bits: ``reference_into``)
    is sampled from its pieces by the flight loop at each tick (the table held is then a (0, REF_WIDTH)
    array); any other is tabled before the flight on the flight's clock, into the log's reference, or for a
    ``streamed`` flight (whose log holds one row, reused every tick) into a table of its own: a CSV's
    ``sample`` interpolates in other rounding than its pieces, and a trajectory built in code may have only
    ``sample``. The mission's arrays are copied, writable and contiguous whatever the trajectory froze, so
    that every flight's records have one numba type and the flight loop compiles once
    (tests/test_streamed_metrics.py)."""
    mission = scenario.trajectory
    hz = float(scenario.control_hz)
    untabled = np.zeros((0, REF_WIDTH))
    none_pieces = (np.zeros(2), np.zeros((1, REF_WIDTH, 1)))
    if isinstance(mission, WaypointMission):
        params = GuidanceParams(GUIDE_WAYPOINTS, 1.0, mission.speed_m_s, mission.gain_1_s, mission.reach_radius_m,
                                mission.yaw_rad, hz)
        return params, GuidanceData(untabled, *none_pieces, np.array(mission.waypoints_m, dtype=float))
    path = scenario.progress.mode == "path"
    if path and not hasattr(mission, "pieces"):
        raise ValueError(f"trajectory.progress = 'path' needs a trajectory the flight loop can sample at any "
                         f"time (minsnap, csv or hover), not a {type(mission).__name__}")
    in_loop = in_loop_reference(mission)
    table = untabled
    if not in_loop:
        times = control_times(scenario)
        table = np.empty((len(times), REF_WIDTH)) if streamed else log_reference
        reference_table_into(mission, times, table)
    sampled = none_pieces
    if path or in_loop:
        pieces = mission.pieces()
        sampled = (np.array(pieces.breaks, dtype=float), np.array(pieces.coeffs, dtype=float))
    if path:
        params = GuidanceParams(GUIDE_PATH, scenario.progress.error_m, 0.0, 0.0, 0.0, 0.0, hz)
    else:
        params = GuidanceParams(GUIDE_TIME, 1.0, 0.0, 0.0, 0.0, 0.0, hz)
    return params, GuidanceData(table, *sampled, np.zeros((1, 3)))


def flight_buffers(n_ticks: int, n_obstacles: int, filtered: bool) -> FlightBuffers:
    """The log buffers. The estimate, reference, command and wind rows are left unset (np.empty): both flight
    loops write each of them at every tick before anything reads it (tick.py), and zeroing 3.5 MB that is then
    overwritten cost a 10 s flight 0.3 ms (the allocator hands back used memory, which calloc must clear).
    The state stays zeroed (a kernel's arithmetic failure finds its last tick from it: runner), and so do the
    filter's outcome columns, which only a filter writes; barriers NaN for a flight without a filter."""
    barrier = np.zeros((n_ticks, n_obstacles)) if filtered else np.full((n_ticks, n_obstacles), np.nan)
    return FlightBuffers(np.zeros((n_ticks, STATE_SIZE)), np.empty((n_ticks, STATE_SIZE)),
                         np.empty((n_ticks, REF_WIDTH)), np.empty((n_ticks, CMD_WIDTH)), barrier,
                         np.zeros((n_ticks, n_obstacles), dtype=np.bool_), np.zeros((n_ticks, N_FLAGS)),
                         np.zeros(n_ticks, dtype=np.int64), np.empty((n_ticks, 3)))


_UNUSED_FILTER_WORK: list = []
"""The zero-obstacle (VelocityWork, RotorWork) pair of this process, made once: what a flight holds for the filter
level it does not fly (the loop never touches it), so that a flight makes one workspace, not two (each is an
njit call from Python, ~30 us of the set-up)."""


def filter_work(m: int, fp: FilterParams, vehicle) -> tuple:
    """(VelocityWork, RotorWork) of a flight of m obstacles: the level ``fp.kind`` flies sized for it, the other
    (and both without a filter) the shared unused pair."""
    if not _UNUSED_FILTER_WORK:
        _UNUSED_FILTER_WORK.append((velocity_work(0, fp), rotor_work(0, fp, vehicle)))
    unused_velocity, unused_rotor = _UNUSED_FILTER_WORK[0]
    if fp.kind == KIND_NONE:
        return unused_velocity, unused_rotor
    if fp.kind == KIND_C3BF_ROTOR:
        return unused_velocity, rotor_work(m, fp, vehicle)
    return velocity_work(m, fp), unused_rotor


def flight_records(scenario: Scenario, filtered: bool, streamed: bool = False,
                   settings: tuple[FilterParams, RobustBounds] | None = None,
                   ) -> tuple[FlightInputs, FlightWork, FlightBuffers]:
    """The three records of a flight (simulation/tick.py), its log buffers zeroed: one row per tick, or for a
    ``streamed`` (metrics-only) flight one row reused every tick, the reference table then held apart.
    ``settings``: ``scenario_filter_params(scenario)``, if the caller has it."""
    n_ticks = control_ticks(scenario.duration_s, scenario.control_hz)
    obstacles = believed_obstacles(scenario)
    log = flight_buffers(1 if streamed else n_ticks, len(obstacles), filtered)
    guide, guide_data = _guidance(scenario, log.reference, streamed)
    x0 = initial_vector(scenario)
    delay = delay_steps(scenario.sensing.latency_s, scenario.physics_hz)
    fp, bounds = settings if settings is not None else scenario_filter_params(scenario)
    vehicle, true = scenario.vehicle.arrays(), scenario.true_vehicle
    inputs = FlightInputs(
        x0=x0, dt_control_s=1.0 / scenario.control_hz, substeps=int(scenario.substeps),
        vehicle=vehicle, plant=copy_arrays(vehicle) if true is scenario.vehicle else true.arrays(),
        gains=scenario.gains.record(),
        guide=guide, guide_data=guide_data, obstacles=obstacles,
        detection_range_m=float(scenario.sensing.detection_range_m),
        filter=fp, live_position_error=bounds.live_position_error, live_velocity_error=bounds.live_velocity_error,
        wind_mean_world=np.array(scenario.wind.mean_m_s, dtype=float),
        turbulence=turbulence_params(scenario.wind.turbulence, 1.0 / scenario.control_hz),
        wind_seed=scenario.wind.seed, ground_z_m=scenario.world.ground_z_m if scenario.world.ground else 0.0,
        pushes=pack_pushes(scenario.pushes), delay_steps=delay,
        estimator=_estimator_params(scenario.sensing, 1.0 / scenario.control_hz),
    )
    known = np.full(len(obstacles), math.isinf(scenario.sensing.detection_range_m), dtype=np.bool_)
    work = FlightWork(new_state(x0[0:3]), delay_buffer(delay, inputs.substeps), no_forcing(), known,
                      np.zeros(STATE_SIZE), np.zeros(3), turbulence_state(), np.zeros(3), workspace_array(),
                      rk4_scratch(), np.zeros(4), np.zeros(4), np.zeros(4), *filter_work(len(obstacles), fp, vehicle))
    turbulence_reset(work.turbulence, inputs.turbulence, inputs.wind_seed)
    estimator_reset(work.estimator[0], inputs.estimator, x0)
    return inputs, work, log
