"""Fly a scenario: build the flat inputs, run a loop, return the FlightLog."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from quadcbf.control.geometric import reference_table
from quadcbf.dynamics.backend import EmbeddedBackend, PhysicsBackend
from quadcbf.dynamics.state import STATE_SIZE, initial_state
from quadcbf.safety.config import FILTER_KINDS, SafetyConfig
from quadcbf.safety.filters import SafetyFilter, make_filter
from quadcbf.safety.kernel import N_FLAGS, FilterParams
from quadcbf.safety.obstacles import pack
from quadcbf.safety.qp import DEFAULT_SLACK_WEIGHT
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.log import CMD_WIDTH, FlightLog
from quadcbf.simulation.loop import fly
from quadcbf.simulation.plugin_loop import fly_plugins


def filter_params(safety: SafetyConfig, vehicle_radius_m: float) -> FilterParams:
    return FilterParams(FILTER_KINDS[safety.filter], float(safety.kappa), float(vehicle_radius_m + safety.margin_m),
                        float(safety.v_max_m_s), float(safety.offset_l_m), DEFAULT_SLACK_WEIGHT)


def with_filter(scenario: Scenario, filter_name: str | None = None, solver: str | None = None) -> Scenario:
    """The scenario with its [safety] filter and/or solver replaced."""
    safety = scenario.safety
    if filter_name is not None:
        safety = replace(safety, filter=filter_name)
    if solver is not None:
        safety = replace(safety, solver=solver)
    return replace(scenario, safety=safety)


def control_times(scenario: Scenario) -> np.ndarray:
    n = int(round(scenario.duration_s * scenario.control_hz)) + 1
    return np.arange(n) / scenario.control_hz


def initial_vector(scenario: Scenario) -> np.ndarray:
    return initial_state(scenario.initial_position_m, scenario.initial_velocity_m_s,
                         np.radians(scenario.initial_attitude_rpy_deg), scenario.vehicle.hover_rotor_speeds_rad_s)


def simulate(scenario: Scenario, filter_name: str | None = None, solver: str | None = None, *,
             safety_filter: SafetyFilter | None = None, backend: PhysicsBackend | None = None) -> FlightLog:
    """Fly the scenario (optionally with another filter or solver) and return its log.

    The compiled loop runs when everything is built in and the solver is "active-set"; a
    user's ``safety_filter`` or ``backend``, or the "osqp" solver, run the Python loop.
    """
    scenario = with_filter(scenario, filter_name, solver)
    times = control_times(scenario)
    ref = reference_table(scenario.trajectory, times)
    obstacles = pack(scenario.obstacles)
    n, m = len(times), len(scenario.obstacles)
    substeps = int(round(scenario.physics_hz / scenario.control_hz))
    state = np.zeros((n, STATE_SIZE))
    command = np.zeros((n, CMD_WIDTH))
    barrier = np.full((n, m), np.nan) if scenario.safety.filter == "none" else np.zeros((n, m))
    active = np.zeros((n, m), dtype=np.bool_)
    flags = np.zeros((n, N_FLAGS))
    cycle_counts = np.zeros(n, dtype=np.int64)
    fp = filter_params(scenario.safety, scenario.vehicle_radius_m)
    x0 = initial_vector(scenario)
    counter_rate = cycles_per_second()  # calibrated once per process, outside the timed flight
    start = time.perf_counter()
    compiled = safety_filter is None and backend is None and (
        scenario.safety.solver == "active-set" or scenario.safety.filter == "none")
    if compiled:
        fly(x0, ref, 1.0 / scenario.control_hz, substeps, scenario.vehicle.arrays(),
            scenario.gains.array(), obstacles, fp, state, command, barrier, active, flags, cycle_counts)
        filter_time_us = cycle_counts / counter_rate * 1e6
    else:
        veh = scenario.vehicle.arrays()
        if safety_filter is None and scenario.safety.filter != "none":
            safety_filter = make_filter(fp, obstacles, veh, scenario.gains.k_velocity, scenario.safety.solver)
        filter_time_us = fly_plugins(x0, ref, 1.0 / scenario.control_hz, substeps, veh, scenario.gains.array(),
                                     safety_filter, backend or EmbeddedBackend(scenario.vehicle),
                                     state, command, barrier, active, flags)
    wall = time.perf_counter() - start
    meta = {
        "scenario": scenario.name, "filter": scenario.safety.filter, "solver": scenario.safety.solver,
        "loop": "compiled" if compiled else "python",
        "vehicle": scenario.vehicle.name, "vehicle_radius_m": scenario.vehicle_radius_m,
        "margin_m": scenario.safety.margin_m, "kappa": scenario.safety.kappa,
        "physics_hz": scenario.physics_hz, "control_hz": scenario.control_hz,
        "duration_s": scenario.duration_s, "wall_time_s": wall,
        "obstacle_shapes": [ob.shape for ob in scenario.obstacles],
        "obstacle_heights_m": [ob.height_m if np.isfinite(ob.height_m) else None for ob in scenario.obstacles],
    }
    if scenario.safety.filter == "none" and safety_filter is None:
        filter_time_us = np.zeros(n)
    return FlightLog(times, state, ref, command, barrier, active, flags, filter_time_us, obstacles, meta)
