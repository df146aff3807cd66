"""One control tick, written once for both flight loops (the compiled one and the Python plug-in one).

    truth -> wind (mean + Dryden gust) -> estimate -> known obstacles -> reference -> nominal  (sense_and_guide)
    -> [velocity filter] -> SE(3) law -> [rotor filter]                               (the loops)
    -> log, integral, reference clock, delay line                                       (finish_tick)
    -> physics steps: delayed command, pushes, wind -> plant                            (physics_forcing)

The records: ``FlightInputs`` (everything fixed for the flight), ``FlightWork`` (what a flight carries from
tick to tick, allocated once) and ``FlightBuffers`` (the per-tick log). The controller and the filters see
the estimate ``work.x_hat`` and the obstacles as the filter knows them; the plant is the true vehicle.

Cost of the records in compiled code: a compiled call ``step(inp, work, log, ...)`` copies every array struct
of the records it receives (the three hold about 74 arrays, some 4 KB), and numba would count a reference to
each of them on entry and exit; ``loop.fly`` borrows its records (simulation/borrow.py), so nothing is counted,
and calls the steps on the fields they need, so little is copied: ``sense_and_guide_into``, ``finish_command``
and ``step_forcing``, inlined, the bodies of ``sense_and_guide``, ``finish_tick`` and ``physics_forcing``
(which the Python loops call with the records).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadcbf.control.gains import GainsRecord
from quadcbf.control.integral import integral_update
from quadcbf.disturbances.dryden import TurbulenceParams, turbulence_airspeed, turbulence_step
from quadcbf.disturbances.pushes import push_forcing_into
from quadcbf.dynamics.rigid_body import Forcing
from quadcbf.safety.kernel import FilterParams
from quadcbf.safety.surface_distance import surface_distance
from quadcbf.safety.workspace import RotorWork, VelocityWork
from quadcbf.sensing.delay import delay_command, delay_push
from quadcbf.sensing.estimator import EstimatorParams, estimator_tick, position_error_bound, velocity_error_bound
from quadcbf.simulation.guidance import (
    GuidanceData,
    GuidanceParams,
    GuidanceState,
    advance_clock,
    guidance_tick,
)
from quadcbf.simulation.log import write_command
from quadcbf.simulation.robust_bounds import ESTIMATE_SIGMAS
from quadcbf.vehicle import VehicleArrays


class FlightInputs(NamedTuple):
    """What a flight is: fixed for its whole length (simulation/inputs.py builds it from a Scenario)."""

    x0: np.ndarray  # (22,) initial true state
    dt_control_s: float
    substeps: int  # physics steps per control tick
    vehicle: VehicleArrays  # what the controller and the filters believe
    plant: VehicleArrays  # the vehicle that flies
    gains: GainsRecord
    guide: GuidanceParams
    guide_data: GuidanceData
    obstacles: np.ndarray  # (m, W) packed, as the filter knows them (sensing.obstacle_error applied)
    detection_range_m: float  # inf: every obstacle known from the start
    filter: FilterParams
    live_position_error: bool  # robust = "auto": the filter's E_p is the estimator's 3 sigma, every tick
    live_velocity_error: bool  # and its E_v
    wind_mean_world: np.ndarray  # (3,) m/s
    turbulence: TurbulenceParams
    wind_seed: int
    ground_z_m: float  # the plane the turbulence's height is measured from (0 without ground)
    pushes: np.ndarray  # (k, disturbances.pushes.PACKED_WIDTH)
    delay_steps: int  # command latency in physics steps
    estimator: EstimatorParams


class FlightWork(NamedTuple):
    """What a flight carries from tick to tick (simulation/inputs.py allocates it)."""

    guide: GuidanceState
    delay: np.ndarray  # (rows, 4) ring of rotor commands (sensing/delay.py)
    forcing: Forcing  # wind, push force and torque of the current physics step
    known: np.ndarray  # (m,) bool: obstacles the filter knows of
    x_hat: np.ndarray  # (22,) the state the controller and the filter see
    v_nom: np.ndarray  # (3,) the tick's nominal velocity
    turbulence: np.ndarray  # the Dryden filter's state (disturbances/dryden.py)
    gust: np.ndarray  # (3,) this tick's gust, world
    estimator: np.ndarray  # (1,) record array: the estimator's workspace (sensing/estimator.py) at [0]
    rk4: np.ndarray  # (6, 22) the physics step's scratch (dynamics/rigid_body.rk4_step_into)
    rotor_target: np.ndarray  # (4,) its clipped rotor command
    rotor_cmd: np.ndarray  # (4,) the controller's rotor speed command of the tick (control_step_into)
    thrusts: np.ndarray  # (4,) and its rotor thrusts
    velocity_filter: VelocityWork  # the velocity-level filter's arrays (safety/workspace.py)
    rotor_filter: RotorWork  # the rotor-level filter's


class FlightBuffers(NamedTuple):
    """The per-tick log (FlightLog's arrays, filled in place)."""

    state: np.ndarray  # (n, 22) truth
    estimate: np.ndarray  # (n, 22) what the controller saw
    reference: np.ndarray  # (n, REF_WIDTH)
    command: np.ndarray  # (n, CMD_WIDTH)
    barrier: np.ndarray  # (n, m)
    active: np.ndarray  # (n, m) bool
    flags: np.ndarray  # (n, N_FLAGS)
    cycles: np.ndarray  # (n,) int64, filter call
    wind: np.ndarray  # (n, 3) wind at the vehicle, world


@njit(cache=True)
def log_row(log, k):
    """The buffer row tick k writes: k in a full log, 0 in the one-row buffers of a metrics-only flight."""
    return k if k < log.state.shape[0] else 0


@njit(cache=True)
def update_known(known, obstacles, x_hat, t, detection_range_m):
    """An obstacle becomes known, for good, once its surface is within the detection range of the vehicle."""
    for i in range(obstacles.shape[0]):
        if not known[i]:
            known[i] = surface_distance(x_hat[0], x_hat[1], x_hat[2], obstacles[i], t) <= detection_range_m


@njit(cache=True)
def sense_and_guide(inp, work, log, k, x):
    """The tick up to the nominal command: log the truth, the wind and the estimate, update the known
    obstacles, write the reference row and work.v_nom. Returns the reference clock's rate sigma
    (sense_and_guide_into with work's fields)."""
    return sense_and_guide_into(inp, log, k, x, work.turbulence, work.gust, work.estimator, work.x_hat, work.known,
                                work.guide, work.v_nom)


@njit(cache=True, inline="always")
def sense_and_guide_into(inp, log, k, x, turbulence, gust, estimator, x_hat, known, guide, v_nom):
    """sense_and_guide on the flight work's fields it needs (what loop.fly calls: module docstring)."""
    t = k * inp.dt_control_s
    r = log_row(log, k)
    log.state[r] = x
    turbulence_step(turbulence, inp.turbulence, inp.wind_seed, k, turbulence_airspeed(inp.wind_mean_world, x[3:6]),
                    x[2] - inp.ground_z_m, inp.wind_mean_world, gust)
    for a in range(3):
        log.wind[r, a] = inp.wind_mean_world[a] + gust[a]
    ws = estimator[0]
    estimator_tick(ws, inp.estimator, k, x, x_hat)
    log.estimate[r] = x_hat
    if inp.live_position_error:
        inp.filter.estimate_bounds[0] = position_error_bound(ws, ESTIMATE_SIGMAS)
    if inp.live_velocity_error:
        inp.filter.estimate_bounds[1] = velocity_error_bound(ws, ESTIMATE_SIGMAS)
    update_known(known, inp.obstacles, x_hat, t, inp.detection_range_m)
    return guidance_tick(k, t, x_hat, x, inp.gains, inp.guide, inp.guide_data, guide, inp.obstacles,
                         known, inp.filter.safe_extra_m, log.reference[r], v_nom)


@njit(cache=True)
def finish_tick(inp, work, log, k, rotor_cmd, thrusts, f, M, v_cmd, slack, thrusts_nom, sigma):
    """Log the command; update the integral (anti-windup against the filter's correction), the reference
    clock and the delay line (finish_command on the records' fields)."""
    finish_command(log.command[log_row(log, k)], work.guide, work.x_hat, work.v_nom, work.delay, inp.dt_control_s,
                   inp.gains, inp.vehicle.mass_kg, k, rotor_cmd, thrusts, f, M, v_cmd, slack, thrusts_nom, sigma)


@njit(cache=True, inline="always")
def finish_command(command_row, guide, x_hat, v_nom, delay, dt_control_s, gains, mass_kg, k, rotor_cmd, thrusts, f,
                   M, v_cmd, slack, thrusts_nom, sigma):
    """finish_tick on the fields it needs (what loop.fly calls: module docstring)."""
    write_command(command_row, rotor_cmd, thrusts, f, M, v_nom, v_cmd, slack, thrusts_nom)
    integral_update(guide.e_i, guide.e_x, dt_control_s, gains,
                    correction(x_hat, v_nom, v_cmd, thrusts, thrusts_nom, mass_kg))
    advance_clock(guide, sigma, dt_control_s)
    delay_push(delay, k, rotor_cmd)


@njit(cache=True)
def correction(x, v_nom, v_cmd, thrusts, thrusts_nom, m):
    """The filter's change to the command as a world vector (a 3-tuple): of the velocity, or of the thrust's
    acceleration R e3 sum(f - f_nom) / m at the rotor level (control/integral.py's anti-windup); x the
    estimate, m the believed mass."""
    extra = 0.0
    for j in range(4):
        extra += thrusts[j] - thrusts_nom[j]
    return (v_cmd[0] - v_nom[0] + x[8] * extra / m, v_cmd[1] - v_nom[1] + x[11] * extra / m,
            v_cmd[2] - v_nom[2] + x[14] * extra / m)


@njit(cache=True)
def physics_forcing(inp, work, log, k, j):
    """Set work.forcing for physics step j of tick k and return the rotor command in effect then
    (step_forcing on the records' fields)."""
    return step_forcing(inp.pushes, inp.dt_control_s, inp.substeps, inp.delay_steps, inp.x0, work.forcing,
                        work.delay, log.wind[log_row(log, k)], k, j)


@njit(cache=True, inline="always")
def step_forcing(pushes, dt_control_s, substeps, delay_steps, x0, forcing, delay, wind, k, j):
    """physics_forcing on the fields it needs (what loop.fly calls: module docstring); wind the tick's log row."""
    step = k * substeps + j
    dt = dt_control_s / substeps
    push_forcing_into(pushes, step * dt, (step + 1) * dt, forcing.force_world, forcing.torque_body)
    forcing.wind_world[:] = wind
    return delay_command(delay, step, delay_steps, substeps, x0[18:22])
