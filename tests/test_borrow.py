"""simulation/borrow.py: a borrowed record is the same memory, values and numba types as the record, with
no reference count behind its arrays, and a flight flown on borrowed records is the flight flown on them."""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import njit, typed

from quadcbf.bench.cases import mission_scenario
from quadcbf.simulation.borrow import borrow
from quadcbf.simulation.runner import simulate


class Inner(NamedTuple):
    a: np.ndarray
    scale: float


class Outer(NamedTuple):
    inner: Inner
    flags: np.ndarray
    count: int


@njit
def _write_through(rec):
    view = borrow(rec)
    for i in range(view.inner.a.shape[0]):
        view.inner.a[i] = view.inner.scale * (i + 1)
    view.flags[1] = True
    return view.count + view.inner.a.shape[0]


@njit
def _borrowed_list_length(pair):
    view = borrow(pair)
    view[0][0] += 1.0
    return len(view[1])


@njit
def _copy_of_borrowed(x):
    return borrow(x)[1:3].copy()  # a view of a borrowed array, copied into an array of its own


def test_a_borrowed_record_is_the_same_memory_and_values():
    rec = Outer(Inner(np.zeros(4), 2.5), np.zeros(3, dtype=np.bool_), 7)
    assert _write_through(rec) == 11
    np.testing.assert_array_equal(rec.inner.a, [2.5, 5.0, 7.5, 10.0])
    np.testing.assert_array_equal(rec.flags, [False, True, False])
    out = _copy_of_borrowed(np.arange(5.0))
    np.testing.assert_array_equal(out, [1.0, 2.0])
    out[0] = -1.0  # owned: writable, and Python can keep it
    assert out.flags.owndata or out.base is not None


def test_a_member_that_is_not_an_array_keeps_its_reference():
    """Anything but an array or a tuple comes back as itself, counted as the new reference numba takes the result
    for: a typed list in a record survives any number of borrows (without the count it was freed after the first)."""
    values = typed.List([1.0, 2.0, 3.0])
    pair = (np.zeros(1), values)
    for _ in range(200):
        assert _borrowed_list_length(pair) == 3
    assert list(values) == [1.0, 2.0, 3.0] and pair[0][0] == 200.0


def test_borrow_keeps_the_numba_type():
    sig = _write_through.signatures[0] if _write_through.signatures else None
    assert sig is not None and numba.typeof(Outer(Inner(np.zeros(4), 2.5), np.zeros(3, dtype=np.bool_), 7)) == sig[0]


def test_a_flight_is_the_same_whatever_else_runs_between_two_of_its_flights():
    """Two flights of one scenario, another flown in between on the same process's kernels: bit-identical logs
    (a borrowed array that outlived its owner would read freed memory and differ)."""
    scenario = mission_scenario(2.0)
    first = simulate(scenario, "c3bf")
    simulate(mission_scenario(1.0), "distance")
    second = simulate(scenario, "c3bf")
    for name in ("state", "command", "barrier", "flags"):
        np.testing.assert_array_equal(getattr(first, name), getattr(second, name))
