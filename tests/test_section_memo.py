"""The loader's memory of validated sections (scenarios/section_memo.py): shared when the data is equal,
never when it differs (types and zero signs included), and a failing section fails the same every time."""

from __future__ import annotations

import copy

import pytest

from quadcbf.scenarios.loader import ScenarioError, parse_scenario, read_scenario_data
from quadcbf.scenarios.section_memo import forget, frozen, section
from quadcbf.scenarios.validation import Table


@pytest.fixture()
def data():
    forget()
    loaded, _ = read_scenario_data("sec7_two_spheres_minsnap")
    return loaded


def test_equal_sections_are_validated_once_and_shared(data):
    other = copy.deepcopy(data)
    other["obstacles"][0]["radius"] = 0.45  # the flights differ in their obstacles, not their sections
    a, b = parse_scenario(data), parse_scenario(other)
    assert a.obstacles != b.obstacles
    for name in ("vehicle", "gains", "safety", "world", "wind", "plant", "sensing"):
        assert getattr(a, name) is getattr(b, name), name


def test_a_changed_section_is_validated_again(data):
    other = copy.deepcopy(data)
    other.setdefault("safety", {})["kappa"] = 2.5
    a, b = parse_scenario(data), parse_scenario(other)
    assert b.safety.kappa == 2.5 and a.safety.kappa != 2.5
    assert a.vehicle is b.vehicle


def test_the_controller_follows_its_vehicle(data):
    """The controller's gains depend on the vehicle: a vehicle section that differs gives its own gains."""
    other = copy.deepcopy(data)
    other.setdefault("vehicle", {})["motor_time_constant"] = 0.02
    a, b = parse_scenario(data), parse_scenario(other)
    assert a.vehicle is not b.vehicle and a.gains is not b.gains


def test_a_failing_section_fails_alike_each_time(data):
    bad = copy.deepcopy(data)
    bad.setdefault("safety", {})["kappa"] = -1.0
    messages = []
    for _ in range(2):
        with pytest.raises(ScenarioError, match=r"safety\.kappa") as info:
            parse_scenario(bad)
        messages.append(str(info.value))
    assert messages[0] == messages[1]
    assert parse_scenario(data).safety.kappa > 0  # the good data still parses


def test_keys_tell_types_and_zero_signs_apart():
    assert frozen({"a": 1}) != frozen({"a": 1.0}) != frozen({"a": True})
    assert frozen([0.0]) != frozen([-0.0])
    assert frozen([float("nan")]) == frozen([float("nan")])
    assert frozen({"a": [1.0, 2.0]}) == frozen({"a": [1.0, 2.0]})


def test_a_value_without_a_key_is_parsed_every_time():
    calls = []

    def parse(table: Table) -> int:
        calls.append(1)
        return len(calls)

    forget()
    unkeyable = Table({"x": {1, 2}}, "t", None)  # a set: not TOML data, no key
    assert section(parse, unkeyable) == 1 and section(parse, unkeyable) == 2
    keyed = Table({"x": [1, 2]}, "t", None)
    assert section(parse, keyed) == 3 and section(parse, keyed) == 3
