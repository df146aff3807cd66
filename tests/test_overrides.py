"""Dotted-key overrides of parsed scenario data (scenarios/overrides.py): set, create, index, refuse."""

from __future__ import annotations

import copy

import pytest

from quadcbf.scenarios.loader import parse_scenario, read_scenario_data
from quadcbf.scenarios.overrides import apply_overrides
from quadcbf.scenarios.validation import ScenarioError

BASE = {"name": "x", "duration": 5.0, "safety": {"kappa": 1.0},
        "obstacles": [{"shape": "sphere", "center": [3, 0, 1], "radius": 0.5}],
        "trajectory": {"kind": "minsnap", "waypoints": [[0, 0, 1], [6, 0, 1]], "speed": 1.5}}


def test_sets_existing_keys_creates_tables_and_indexes_arrays_without_touching_the_input():
    before = copy.deepcopy(BASE)
    wind = [6, 0, 0]
    out = apply_overrides(BASE, {"safety.kappa": 2.0, "wind.mean": wind, "obstacles.0.radius": 0.4,
                                 "trajectory.waypoints.1.2": 1.5})
    assert before == BASE  # the input is never changed
    assert out["safety"] == {"kappa": 2.0}
    assert out["wind"] == {"mean": [6, 0, 0]}  # the table was created
    assert out["obstacles"][0] == {"shape": "sphere", "center": [3, 0, 1], "radius": 0.4}
    assert out["trajectory"]["waypoints"] == [[0, 0, 1], [6, 0, 1.5]]
    wind[0] = 99  # the value was copied in, not shared
    assert out["wind"]["mean"] == [6, 0, 0]


def test_index_n_appends_so_several_keys_build_a_new_element():
    out = apply_overrides(BASE, {"obstacles.1.shape": "sphere", "obstacles.1.center": [4, 1, 1],
                                 "obstacles.1.radius": 0.3})
    assert len(out["obstacles"]) == 2 and out["obstacles"][1] == {"shape": "sphere", "center": [4, 1, 1],
                                                                   "radius": 0.3}
    scenario = parse_scenario(out)  # the result validates like a file
    assert [ob.radius_m for ob in scenario.obstacles] == [0.5, 0.3]


def test_whole_tables_are_replaced_and_later_keys_win():
    out = apply_overrides(BASE, {"safety": {"filter": "none"}, "safety.margin": 0.2})
    assert out["safety"] == {"filter": "none", "margin": 0.2}


@pytest.mark.parametrize(("key", "reason"), [
    ("safety.kappa.x", "safety.kappa is a float (1.0), not a table or an array"),
    ("obstacles.5.radius", "obstacles has 1 element(s): index 5 is past the end"),
    ("obstacles.first.radius", "obstacles is an array (of 1): expected an index 0..1, got 'first'"),
    ("safety..kappa", "must not have an empty part"),
    ("", "non-empty dotted key"),
    ("name.x", "name is a string ('x'), not a table or an array"),
])
def test_a_key_that_cannot_be_followed_is_an_error_naming_the_key(key, reason):
    with pytest.raises(ScenarioError) as info:
        apply_overrides(BASE, {key: 1}, "spec.toml")
    assert info.value.key == key and reason in info.value.reason
    assert str(info.value).startswith("spec.toml: ")


def test_overrides_of_a_shipped_scenario_are_validated_by_the_loader():
    data, path = read_scenario_data("sec6_two_spheres")
    assert parse_scenario(apply_overrides(data, {"safety.kappa": 2.0}), path).safety.kappa == 2.0
    with pytest.raises(ScenarioError, match=r"safety\.kappa: must be > 0"):
        parse_scenario(apply_overrides(data, {"safety.kappa": -1.0}), path)


def test_plain_copy_is_deep_and_equal() -> None:
    from quadcbf.scenarios.overrides import plain_copy

    data = {"a": [1, 2.5, {"b": [True, None, "x"]}], "c": {"d": (1, [2])}}
    out = plain_copy(data)
    assert out == data
    out["a"][2]["b"].append(0)
    out["c"]["d"][1].append(3)
    assert data == {"a": [1, 2.5, {"b": [True, None, "x"]}], "c": {"d": (1, [2])}}
