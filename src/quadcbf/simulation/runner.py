"""Fly a scenario: build the flat inputs, run a loop, return the FlightLog.

A flight whose state turns non-finite or diverges (loop.state_is_sane) stops at once and raises
FlightDivergedError, so no log with NaN (and no NaN metric) ever leaves here. The arguments are checked
here, at the boundary of the public API, with a TypeError or ValueError naming the argument.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

from quadcbf.dynamics.backend import EmbeddedBackend, PhysicsBackend
from quadcbf.errors import InputError, RunError
from quadcbf.safety.config import FILTER_KINDS, FILTERS, KIND_C3BF_ROTOR, KIND_NONE, SOLVERS
from quadcbf.safety.filters import SafetyFilter, make_filter
from quadcbf.safety.obstacles import pack
from quadcbf.scenarios.limits import control_ticks, flight_size_problem
from quadcbf.scenarios.model import BACKENDS, Scenario
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.flight_stats import C_TICK, FlightStats
from quadcbf.simulation.guidance import GuidanceData
from quadcbf.simulation.inputs import (  # noqa: F401  (filter_params, initial_vector: part of this module's API)
    control_times,
    filter_params,
    flight_records,
    initial_vector,
    scenario_filter_params,
)
from quadcbf.simulation.log import FlightLog
from quadcbf.simulation.loop import DIVERGED_BODY_RATE_RAD_S, DIVERGED_SPEED_M_S, fly, state_is_sane
from quadcbf.simulation.metrics import flight_metrics
from quadcbf.simulation.plugin_loop import (
    FILTER,
    backend_label,
    check_backend,
    check_filter,
    filter_label,
    fly_plugins,
    raised_by,
)
from quadcbf.simulation.streamed_metrics import flight_stats, log_mode_stats, stats_metrics
from quadcbf.simulation.tick import FlightBuffers, FlightInputs, FlightWork
from quadcbf.trajectories.waypoints import WaypointMission

DIVERGED_ADVICE = "Check sim.physics_hz, sim.control_hz and the [controller] gains."


class FlightDivergedError(RunError):
    """The simulated state became non-finite or diverged; ``time_s`` is when it was detected.

    ``advice`` ends the message (by default: check the rates and the gains; with a plug-in filter or
    back-end in the loop it names them too)."""

    def __init__(self, where: str, time_s: float, reason: str, advice: str = DIVERGED_ADVICE) -> None:
        super().__init__(where, time_s, reason)
        self.where, self.time_s, self.reason, self.advice = where, time_s, reason, advice

    def __str__(self) -> str:
        return (f"{self.where}: the flight diverged at t = {self.time_s:.3f} s ({self.reason}); no metrics were "
                f"computed. {self.advice}")


@contextlib.contextmanager
def reraise_value_error(where: str) -> Iterator[None]:
    """A ValueError from building a flight's inputs, prefixed with the scenario it came from (an InputError:
    exit 2 in the command line)."""
    try:
        yield
    except ValueError as exc:
        raise InputError(f"{where}: {exc}") from exc


def state_problem(x: np.ndarray) -> str:
    """What is wrong with a state that ``state_is_sane`` refused, in words."""
    if not np.all(np.isfinite(x)):
        return "non-finite state"
    speed, rate = math.hypot(*x[3:6]), math.hypot(*x[15:18])  # hypot: no overflow for huge components
    if speed > DIVERGED_SPEED_M_S:
        return f"speed {speed:.3g} m/s, above the {DIVERGED_SPEED_M_S:g} m/s no multirotor reaches"
    return f"body rate {rate:.3g} rad/s, above {DIVERGED_BODY_RATE_RAD_S:g} rad/s"


def with_filter(scenario: Scenario, filter_name: str | None = None, solver: str | None = None) -> Scenario:
    """The scenario with its [safety] filter and/or solver replaced (the scenario itself when neither changes)."""
    safety = scenario.safety
    if (filter_name is None or filter_name == safety.filter) and (solver is None or solver == safety.solver):
        return scenario
    if filter_name is not None:
        safety = replace(safety, filter=filter_name)
    if solver is not None:
        safety = replace(safety, solver=solver)
    return replace(scenario, safety=safety)


def _where(scenario: Scenario) -> str:
    return str(scenario.source) if scenario.source is not None else scenario.name


def _check_arguments(scenario, filter_name, solver, safety_filter, backend) -> None:
    """TypeError / ValueError naming the argument of simulate() that cannot be used, and what was expected."""
    if not isinstance(scenario, Scenario):
        hint = (f"; load it first: load_scenario({scenario!r})" if isinstance(scenario, (str, Path)) else "")
        raise TypeError(f"simulate(): scenario must be a quadcbf Scenario (from "
                        f"quadcbf.scenarios.loader.load_scenario or Scenario(...)), got {type(scenario).__name__}"
                        f"{hint}")
    for arg, value, choices in (("filter_name", filter_name, FILTERS), ("solver", solver, SOLVERS)):
        if value is not None and not isinstance(value, str):
            raise TypeError(f"simulate(): {arg} must be None or one of {', '.join(choices)}, got "
                            f"{type(value).__name__} {value!r}")
        if value is not None and value not in choices:
            raise ValueError(f"simulate(): unknown {arg} {value!r}; choose from {', '.join(choices)}")
    if safety_filter is not None:
        check_filter(safety_filter)
    if isinstance(backend, str):
        if backend not in BACKENDS:
            raise ValueError(f"simulate(): unknown backend {backend!r}; choose from {', '.join(BACKENDS)} or pass a "
                             f"PhysicsBackend object")
    elif backend is not None:
        check_backend(backend)


def _check_inputs(scenario: Scenario, guide: GuidanceData, x0: np.ndarray) -> None:
    """Refuse what would fly into NaN from the first tick (scenarios built in code skip the loader's checks):
    a non-finite reference in the table or the pieces the loop samples, an insane initial state."""
    for ref, times in ((guide.table, None), (guide.coeffs.reshape(len(guide.coeffs), -1), guide.breaks)):
        with np.errstate(over="ignore", invalid="ignore"):
            total = ref.sum()  # finite only if every entry is: the row-wise check then need not run
        if not np.isfinite(total):
            bad = ~np.all(np.isfinite(ref), axis=1)
            if bad.any():
                k = int(np.argmax(bad))
                t = k / scenario.control_hz if times is None else float(times[k])
                raise InputError(f"{_where(scenario)}: the trajectory gives a non-finite reference at t = {t:.3f} s")
    if not state_is_sane(x0):
        raise InputError(f"{_where(scenario)}: the initial state is out of range ({state_problem(x0)})")


ROTOR_FILTER_MAX_DELAY_S = 0.005
"""c3bf-rotor's rows treat the commanded thrusts as applied at once; beyond this motor time constant plus
command latency it is refused (measured on the test campaign's 50 fields: with a 0.02 s lag or a 0.02 s
latency 28 % of its flights hit the ground and most tipped past 90 deg, at 0.05 s lag 94 %, while c3bf with
robust = "auto" kept off every obstacle and the ground in all but one flight)."""


def rotor_filter_problem(scenario: Scenario) -> str | None:
    """Why c3bf-rotor must not fly this scenario (a delay between its thrusts and the rotors), or None."""
    delay = scenario.vehicle.motor_time_constant_s + scenario.sensing.latency_s
    if delay <= ROTOR_FILTER_MAX_DELAY_S:
        return None
    return (f"c3bf-rotor assumes its rotor thrusts act at once, but vehicle.motor_time_constant "
            f"({scenario.vehicle.motor_time_constant_s:g} s) + sensing.latency ({scenario.sensing.latency_s:g} s) "
            f"delay them by {delay:g} s, more than the {ROTOR_FILTER_MAX_DELAY_S:g} s it tolerates; use the "
            f"velocity-level c3bf (with robust = \"auto\") for a lagging or delayed vehicle")


def _check_backend(scenario: Scenario, backend: PhysicsBackend) -> None:
    if (scenario.wind.active or scenario.pushes) and not hasattr(backend, "apply_forcing"):
        raise ValueError(f"{_where(scenario)}: the back-end {type(backend).__name__} has no apply_forcing method, "
                         f"so it cannot fly the scenario's wind or pushes (dynamics/backend.py)")


def resolve_backend(scenario: Scenario, backend: PhysicsBackend | str | None) -> PhysicsBackend | None:
    """The back-end object to fly (None: the embedded engine): ``backend`` by name or as an object, else the
    scenario's ``[sim] backend``; "mujoco" builds the scenario's MuJoCo model (with its ``[sim] contacts``)."""
    name = scenario.backend if backend is None else backend
    if not isinstance(name, str):
        return name
    if name == "embedded":
        if scenario.contacts:
            raise InputError(f"{_where(scenario)}: sim.contacts: true needs the mujoco back-end; the embedded engine "
                             f"has no contact forces")
        return None
    from quadcbf.integrations.mujoco_backend import MujocoBackend, import_mujoco

    import_mujoco(f"{_where(scenario)}: sim.backend = \"mujoco\"")
    with reraise_value_error(_where(scenario)):
        return MujocoBackend.for_scenario(scenario)


def simulate(scenario: Scenario, filter_name: str | None = None, solver: str | None = None, *,
             safety_filter: SafetyFilter | None = None, backend: PhysicsBackend | str | None = None) -> FlightLog:
    """Fly the scenario (optionally with another filter or solver) and return its log.

    The compiled loop runs when everything is built in and the solver is "active-set"; a
    user's ``safety_filter`` or ``backend``, or the "osqp" solver, run the Python loop. A user's
    filter is logged under its ``name`` attribute (else its class name); its contract is the
    SafetyFilter docstring (safety/filters.py); it sees the estimated state, and holds its own obstacles
    (the scenario's [safety] and obstacle knowledge do not apply to it). Raises ValueError for a flight too
    long to log or inputs that are not finite (errors.InputError, exit 2 in the CLI), or a filter's return
    value that breaks the contract; TypeError for an object that cannot be a filter; FlightDivergedError if
    the flight diverges. Arguments are checked first: TypeError for a scenario that is not a Scenario, a
    filter or back-end object without the methods the contract needs; ValueError for an unknown filter or
    solver name. An exception that a plug-in filter or back-end raises itself propagates unchanged, with a
    note naming the plug-in and the time (``plugin_loop.raised_by``); an ArithmeticError from a back-end
    is still a diverged flight (the physics overflowed).

    meta["wall_time_s"] is the loop call, including numba's one-off dispatch and cache load on a
    process's first flight; meta["loop_time_s"] is the flight loop alone (compiled: the cycle counter
    from its first to its last tick; Python: after a warm-up call of each compiled kernel).

    ``backend`` is a PhysicsBackend object or a name, "embedded" or "mujoco" (the MuJoCo model of the
    scenario, integrations/mujoco_backend.py); None flies the scenario's ``[sim] backend``.
    """
    return _simulate(scenario, filter_name, solver, safety_filter, backend, streamed=False)


def simulate_metrics(scenario: Scenario, filter_name: str | None = None, solver: str | None = None) -> dict:
    """Fly the scenario and return its metrics, with no per-tick log: the dict ``flight_metrics(simulate(...))``
    returns, every metric but the timing ones the same to the last bit (simulation/streamed_metrics.py), in
    memory that does not grow with the flight (but for a time-parametrised trajectory's reference table).
    Errors as ``simulate``. A flight the compiled loop does not fly (the "osqp" solver), or of a single tick,
    is flown with its log instead."""
    return _simulate(scenario, filter_name, solver, None, None, streamed=True)


class PreparedFlight(NamedTuple):
    """A flight checked and ready for a loop (``prepare``): its records and what ``finish`` needs."""

    scenario: Scenario
    label: str
    level: str | None
    builtin_filter: bool
    compiled: bool
    streamed: bool
    inputs: FlightInputs
    work: FlightWork
    buffers: FlightBuffers
    stats: FlightStats
    meta: dict
    backend: PhysicsBackend | None  # the physics back-end object that flies it (None: the compiled engine's)

    @property
    def plugin_backend(self) -> bool:
        return self.backend is not None


def prepare(scenario: Scenario, filter_name: str | None = None, solver: str | None = None,
            safety_filter: SafetyFilter | None = None, backend: PhysicsBackend | str | None = None,
            streamed: bool = False) -> PreparedFlight | None:
    """Check the flight and build its records (errors as ``simulate``); None for a ``streamed`` flight that
    must be flown with its log instead (``simulate_metrics``)."""
    _check_arguments(scenario, filter_name, solver, safety_filter, backend)
    scenario = with_filter(scenario, filter_name, solver)
    backend = resolve_backend(scenario, backend)
    too_big = flight_size_problem(scenario.duration_s, scenario.control_hz, scenario.physics_hz,
                                  len(scenario.obstacles))
    if too_big:
        raise InputError(f"{_where(scenario)}: duration: {too_big}")
    fp_kind = FILTER_KINDS[scenario.safety.filter]
    if safety_filter is None and fp_kind == KIND_C3BF_ROTOR:
        problem = rotor_filter_problem(scenario)
        if problem:
            raise InputError(f"{_where(scenario)}: safety.filter: {problem}")
    if safety_filter is not None:
        label, level = filter_label(safety_filter), "rotor" if safety_filter.rotor_level else "velocity"
    else:
        label = scenario.safety.filter
        level = None if fp_kind == KIND_NONE else "rotor" if fp_kind == KIND_C3BF_ROTOR else "velocity"
    compiled = safety_filter is None and backend is None and (
        scenario.safety.solver == "active-set" or level is None)
    n_ticks = control_ticks(scenario.duration_s, scenario.control_hz)
    if streamed and (not compiled or n_ticks < 2):
        return None
    with reraise_value_error(_where(scenario)):
        settings = scenario_filter_params(scenario)
        inputs, work, buffers = flight_records(scenario, filtered=level is not None, streamed=streamed,
                                               settings=settings)
    _check_inputs(scenario, inputs.guide_data, inputs.x0)
    builtin_filter = safety_filter is None and level is not None
    meta = flight_meta(scenario, label, level, builtin_filter, compiled, with_parameters=not streamed,
                       settings=settings)
    meta.update({"backend": "embedded" if backend is None else backend_label(backend),
                 "contacts": bool(getattr(backend, "contacts", False))})
    stats = flight_stats(inputs, scenario.obstacles, meta, n_ticks) if streamed else log_mode_stats(inputs, n_ticks)
    if backend is not None:
        _check_backend(scenario, backend)
    return PreparedFlight(scenario, label, level, builtin_filter, compiled, streamed, inputs, work, buffers, stats,
                          meta, backend)


def _simulate(scenario, filter_name, solver, safety_filter, backend, streamed: bool):
    """simulate (streamed False: the FlightLog) or simulate_metrics (streamed True: the metrics dict)."""
    prep = prepare(scenario, filter_name, solver, safety_filter, backend, streamed)
    if prep is None:
        return flight_metrics(_simulate(scenario, filter_name, solver, None, None, streamed=False))
    counter_rate = cycles_per_second()  # calibrated once per process, outside the timed flight
    inputs, work, buffers = prep.inputs, prep.work, prep.buffers
    start = time.perf_counter()
    try:
        if prep.compiled:
            diverged, loop_cycles, x_end = fly(inputs, work, buffers, prep.stats)
            loop_s = loop_cycles / counter_rate
            filter_time_us = None
        else:
            if prep.builtin_filter:
                safety_filter = make_filter(inputs.filter, inputs.obstacles, inputs.vehicle,
                                            prep.scenario.gains.k_velocity, prep.scenario.safety.solver)
                safety_filter.known = work.known  # the loop's detection range and live bounds, shared
            filter_time_us, diverged, loop_s, x_end = fly_plugins(
                inputs, work, buffers, safety_filter, prep.backend or EmbeddedBackend(prep.scenario.true_vehicle))
    except ArithmeticError as exc:  # e.g. 0/0 in a compiled kernel once the numbers overflowed
        if (raised_by(exc) or ("",))[0] == FILTER:
            raise  # the filter's own exception goes on as itself (noted with the filter and the time)
        raise arithmetic_failure(prep, exc) from exc
    return finish(prep, diverged, loop_s, x_end, time.perf_counter() - start, counter_rate, filter_time_us,
                  safety_filter)


def arithmetic_failure(prep: PreparedFlight, exc: ArithmeticError) -> FlightDivergedError:
    """The error of a flight whose compiled kernel raised an ArithmeticError (numbers that overflowed)."""
    state = prep.buffers.state
    tick = int(prep.stats.cnt[C_TICK]) if prep.streamed else (
        int(np.flatnonzero(np.any(state != 0.0, axis=1))[-1]) if np.any(state != 0.0) else 0)
    return FlightDivergedError(_where(prep.scenario), tick / prep.scenario.control_hz,
                               f"arithmetic failure: {type(exc).__name__}: {exc}")


def finish(prep: PreparedFlight, diverged: int, loop_s: float, x_end: np.ndarray, wall: float, counter_rate: float,
           filter_time_us: np.ndarray | None = None, safety_filter: SafetyFilter | None = None):
    """After the loop: FlightDivergedError, or the FlightLog (the metrics dict for a streamed flight)."""
    scenario, buffers = prep.scenario, prep.buffers
    if diverged >= 0:
        plugins = [f"the commands of safety filter {prep.label!r}"] if safety_filter is not None and \
            not prep.builtin_filter else []
        if prep.plugin_backend:
            plugins.append("the physics back-end")
        advice = DIVERGED_ADVICE if not plugins else \
            f"Check {' and '.join(plugins)}, sim.physics_hz, sim.control_hz and the [controller] gains."
        raise FlightDivergedError(_where(scenario), (diverged + 1) / scenario.control_hz, state_problem(x_end), advice)
    meta = dict(prep.meta)
    meta.update({"wall_time_s": wall, "loop_time_s": float(loop_s)})
    if prep.streamed:
        return stats_metrics(prep.stats, buffers.state, buffers.reference, meta, counter_rate)
    if filter_time_us is None:
        filter_time_us = buffers.cycles / counter_rate * 1e6  # zero where no filter ran
    return FlightLog(control_times(scenario), buffers.state, buffers.reference, buffers.command, buffers.barrier,
                     buffers.active, buffers.flags, filter_time_us, pack(scenario.obstacles), meta,
                     estimate=buffers.estimate, wind=buffers.wind, obstacles_believed=prep.inputs.obstacles)


def flight_meta(scenario: Scenario, label: str, level: str | None, builtin_filter: bool, compiled: bool,
                with_parameters: bool = True, settings: tuple | None = None) -> dict:
    """The log's settings: what flew, with which filter, in which world (plain JSON values); ``parameters``:
    the scenario's (scenarios/parameters.py), for a report or a replay, left out (None) when
    ``with_parameters`` is False: a metrics-only flight has no log to carry them. ``settings``: the
    scenario's ``scenario_filter_params``, if the caller has them."""
    from quadcbf.scenarios.parameters import scenario_parameters

    world, sensing, plant = scenario.world, scenario.sensing, scenario.plant
    fp, bounds = settings if settings is not None else scenario_filter_params(scenario)
    arrays = ("estimate_bounds", "observer")  # live state of the flight, not settings
    filter_settings = {k: (bool(v) if isinstance(v, (bool, np.bool_)) else float(v))
                       for k, v in fp._asdict().items() if k not in arrays} if builtin_filter else None
    return {
        "filter_params": filter_settings,
        "robust": {"mode": scenario.safety.robust, "sources": bounds.sources,
                   "disturbance_accel_m_s2": bounds.disturbance_accel_m_s2,
                   "disturbance_vertical_m_s2": bounds.disturbance_vertical_m_s2, "gain_error": bounds.gain_error,
                   "gain_center": bounds.gain_center,
                   "position_error_m": bounds.position_error_m, "velocity_error_m_s": bounds.velocity_error_m_s,
                   "latency_s": bounds.latency_s, "obstacle_error_m": bounds.obstacle_error_m,
                   "live_position_error": bounds.live_position_error,
                   "live_velocity_error": bounds.live_velocity_error},
        "scenario": scenario.name, "filter": label, "filter_level": level,
        "solver": scenario.safety.solver if builtin_filter else None,
        "loop": "compiled" if compiled else "python",
        "vehicle": scenario.vehicle.name, "vehicle_radius_m": scenario.vehicle_radius_m,
        "rotor_positions_m": scenario.true_vehicle.rotor_positions_m.tolist(),
        "rotor_radius_m": scenario.true_vehicle.rotor_radius_m,
        "margin_m": scenario.safety.margin_m, "kappa": scenario.safety.kappa,
        "physics_hz": scenario.physics_hz, "control_hz": scenario.control_hz,
        "duration_s": scenario.duration_s,
        "obstacle_shapes": [ob.shape for ob in scenario.obstacles],
        "obstacle_heights_m": [ob.height_m if np.isfinite(ob.height_m) else None for ob in scenario.obstacles],
        "ground_z_m": world.ground_z_m if world.ground else None,
        "goal_m": [float(v) for v in mission_goal(scenario)],
        "estimator": sensing.estimator, "latency_s": sensing.latency_s,
        "obstacle_error_m": sensing.obstacle_error_m,
        "detection_range_m": sensing.detection_range_m if np.isfinite(sensing.detection_range_m) else None,
        "wind_mean_m_s": [float(v) for v in scenario.wind.mean_m_s], "turbulence": scenario.wind.turbulence,
        "plant": {"mass_scale": plant.mass_scale, "inertia_scale": plant.inertia_scale,
                  "drag_scale": plant.drag_scale, "thrust_scale": plant.thrust_scale},
        "motor_time_constant_s": scenario.vehicle.motor_time_constant_s,
        "progress": scenario.progress.mode,
        "mission": "waypoints" if isinstance(scenario.trajectory, WaypointMission) else "trajectory",
        "parameters": scenario_parameters(scenario) if with_parameters else None,
    }


def mission_goal(scenario: Scenario) -> np.ndarray:
    """Where the mission ends: its ``goal_m`` (a waypoint mission's last waypoint, a minimum-snap trajectory's
    final position), else the trajectory's position at its end."""
    mission = scenario.trajectory
    goal = getattr(mission, "goal_m", None)
    if goal is not None:
        return goal
    return np.asarray(mission.sample(mission.duration_s).position, dtype=float).reshape(3)
