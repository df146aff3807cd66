"""From a spec and a flight number to the flight's scenario, built and validated like a file.

A flight's scenario data is, in this order: the base scenario; the field's mission and obstacles (with
[fields]); the grid point's swept values; the flight's [random] draws; the flight's seed in
``[wind] seed`` and ``[sensing] seed`` where the data has that section and no seed of its own; and the
name ``<campaign>-<flight>``. It is then validated by ``parse_scenario`` exactly as a file is, so a bad
flight fails with the loader's message, as a row of the campaign.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from quadcbf.campaigns.generator import on_path_field, with_field
from quadcbf.campaigns.seeding import draws_rng, field_sequence, flight_seed
from quadcbf.campaigns.spec import CONDITION_KEY, CampaignSpec, Flight
from quadcbf.scenarios.loader import parse_scenario
from quadcbf.scenarios.model import Scenario
from quadcbf.scenarios.overrides import apply_overrides
from quadcbf.scenarios.validation import ScenarioError

SEEDED_SECTIONS = ("wind", "sensing")
"""Scenario sections with a ``seed`` key (the imperfect world's random streams): a campaign fills it in."""


class FlightInputs(NamedTuple):
    """What a flight is flown from: its swept values, its draws, its seed and the scenario data."""

    swept: dict[str, Any]
    drawn: dict[str, Any]
    seed: int
    data: dict[str, Any]


def draws(spec: CampaignSpec, field: int, replicate: int) -> dict[str, Any]:
    """The flight's [random] values: one draw per key, in the spec's order, from (seed, field, replicate)."""
    if not spec.random:
        return {}
    rng = draws_rng(spec.seed, field, replicate)
    return {key: dist.draw(rng) for key, dist in spec.random.items()}


def scenario_data(spec: CampaignSpec, point: dict[str, Any], field: int, drawn: dict[str, Any], seed: int,
                  name: str) -> dict[str, Any]:
    """The scenario data of a flight at grid ``point`` on ``field`` with these draws and seed (unvalidated)."""
    data = spec.base
    if spec.fields is not None:
        data = with_field(data, on_path_field(spec.field_params(point), field_sequence(spec.seed, field)))
    overrides = spec.overrides(point) | drawn
    data = apply_overrides(data, overrides, spec.source)
    for section in SEEDED_SECTIONS:
        table = data.get(section)
        if isinstance(table, dict) and "seed" not in table:
            table["seed"] = seed
    data["name"] = name
    return data


def flight_inputs(spec: CampaignSpec, flight: Flight, grid: list[dict[str, Any]] | None = None) -> FlightInputs:
    """A flight's inputs (module docstring for the order). ``grid``: spec.grid, if the caller has it."""
    point = (grid or spec.grid)[flight.grid_point]
    drawn = draws(spec, flight.field, flight.replicate)
    seed = flight_seed(spec.seed, flight.field, flight.replicate)
    return FlightInputs(point, drawn, seed, scenario_data(spec, point, flight.field, drawn, seed,
                                                          f"{spec.name}-{flight.index}"))


def build_scenario(spec: CampaignSpec, inputs: FlightInputs) -> Scenario:
    """The flight's Scenario; ScenarioError exactly as the loader reports a file."""
    return parse_scenario(inputs.data, spec.scenario_source)


def _fails(spec: CampaignSpec, make: Callable[[], dict[str, Any]]) -> ScenarioError | None:
    """The error of building and validating ``make()``'s scenario data, or None."""
    try:
        parse_scenario(make(), spec.scenario_source)
    except ScenarioError as err:
        return err
    return None


def _inner(spec: CampaignSpec, err: ScenarioError) -> str:
    """A flight's error inside a spec error: without the file when it is the spec itself."""
    return f"{err.key}: {err.reason}" if err.path == spec.source and err.key else str(err)


def _describe(point: dict[str, Any]) -> str:
    return ", ".join(f"{k} = {v!r}" for k, v in point.items())


def owner(err: ScenarioError, keys: list[str]) -> str | None:
    """The override key (of ``keys``) a loader error is about: the same key, or one inside or around it."""
    key = err.key.replace("[", ".").replace("]", "")
    for k in keys:
        if key == k or key.startswith(f"{k}.") or k.startswith(f"{key}."):
            return k
    return None


def check_flights(spec: CampaignSpec) -> None:
    """Before anything flies: the base (on field 0), every [random] key at its typical value and at each
    value of ``Distribution.support`` (at grid point 0, the others typical) and every grid point (on field 0,
    the draws typical) make valid scenarios. A failure is a ScenarioError naming the spec file and the spec
    key it is about (the loader's key matched to the swept or drawn key); what fails only on some fields or
    for some draws is left to the flights, which report it as a row."""
    grid = spec.grid
    typical = {key: dist.typical() for key, dist in spec.random.items()}
    seed, name = flight_seed(spec.seed, 0, 0), f"{spec.name}-0"
    base = dict(spec.base) if spec.fields is None else with_field(
        spec.base, on_path_field(spec.field_params(grid[0]), field_sequence(spec.seed, 0)))
    err = _fails(spec, lambda: {**base, "name": name})
    if err is not None:
        raise ScenarioError(spec.source, "base", f"{'on field 0: ' if spec.fields else ''}{_inner(spec, err)}")
    drawn = list(spec.random)
    for key, dist in spec.random.items():
        for value in [*dist.support(), dist.typical()]:
            err = _fails(spec, lambda k=key, v=value: scenario_data(spec, grid[0], 0, typical | {k: v}, seed, name))
            if err is not None:
                culprit = owner(err, drawn) or key
                shown = value if culprit == key else typical[culprit]
                raise ScenarioError(spec.source, f'random."{culprit}"', f"value {shown!r}: {_inner(spec, err)}")
    swept = list(spec.sweep)
    for g, point in enumerate(grid):
        err = _fails(spec, lambda point=point: scenario_data(spec, point, 0, typical, seed, name))
        if err is not None:
            culprit = owner(err, swept)
            where = f'sweep."{culprit}"' if culprit else "sweep"
            condition = point.get(CONDITION_KEY)
            if culprit is None and condition is not None:
                key = owner(err, list(spec.conditions[condition]))
                where = f'conditions.{condition}."{key}"' if key else f"conditions.{condition}"
            raise ScenarioError(spec.source, where, f"grid point {g} ({_describe(point)}): {_inner(spec, err)}")
