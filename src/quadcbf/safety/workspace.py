"""The safety filters' per-flight arrays: what the compiled filter steps (kernel.velocity_filter_into,
kernel.rotor_filter_into) write into every tick instead of allocating, built once with the flight's records.

Rows are sized for the most a flight can need: rows.row_count with the robust blocks, which a live estimate
bound (robust = "auto" with an estimator) switches on during the flight; each tick uses the first
row_count rows.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from quadcbf.safety.qp import QPWork, qp_workspace
from quadcbf.safety.rows import row_count


class VelocityWork(NamedTuple):
    """The velocity filter's rows, barrier values and inside flags (rows.velocity_rows_into), the speed box,
    the command, and the QP's workspace."""

    G: np.ndarray  # (rows, 3)
    b: np.ndarray  # (rows,)
    h: np.ndarray  # (geometric,)
    inside: np.ndarray  # (geometric,) bool
    lo: np.ndarray  # (3,) -v_max
    hi: np.ndarray  # (3,) +v_max
    u: np.ndarray  # (3,) the safe command
    qp: QPWork  # qp.qp_workspace(rows, 3)


class RotorWork(NamedTuple):
    """The rotor filter's rows (rows.rotor_rows_into) and their scratch, the thrust box, the thrusts, and the
    QP's workspace."""

    G: np.ndarray  # (rows + 1, 4): and the tilt row
    b: np.ndarray  # (rows + 1,)
    h: np.ndarray  # (geometric,)
    inside: np.ndarray  # (geometric,) bool
    lo: np.ndarray  # (4,) the least rotor thrust (N)
    hi: np.ndarray  # (4,) the largest
    f: np.ndarray  # (4,) the safe thrusts
    Gq: np.ndarray  # (3, 4) the offset point's thrust map (rows.offset_point_into)
    H: np.ndarray  # (3, 3) hat(e3) J^-1
    RJ: np.ndarray  # (3, 3) R hat(e3) J^-1
    qp: QPWork  # qp.qp_workspace(rows, 4)


@njit(cache=True)
def most_rows(m, fp):
    """(geometric, rows): rows per block, and room for every block the flight can need."""
    geometric, blocks = row_count(m, fp)
    return geometric, geometric * max(blocks, 2 * (2 if fp.gain_error > 0.0 else 1))


@njit(cache=True)
def velocity_work(m, fp):
    """A VelocityWork for m obstacles and these filter settings."""
    geometric, rows = most_rows(m, fp)
    return VelocityWork(np.zeros((rows, 3)), np.zeros(rows), np.zeros(geometric), np.zeros(geometric, dtype=np.bool_),
                        np.full(3, -fp.v_max_m_s), np.full(3, fp.v_max_m_s), np.zeros(3), qp_workspace(rows, 3))


@njit(cache=True)
def rotor_work(m, fp, veh):
    """A RotorWork for m obstacles, these filter settings and the vehicle the filter believes in."""
    geometric, rows = most_rows(m, fp)
    rows += 1  # the tilt row (tilt.tilt_row_into)
    lo, hi = thrust_box(veh)
    return RotorWork(np.zeros((rows, 4)), np.zeros(rows), np.zeros(geometric), np.zeros(geometric, dtype=np.bool_),
                     lo, hi, np.zeros(4), np.zeros((3, 4)), np.zeros((3, 3)), np.zeros((3, 3)), qp_workspace(rows, 4))


@njit(cache=True)
def thrust_box(veh):
    """(lo, hi) (4,): the rotor thrusts the vehicle can make (N), the rotor filter's box."""
    return (np.full(4, veh.thrust_coefficient * veh.rotor_speed_min_rad_s**2),
            np.full(4, veh.thrust_coefficient * veh.rotor_speed_max_rad_s**2))
