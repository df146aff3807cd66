"""Safety filters as Python objects: the plug-in seam, with any QP solver behind them.

A filter takes the vehicle state, the nominal command and the time, and returns the command
to apply and what happened (``FilterOutcome``). The built-in filters reuse the compiled row
builders and hard-case handling of kernel.py, so they behave exactly like the compiled loop;
they differ only in the solver they call (OSQP, or any ``ProjectionSolver``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from quadcbf.safety.config import FILTER_KINDS, KIND_C3BF_ROTOR
from quadcbf.safety.kernel import (
    N_FLAGS,
    FilterParams,
    mark_outcome,
    rotor_problem,
    tie_break_nominal,
    velocity_problem,
)
from quadcbf.safety.observer import observe, remember_command
from quadcbf.safety.qp_solvers import ProjectionSolver, make_solver
from quadcbf.safety.rows import row_count
from quadcbf.vehicle import VehicleArrays


@dataclass
class FilterOutcome:
    """Per-call record: barrier values (m,) and active rows (m,) per obstacle, flags (kernel.N_FLAGS,)
    at kernel.FLAG_*, QP slack (see SafetyFilter)."""

    barrier: np.ndarray
    active: np.ndarray
    flags: np.ndarray
    slack: float = 0.0


class SafetyFilter(Protocol):
    """Filters a nominal command: commanded velocity (m/s, world) or rotor thrusts (N).

    The contract of a plug-in filter, ``simulate(scenario, safety_filter=obj)``:

    - ``rotor_level`` (bool): False filters the commanded velocity, before the SE(3) law; True
      filters the four rotor thrusts the law computed. ``name`` (optional str): the filter's name in
      the log and the metrics (else its class name).
    - Called once per control tick, in time order, so it may keep state (use a fresh object per
      flight then), with copies it may modify:
      ``t`` the tick's time (s from the start of the flight); ``x`` the state, 22 floats
      (dynamics/state.py): position (0:3, m, world ENU), velocity (3:6, m/s, world), rotation
      body->world row-major (6:15), body rates (15:18, rad/s, body FLU), rotor speeds (18:22, rad/s);
      ``nominal`` the command to filter: the nominal velocity (3,) m/s, world, or the nominal rotor
      thrusts (4,) N in the vehicle's rotor order (the columns of ``Vehicle.allocation``);
      ``a_d`` the reference acceleration (3,) m/s^2, world (the velocity loop is
      v' = a_d + (k_v/m)(u - v), which the built-in C3BF uses).
    - Returns ``(command, outcome)``: ``command`` finite, the same shape as ``nominal``; ``outcome``
      None (nothing to report) or a ``FilterOutcome`` whose ``barrier`` (m,) and ``active`` (m,) have
      one entry per scenario obstacle (barrier value h, and whether its row constrained the command),
      ``flags`` (kernel.N_FLAGS,) 0/1 at kernel.FLAG_CHANGED (command changed; the loop sets it from
      the commands, whatever the filter writes), FLAG_INFEASIBLE (no command met every row exactly),
      FLAG_TIE_BREAK (a deadlock was broken) and FLAG_INSIDE (the vehicle is inside a safe radius),
      and ``slack`` the QP slack (0 if none). Flags the filter does not set count as 0 in the metrics.
    - It gets no obstacles: it must hold them itself (e.g. ``scenario.obstacles``, or
      ``obstacles.pack(scenario.obstacles)`` for the packed rows), and the scenario's [safety]
      settings do not apply to it.

    A wrong shape, a non-finite command or a return value that is not such a pair stops the flight
    with a ValueError naming the filter (simulation/plugin_loop.py checks every call).
    """

    rotor_level: bool

    def __call__(self, t: float, x: np.ndarray, nominal: np.ndarray,
                 a_d: np.ndarray) -> tuple[np.ndarray, FilterOutcome | None]: ...


KIND_NAMES = {kind: name for name, kind in FILTER_KINDS.items()}


def _outcome(m: int) -> FilterOutcome:
    return FilterOutcome(np.zeros(m), np.zeros(m, dtype=np.bool_), np.zeros(N_FLAGS))


class VelocityFilter:
    """Velocity-level C3BF or distance CBF: min |u - v_nom|^2 over the commanded velocity."""

    rotor_level = False

    def __init__(self, params: FilterParams, obstacles: np.ndarray, kv_over_m: float,
                 solver: ProjectionSolver | None = None) -> None:
        self.params, self.obstacles, self.kv_over_m = params, np.ascontiguousarray(obstacles), kv_over_m
        self.known = np.ones(len(self.obstacles), dtype=np.bool_)  # the flight loop updates it (detection range)
        self.solver = solver or make_solver("active-set", params.slack_weight)

    @property
    def name(self) -> str:
        return KIND_NAMES[self.params.kind]

    def __call__(self, t, x, nominal, a_d):
        fp, out = self.params, _outcome(len(self.obstacles))
        observe(fp, float(t), x[3:6])  # the cone rows' disturbance estimate, as the compiled filter (observer.py)
        G, b, h, inside, lo, hi = velocity_problem(x, t, a_d, self.obstacles, self.known, fp, self.kv_over_m)
        out.barrier[:] = h[:len(self.obstacles)]  # the ground's row has no column in the log
        u, status, out.slack = self.solver.solve(nominal, G, b, lo, hi)
        biased, tie = tie_break_nominal(x, t, nominal, G, u, b, self.obstacles, fp)
        if tie:
            u, status, out.slack = self.solver.solve(biased, G, b, lo, hi)
        mark_outcome(G, b, u, nominal, inside, status, tie, out.active, out.flags)
        remember_command(fp, x[3:6], np.ascontiguousarray(u, dtype=float), a_d, self.kv_over_m)
        return u, out


class RotorFilter:
    """Rotor-level C3BF on q = p + l R e3: min |f - f_nom|^2 over the four rotor thrusts."""

    rotor_level = True

    def __init__(self, params: FilterParams, obstacles: np.ndarray, vehicle: VehicleArrays,
                 solver: ProjectionSolver | None = None) -> None:
        self.params, self.obstacles, self.vehicle = params, np.ascontiguousarray(obstacles), vehicle
        self.known = np.ones(len(self.obstacles), dtype=np.bool_)  # the flight loop updates it (detection range)
        self.solver = solver or make_solver("active-set", params.slack_weight)

    @property
    def name(self) -> str:
        return KIND_NAMES[self.params.kind]

    def __call__(self, t, x, nominal, a_d):
        fp, out = self.params, _outcome(len(self.obstacles))
        G, b, h, inside, lo, hi = rotor_problem(x, t, self.obstacles, self.known, fp, self.vehicle)
        out.barrier[:] = h[:len(self.obstacles)]
        f, status, out.slack = self.solver.solve(nominal, G, b, lo, hi)
        geometric, blocks = row_count(len(self.obstacles), fp)
        n = geometric * blocks  # the obstacle and ground rows (the tilt row, if any, is last)
        mark_outcome(G[:n], b[:n], f, nominal, inside, status, False, out.active, out.flags)
        return f, out


def make_filter(params: FilterParams, obstacles: np.ndarray, vehicle: VehicleArrays, k_velocity: float,
                solver: str | ProjectionSolver = "active-set") -> SafetyFilter:
    """The built-in filter for params.kind with the named (or given) solver."""
    if isinstance(solver, str):
        solver = make_solver(solver, params.slack_weight)
    if params.kind == KIND_C3BF_ROTOR:
        return RotorFilter(params, obstacles, vehicle, solver)
    return VelocityFilter(params, obstacles, k_velocity / vehicle.mass_kg, solver)
