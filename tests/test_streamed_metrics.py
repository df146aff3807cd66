"""Metrics without a log (simulation/streamed_metrics.py) against the metrics of the full log.

``simulate_metrics`` accumulates the metrics inside the compiled loop; ``flight_metrics(simulate(...))``
computes them from the log with numpy. Every key but the timing ones must be equal, bit for bit, on every
shipped scenario with every filter and on campaign flights, and the streamed flight must not have fallen
back to the log (which would make the comparison empty). The building blocks are checked against numpy
itself: the streamed pairwise sum, the fused-multiply-add products, the clearance of one point.
"""

from __future__ import annotations

import numpy as np
import pytest

from quadcbf.campaigns.chunk import prepare as prepare_chunk
from quadcbf.campaigns.library import load_spec
from quadcbf.safety.config import SafetyConfig
from quadcbf.safety.geometry import center_distance_m, surface_distance_m
from quadcbf.safety.obstacles import box, cylinder, sphere
from quadcbf.scenarios.library import shipped_scenarios
from quadcbf.scenarios.loader import load_scenario
from quadcbf.scenarios.model import Scenario
from quadcbf.simulation import flight_stats as fs
from quadcbf.simulation.clock import cycles_per_second
from quadcbf.simulation.loop import fly
from quadcbf.simulation.metrics import beyond_end_face, flight_metrics
from quadcbf.simulation.runner import finish, prepare, rotor_filter_problem, simulate, simulate_metrics, with_filter
from quadcbf.simulation.stream_geometry import metric_rows, point_clearance
from quadcbf.simulation.stream_sums import (
    matmat3_column,
    matvec3,
    new_sums,
    pairwise_add,
    pairwise_start,
    pairwise_total,
)
from quadcbf.trajectories.minsnap import MinimumSnap
from quadcbf.vehicle import iris

TIMING = ("filter_time_us", "wall_time_s", "loop_time_s", "real_time_factor")
FILTERS = ("none", "c3bf", "distance", "c3bf-rotor")


def streamed(scenario):
    """simulate_metrics' path, asserting it stayed streamed (no fall-back to the log)."""
    prep = prepare(scenario, streamed=True)
    assert prep is not None and prep.buffers.state.shape[0] == 1
    diverged, loop_cycles, x_end = fly(prep.inputs, prep.work, prep.buffers, prep.stats)
    rate = cycles_per_second()
    return finish(prep, diverged, loop_cycles / rate, x_end, 0.0, rate)


def assert_same(logged: dict, stream: dict) -> None:
    assert set(logged) == set(stream)
    for key in logged:
        if key in TIMING:
            assert (logged[key] is None) == (stream[key] is None), key
            continue
        assert stream[key] == logged[key], (key, logged[key], stream[key])
        assert type(stream[key]) is type(logged[key]), key


def test_pairwise_sum_is_numpys_sum():
    rng = np.random.default_rng(7)
    ints, floats = new_sums(1)
    for n in [*range(1, 300), 1023, 1024, 1025, 4097, 65537, 250_001]:
        values = rng.normal(size=n) * 10.0 ** rng.uniform(-6, 6, size=n)
        pairwise_start(ints, floats, 0, n)
        for v in values:
            pairwise_add(ints, floats, 0, v)
        assert pairwise_total(floats, 0) == np.sum(values), n
        assert pairwise_total(floats, 0) / n == np.mean(values), n


def test_fused_products_are_numpys_matmul():
    """The rounding of numpy's (n, 3) @ (3,) and (n, 3) @ (3, 3) on this machine's OpenBLAS (n >= 2)."""
    rng = np.random.default_rng(8)
    for n in (2, 3, 17, 5000):
        d = rng.normal(size=(n, 3)) * 5.0
        axis = rng.normal(size=3)
        rot = rng.normal(size=(3, 3))
        z = d @ axis
        y = d @ rot
        for i in range(n):
            assert matvec3(d[i, 0], d[i, 1], d[i, 2], axis) == z[i]
            for c in range(3):
                assert matmat3_column(d[i, 0], d[i, 1], d[i, 2], rot, c) == y[i, c]


def test_point_clearance_is_the_logs_clearance():
    rng = np.random.default_rng(9)
    shapes = [sphere((1.0, 2.0, 1.0), 0.4, (0.3, -0.1, 0.0)),
              cylinder((0.0, 1.0, 1.0), 0.3, 1.2, axis=(0.6, -0.8, 0.0)),
              cylinder((2.0, 0.0, 0.0), 0.5),
              cylinder((1.0, 1.0, 1.0), 0.2, 0.8, axis=(0.3, 0.4, 0.866), velocity=(0.1, 0.0, 0.2)),
              box((1.0, -1.0, 1.0), (0.6, 0.4, 1.0), yaw_deg=33.0, velocity=(0.0, 0.2, 0.0))]
    rows = metric_rows(shapes)
    points = rng.normal(size=(400, 3)) * 1.5 + 1.0
    times = np.linspace(0.0, 8.0, 400)
    radius = 0.2
    for j, ob in enumerate(shapes):
        clearance = surface_distance_m(points, ob, times) - radius
        center = center_distance_m(points, ob, times)
        beyond = beyond_end_face(points, ob, times)
        center[beyond] = ob.radius_m + radius + clearance[beyond]
        assert beyond.any() or ob.shape != "cylinder" or not np.isfinite(ob.height_m)
        for k in range(len(points)):
            got = point_clearance(points[k, 0], points[k, 1], points[k, 2], times[k], rows[j], radius)
            assert got == (clearance[k], center[k]), (ob.shape, k)


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_shipped_scenarios_streamed_equal_logged(name):
    for filter_name in FILTERS:
        scenario = with_filter(load_scenario(name), filter_name)
        if rotor_filter_problem(scenario):  # c3bf-rotor refused (a delayed vehicle): nothing to compare
            continue
        assert_same(flight_metrics(simulate(scenario)), streamed(scenario))


@pytest.mark.parametrize("start_z, goal_z", [(0.45, 0.45), (1.2, 0.42), (0.42, 1.5)])
def test_rotor_ground_gap_streamed_equals_logged_when_it_is_the_minimum(start_z, goal_z):
    """Low, descending and climbing flights past a far sphere: the rotor discs' ground gap is the flight's
    minimum, which the in-loop metrics skip computing while the centre's height less the envelope clears it."""
    trajectory = MinimumSnap([[0.0, 0.0, start_z], [2.0, 0.5, goal_z]], speed_m_s=1.0)
    scenario = Scenario(name="low", duration_s=3.0, vehicle=iris(), vehicle_radius_m=0.2, trajectory=trajectory,
                        initial_position_m=np.array([0.0, 0.0, start_z]), obstacles=(sphere([0.0, 4.0, 3.0], 0.3),),
                        safety=SafetyConfig(filter="c3bf"))
    logged = flight_metrics(simulate(scenario))
    assert_same(logged, streamed(scenario))
    assert 0.0 < logged["min_rotor_clearance_m"] < min(start_z, goal_z)  # the ground's: the sphere is 3 m off


def campaign_scenarios(count: int = 12):
    """Flights of the shipped random_fields campaign: every filter, on several fields (all shapes)."""
    spec = load_spec("random_fields")
    flights = [spec.flight(i) for i in range(count)]
    return [sc for _, sc in prepare_chunk(spec, flights)]


def test_campaign_flights_streamed_equal_logged():
    scenarios = campaign_scenarios()
    kinds = {ob.shape for sc in scenarios for ob in sc.obstacles}
    assert {"sphere", "cylinder"} <= kinds
    for scenario in scenarios:
        assert_same(flight_metrics(simulate(scenario)), streamed(scenario))


def _array_bytes(record) -> list[int]:
    """The sizes of every array in a record and its nested records, in order."""
    if isinstance(record, np.ndarray):
        return [record.nbytes]
    if isinstance(record, tuple):
        return [n for member in record for n in _array_bytes(member)]
    return []


@pytest.mark.parametrize("name", ["sec6_two_spheres", "sec7_two_spheres_minsnap", "sec6_two_spheres_path"])
def test_memory_does_not_grow_with_the_flight(name):
    """Every array of a streamed flight's records (inputs, work, buffers, accumulators) has the same size for
    a 2 s and a 20 s flight: a trajectory is sampled in the loop from its pieces, not tabled beforehand."""
    base = load_scenario(name)
    from dataclasses import replace

    sizes = []
    for duration in (2.0, 20.0):
        prep = prepare(replace(base, duration_s=duration), streamed=True)
        sizes.append(_array_bytes((prep.inputs, prep.work, prep.buffers, prep.stats)))
    assert sizes[0] == sizes[1]
    assert prep.inputs.guide_data.table.shape[0] == 0


def test_a_tiny_candidate_buffer_gives_the_same_rotor_clearance(monkeypatch):
    """With room for 2 rotor-disc candidates the buffer fills at once and is searched early, again and again:
    the minimum must still be the log's, to the last bit (flight_stats.py's argument)."""
    scenarios = [with_filter(load_scenario("sec7_three_cylinders"), "c3bf"), *campaign_scenarios(4)]
    logged = [flight_metrics(simulate(sc)) for sc in scenarios]
    monkeypatch.setattr(fs, "CANDIDATES", 2)
    for scenario, expected in zip(scenarios, logged, strict=True):
        prep = prepare(scenario, streamed=True)
        assert prep.stats.candidates.shape[0] == 2
        assert_same(expected, streamed(scenario))


def test_diverged_flight_raises_like_the_logged_one():
    from dataclasses import replace

    from quadcbf.simulation.runner import FlightDivergedError

    bad = replace(load_scenario("sec6_two_spheres"), physics_hz=2.0, control_hz=2.0)  # 2 Hz really diverges
    with pytest.raises(FlightDivergedError) as logged:
        simulate(bad)
    with pytest.raises(FlightDivergedError) as stream:
        simulate_metrics(bad)
    assert str(stream.value) == str(logged.value)


def test_every_flight_has_one_record_type():
    """Waypoint, time and path missions, every filter, with and without the log: one numba type of the flight's
    records, so the flight loop is compiled once per process, not once per kind of flight (cold start)."""
    import numba

    kinds = set()
    for name in sorted(shipped_scenarios()):
        for filter_name in FILTERS:
            scenario = with_filter(load_scenario(name), filter_name)
            if rotor_filter_problem(scenario):
                continue
            for mode in (False, True):
                prep = prepare(scenario, streamed=mode)
                kinds.add(tuple(numba.typeof(r) for r in (prep.inputs, prep.work, prep.buffers, prep.stats)))
    assert len(kinds) == 1


def test_packed_metric_rows_are_unpacks_metric_rows_bit_for_bit() -> None:
    """The geometry rows built from the packed obstacles equal metric_rows(unpack(packed)) as bits, for every
    shape, odd axes and yaws included."""
    from quadcbf.safety.obstacles import pack, unpack
    from quadcbf.simulation.stream_geometry import packed_metric_rows

    rng = np.random.default_rng(3)
    obstacles = []
    for _ in range(60):
        c, v = rng.uniform(-9.0, 9.0, 3), rng.uniform(-1.0, 1.0, 3)
        obstacles += [sphere(c, rng.uniform(0.1, 2.0), v),
                      cylinder(c, rng.uniform(0.1, 2.0), rng.choice([rng.uniform(0.1, 5.0), np.inf]),
                               rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3), v),
                      box(c, rng.uniform(0.1, 3.0, 3), rng.uniform(-720.0, 720.0), v)]
    packed = pack(obstacles)
    assert np.array_equal(packed_metric_rows(packed).view(np.int64), metric_rows(unpack(packed)).view(np.int64))
