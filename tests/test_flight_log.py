"""FlightLog files: a saved log loads back exactly; anything else is a ValueError naming the file."""

from __future__ import annotations

import numpy as np
import pytest

from quadcbf.dynamics.state import STATE_SIZE
from quadcbf.simulation.log import CMD_WIDTH, LOG_ARRAYS, FlightLog


def tiny_log() -> FlightLog:
    n = 3
    return FlightLog(np.arange(n) * 0.01, np.zeros((n, STATE_SIZE)), np.zeros((n, 18)), np.zeros((n, CMD_WIDTH)),
                     np.zeros((n, 0)), np.zeros((n, 0), dtype=bool), np.zeros((n, 4)), np.zeros(n),
                     np.zeros((0, 13)), {"scenario": "tiny", "filter": "none"})


def test_a_saved_log_loads_back(tmp_path):
    log = tiny_log()
    back = FlightLog.load(log.save(tmp_path / "flight.npz"))
    assert back.meta == log.meta
    for name in LOG_ARRAYS:
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name))


def test_a_foreign_npz_is_not_a_flight_log(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, state=np.zeros((3, STATE_SIZE)), weights=np.ones(4))
    with pytest.raises(ValueError, match=r"other.npz: not a quadcbf flight log \(missing arrays: meta, time_s, "
                                         r"reference, command, barrier, active, flags, filter_time_us, obstacles\)"):
        FlightLog.load(path)


def test_a_log_with_an_array_missing_names_it(tmp_path):
    path = tiny_log().save(tmp_path / "flight.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files if k != "flags"}
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=r"flight.npz: not a quadcbf flight log \(missing arrays: flags\)"):
        FlightLog.load(path)


def test_a_npy_or_a_text_file_is_not_a_flight_log(tmp_path):
    npy = tmp_path / "one.npy"
    np.save(npy, np.zeros(3))
    with pytest.raises(ValueError, match=r"one.npy: not a quadcbf flight log \(a single .npy array"):
        FlightLog.load(npy)
    text = tmp_path / "notes.npz"
    text.write_text("hello, not numpy\n")
    with pytest.raises(ValueError, match=r"notes.npz: not a quadcbf flight log"):
        FlightLog.load(text)


def test_a_meta_that_is_not_json_is_named(tmp_path):
    path = tiny_log().save(tmp_path / "flight.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["meta"] = np.array("not json")
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=r"flight.npz: not a quadcbf flight log \(meta is not JSON"):
        FlightLog.load(path)
