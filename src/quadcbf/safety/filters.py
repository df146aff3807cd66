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
    is_stalled,
    mark_outcome,
    rotor_problem,
    tie_break_nominal,
    velocity_problem,
)
from quadcbf.safety.qp_solvers import ProjectionSolver, make_solver
from quadcbf.vehicle import VehicleArrays


@dataclass
class FilterOutcome:
    """Per-call record: barrier values and active rows per obstacle, flags (kernel.FLAG_*), slack."""

    barrier: np.ndarray
    active: np.ndarray
    flags: np.ndarray
    slack: float = 0.0


class SafetyFilter(Protocol):
    """Filters a nominal command: commanded velocity (m/s, world) or rotor thrusts (N)."""

    rotor_level: bool

    def __call__(self, t: float, x: np.ndarray, nominal: np.ndarray,
                 a_d: np.ndarray) -> tuple[np.ndarray, FilterOutcome]: ...


KIND_NAMES = {kind: name for name, kind in FILTER_KINDS.items()}


def _outcome(m: int) -> FilterOutcome:
    return FilterOutcome(np.zeros(m), np.zeros(m, dtype=np.bool_), np.zeros(N_FLAGS))


class VelocityFilter:
    """Velocity-level C3BF or distance CBF: min |u - v_nom|^2 over the commanded velocity."""

    rotor_level = False

    def __init__(self, params: FilterParams, obstacles: np.ndarray, kv_over_m: float,
                 solver: ProjectionSolver | None = None) -> None:
        self.params, self.obstacles, self.kv_over_m = params, np.ascontiguousarray(obstacles), kv_over_m
        self.solver = solver or make_solver("active-set", params.slack_weight)

    @property
    def name(self) -> str:
        return KIND_NAMES[self.params.kind]

    def __call__(self, t, x, nominal, a_d):
        fp, out = self.params, _outcome(len(self.obstacles))
        G, b, out.barrier[:], inside, lo, hi = velocity_problem(x, t, a_d, self.obstacles, fp, self.kv_over_m)
        u, status, out.slack = self.solver.solve(nominal, G, b, lo, hi)
        tie = False
        if is_stalled(u, nominal):
            biased, tie = tie_break_nominal(x, t, nominal, G, u, b, self.obstacles, fp.safe_extra_m)
            if tie:
                u, status, out.slack = self.solver.solve(biased, G, b, lo, hi)
        mark_outcome(G, b, u, nominal, inside, status, tie, out.active, out.flags)
        return u, out


class RotorFilter:
    """Rotor-level C3BF on q = p + l R e3: min |f - f_nom|^2 over the four rotor thrusts."""

    rotor_level = True

    def __init__(self, params: FilterParams, obstacles: np.ndarray, vehicle: VehicleArrays,
                 solver: ProjectionSolver | None = None) -> None:
        self.params, self.obstacles, self.vehicle = params, np.ascontiguousarray(obstacles), vehicle
        self.solver = solver or make_solver("active-set", params.slack_weight)

    @property
    def name(self) -> str:
        return KIND_NAMES[self.params.kind]

    def __call__(self, t, x, nominal, a_d):
        fp, out = self.params, _outcome(len(self.obstacles))
        G, b, out.barrier[:], inside, lo, hi = rotor_problem(x, t, self.obstacles, fp, self.vehicle)
        f, status, out.slack = self.solver.solve(nominal, G, b, lo, hi)
        mark_outcome(G, b, f, nominal, inside, status, False, out.active, out.flags)
        return f, out


def make_filter(params: FilterParams, obstacles: np.ndarray, vehicle: VehicleArrays, k_velocity: float,
                solver: str | ProjectionSolver = "active-set") -> SafetyFilter:
    """The built-in filter for params.kind with the named (or given) solver."""
    if isinstance(solver, str):
        solver = make_solver(solver, params.slack_weight)
    if params.kind == KIND_C3BF_ROTOR:
        return RotorFilter(params, obstacles, vehicle, solver)
    return VelocityFilter(params, obstacles, k_velocity / vehicle.mass_kg, solver)
