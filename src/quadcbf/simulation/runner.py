"""Fly a scenario: build the flat inputs, run a loop, return the FlightLog.

A flight whose state turns non-finite or diverges (loop.state_is_sane) stops at once and raises
FlightDivergedError, so no log with NaN (and no NaN metric) ever leaves here.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from quadcbf.control.geometric import reference_table
from quadcbf.dynamics.backend import EmbeddedBackend, PhysicsBackend
from quadcbf.dynamics.state import STATE_SIZE, initial_state
from quadcbf.safety.config import FILTER_KINDS, KIND_C3BF_ROTOR, KIND_NONE, SafetyConfig
from quadcbf.safety.filters import SafetyFilter, make_filter
from quadcbf.safety.kernel import N_FLAGS, FilterParams
from quadcbf.safety.obstacles import pack
from quadcbf.safety.qp import DEFAULT_SLACK_WEIGHT
from quadcbf.scenarios.limits import control_ticks, flight_size_problem
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.log import CMD_WIDTH, FlightLog
from quadcbf.simulation.loop import DIVERGED_BODY_RATE_RAD_S, DIVERGED_SPEED_M_S, fly, state_is_sane
from quadcbf.simulation.plugin_loop import check_filter, filter_label, fly_plugins


class FlightDivergedError(RuntimeError):
    """The simulated state became non-finite or diverged; ``time_s`` is when it was detected."""

    def __init__(self, where: str, time_s: float, reason: str) -> None:
        super().__init__(where, time_s, reason)
        self.where, self.time_s, self.reason = where, time_s, reason

    def __str__(self) -> str:
        return (f"{self.where}: the flight diverged at t = {self.time_s:.3f} s ({self.reason}); no metrics were "
                f"computed. Check sim.physics_hz, sim.control_hz and the [controller] gains.")


def state_problem(x: np.ndarray) -> str:
    """What is wrong with a state that ``state_is_sane`` refused, in words."""
    if not np.all(np.isfinite(x)):
        return "non-finite state"
    speed, rate = math.hypot(*x[3:6]), math.hypot(*x[15:18])  # hypot: no overflow for huge components
    if speed > DIVERGED_SPEED_M_S:
        return f"speed {speed:.3g} m/s, above the {DIVERGED_SPEED_M_S:g} m/s no multirotor reaches"
    return f"body rate {rate:.3g} rad/s, above {DIVERGED_BODY_RATE_RAD_S:g} rad/s"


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
    return np.arange(control_ticks(scenario.duration_s, scenario.control_hz)) / scenario.control_hz


def initial_vector(scenario: Scenario) -> np.ndarray:
    return initial_state(scenario.initial_position_m, scenario.initial_velocity_m_s,
                         np.radians(scenario.initial_attitude_rpy_deg), scenario.vehicle.hover_rotor_speeds_rad_s)


def _where(scenario: Scenario) -> str:
    return str(scenario.source) if scenario.source is not None else scenario.name


def _check_inputs(scenario: Scenario, ref: np.ndarray, x0: np.ndarray) -> None:
    """Refuse what would fly into NaN from the first tick (scenarios built in code skip the loader's checks)."""
    bad = ~np.all(np.isfinite(ref), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(f"{_where(scenario)}: the trajectory gives a non-finite reference at t = "
                         f"{k / scenario.control_hz:.3f} s")
    if not state_is_sane(x0):
        raise ValueError(f"{_where(scenario)}: the initial state is out of range ({state_problem(x0)})")


def simulate(scenario: Scenario, filter_name: str | None = None, solver: str | None = None, *,
             safety_filter: SafetyFilter | None = None, backend: PhysicsBackend | None = None) -> FlightLog:
    """Fly the scenario (optionally with another filter or solver) and return its log.

    The compiled loop runs when everything is built in and the solver is "active-set"; a
    user's ``safety_filter`` or ``backend``, or the "osqp" solver, run the Python loop. A user's
    filter is logged under its ``name`` attribute (else its class name); its contract is the
    SafetyFilter docstring (safety/filters.py). Raises ValueError for a flight too long to log, inputs
    that are not finite or a filter's return value that breaks the contract, TypeError for an object
    that cannot be a filter, FlightDivergedError if the flight diverges.

    meta["wall_time_s"] is the loop call, including numba's one-off dispatch and cache load on a
    process's first flight; meta["loop_time_s"] is the flight loop alone (compiled: the cycle counter
    from its first to its last tick; Python: after a warm-up call of each compiled kernel).
    """
    if safety_filter is not None:
        check_filter(safety_filter)
    scenario = with_filter(scenario, filter_name, solver)
    too_big = flight_size_problem(scenario.duration_s, scenario.control_hz, scenario.physics_hz)
    if too_big:
        raise ValueError(f"{_where(scenario)}: duration: {too_big}")
    times = control_times(scenario)
    ref = reference_table(scenario.trajectory, times)
    x0 = initial_vector(scenario)
    _check_inputs(scenario, ref, x0)
    obstacles = pack(scenario.obstacles)
    n, m = len(times), len(scenario.obstacles)
    substeps = scenario.substeps
    fp = filter_params(scenario.safety, scenario.vehicle_radius_m)
    if safety_filter is not None:
        label, level = filter_label(safety_filter), "rotor" if safety_filter.rotor_level else "velocity"
    else:
        label = scenario.safety.filter
        level = None if fp.kind == KIND_NONE else "rotor" if fp.kind == KIND_C3BF_ROTOR else "velocity"
    state = np.zeros((n, STATE_SIZE))
    command = np.zeros((n, CMD_WIDTH))
    barrier = np.full((n, m), np.nan) if level is None else np.zeros((n, m))
    active = np.zeros((n, m), dtype=np.bool_)
    flags = np.zeros((n, N_FLAGS))
    cycle_counts = np.zeros(n, dtype=np.int64)
    counter_rate = cycles_per_second()  # calibrated once per process, outside the timed flight
    start = time.perf_counter()
    compiled = safety_filter is None and backend is None and (
        scenario.safety.solver == "active-set" or level is None)
    builtin_filter = safety_filter is None and level is not None
    try:
        if compiled:
            diverged, loop_cycles, x_end = fly(
                x0, ref, 1.0 / scenario.control_hz, substeps, scenario.vehicle.arrays(), scenario.gains.array(),
                obstacles, fp, state, command, barrier, active, flags, cycle_counts)
            filter_time_us = cycle_counts / counter_rate * 1e6  # zero where no filter ran
            loop_s = loop_cycles / counter_rate
        else:
            veh = scenario.vehicle.arrays()
            if builtin_filter:
                safety_filter = make_filter(fp, obstacles, veh, scenario.gains.k_velocity, scenario.safety.solver)
            filter_time_us, diverged, loop_s, x_end = fly_plugins(
                x0, ref, 1.0 / scenario.control_hz, substeps, veh, scenario.gains.array(), safety_filter,
                backend or EmbeddedBackend(scenario.vehicle), state, command, barrier, active, flags)
    except ArithmeticError as exc:  # e.g. 0/0 in a compiled kernel once the numbers overflowed
        tick = int(np.flatnonzero(np.any(state != 0.0, axis=1))[-1]) if np.any(state != 0.0) else 0
        raise FlightDivergedError(_where(scenario), tick / scenario.control_hz,
                                  f"arithmetic failure: {type(exc).__name__}: {exc}") from exc
    wall = time.perf_counter() - start
    if diverged >= 0:
        raise FlightDivergedError(_where(scenario), (diverged + 1) / scenario.control_hz, state_problem(x_end))
    meta = {
        "scenario": scenario.name, "filter": label, "filter_level": level,
        "solver": scenario.safety.solver if builtin_filter else None,
        "loop": "compiled" if compiled else "python",
        "vehicle": scenario.vehicle.name, "vehicle_radius_m": scenario.vehicle_radius_m,
        "margin_m": scenario.safety.margin_m, "kappa": scenario.safety.kappa,
        "physics_hz": scenario.physics_hz, "control_hz": scenario.control_hz,
        "duration_s": scenario.duration_s, "wall_time_s": wall, "loop_time_s": float(loop_s),
        "obstacle_shapes": [ob.shape for ob in scenario.obstacles],
        "obstacle_heights_m": [ob.height_m if np.isfinite(ob.height_m) else None for ob in scenario.obstacles],
    }
    return FlightLog(times, state, ref, command, barrier, active, flags, filter_time_us, obstacles, meta)
