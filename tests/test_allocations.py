"""The compiled flight loop allocates nothing on the heap per control tick (issue 11, item 1).

numba's runtime counts every allocation it makes when its statistics are on; a flight of twice the length
must then cost no more allocations than the first, tick for tick: whatever the loop allocates per flight
(its records are built in Python beforehand) cancels in the difference. The C3BF flight allocates only on
the deadlock tie-break's ticks (a biased nominal and the blocking obstacle's geometry), about a tenth of
this mission's.
"""

from __future__ import annotations

import pytest
from numba.core.runtime import _nrt_python, rtsys

from quadcbf.bench.cases import mission_scenario
from quadcbf.safety.kernel import FLAG_TIE_BREAK
from quadcbf.simulation.loop import fly
from quadcbf.simulation.runner import prepare, simulate


@pytest.fixture()
def counting():
    """numba's allocation statistics on for the test, as they were afterwards."""
    was_on = _nrt_python.memsys_stats_enabled()
    _nrt_python.memsys_enable_stats()
    yield
    if not was_on:
        _nrt_python.memsys_disable_stats()


def _allocations(flight_s: float, filter_name: str) -> int:
    prep = prepare(mission_scenario(flight_s), filter_name)
    before = rtsys.get_allocation_stats().alloc
    fly(prep.inputs, prep.work, prep.buffers, prep.stats)
    return rtsys.get_allocation_stats().alloc - before


def per_tick(filter_name: str) -> float:
    _allocations(1.0, filter_name)  # load the kernels
    short, long = _allocations(5.0, filter_name), _allocations(10.0, filter_name)
    return (long - short) / (2500.0)  # 500 Hz: 2,500 ticks more


def test_a_tick_without_a_filter_allocates_nothing(counting):
    assert per_tick("none") == 0.0


def test_a_c3bf_tick_allocates_only_when_the_tie_break_acts(counting):
    tie_share = float(simulate(mission_scenario(10.0), "c3bf").flags[:, FLAG_TIE_BREAK].mean())
    assert 0.02 < tie_share < 0.3  # the mission does exercise the tie-break
    # Before the allocation-free rows, QP work and controller: 71 per tick.
    assert per_tick("c3bf") <= 40 * tie_share


def test_a_rotor_filter_tick_allocates_only_its_wrench(counting):
    assert per_tick("c3bf-rotor") <= 1.0  # the filtered thrusts' wrench, A f (numba's matrix product)
