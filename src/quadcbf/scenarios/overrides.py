"""Dotted-key overrides of a parsed scenario: ``{"safety.kappa": 2.0, "obstacles.0.radius": 0.4}``.

A dotted key walks the parsed TOML from the top: a part names a table's key, or, inside an array of
tables (``[[obstacles]]``) or any array, an index ``0 .. n - 1`` (``n`` appends a new element, so several
keys can build a new obstacle). Tables that do not exist yet are created; the value replaces whatever the
key held, a whole table or array included. The result is a new dict (the input is never changed), still
unvalidated: build the scenario from it with ``quadcbf.scenarios.loader.parse_scenario`` so it is
checked exactly like a file. A key that cannot be followed (an empty part, an index into a table that is
a number, an index past the end) is a :class:`ScenarioError` naming that key.

Used by campaigns (sweeps and random draws, quadcbf.campaigns) and meant for a command line's
``--set KEY=VALUE``.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from quadcbf.scenarios.validation import ScenarioError, describe

__all__ = ["apply_overrides", "load_with_overrides", "parse_set", "split_key"]


def split_key(key: str, source: Path | str | None = None) -> list[str]:
    """The parts of a dotted key; ScenarioError for an empty key or an empty part (``"a..b"``)."""
    if not isinstance(key, str) or not key:
        raise ScenarioError(source, str(key), "an override key must be a non-empty dotted key such as 'safety.kappa'")
    parts = key.split(".")
    if any(not p.strip() for p in parts):
        raise ScenarioError(source, key, "an override key must not have an empty part (e.g. 'safety.kappa')")
    return parts


def _index(part: str, length: int, key: str, where: str, source: Path | str | None) -> int:
    """An array index 0 .. length (length appends), from a key part."""
    if not part.isdigit():
        raise ScenarioError(source, key, f"{where} is an array (of {length}): expected an index 0..{length}, "
                                         f"got {part!r}")
    i = int(part)
    if i > length:
        raise ScenarioError(source, key, f"{where} has {length} element(s): index {i} is past the end "
                                         f"(use 0..{length - 1}, or {length} to append)")
    return i


def _set(data: dict[str, Any], key: str, value: Any, source: Path | str | None) -> None:
    """Set one dotted key in ``data`` (modified in place), creating tables on the way."""
    parts = split_key(key, source)
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = ".".join(parts[:depth]) or "the scenario"
        if isinstance(node, dict):
            if last:
                node[part] = copy.deepcopy(value)
                return
            if part not in node:
                node[part] = {}
            elif not isinstance(node[part], (dict, list)):
                raise ScenarioError(source, key, f"{'.'.join(parts[:depth + 1])} is {describe(node[part])}, "
                                                 "not a table or an array, so it has no keys")
            node = node[part]
        elif isinstance(node, list):
            i = _index(part, len(node), key, where, source)
            if i == len(node):
                node.append({})
            if last:
                node[i] = copy.deepcopy(value)
                return
            if not isinstance(node[i], (dict, list)):
                raise ScenarioError(source, key, f"{where}.{i} is {describe(node[i])}, not a table or an array, "
                                                 "so it has no keys")
            node = node[i]
        else:  # pragma: no cover - every branch above descends only into a dict or a list
            raise AssertionError(node)


def plain_copy(value: Any) -> Any:
    """A deep copy of TOML-shaped data: dicts and lists copied level by level, numbers, strings and booleans
    as they are (immutable), anything else by ``copy.deepcopy``; several times faster than deepcopy alone."""
    if isinstance(value, dict):
        return {k: plain_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain_copy(v) for v in value]
    if value is None or isinstance(value, (str, int, float, bool)):
        return value
    return copy.deepcopy(value)


def apply_overrides(data: Mapping[str, Any], overrides: Mapping[str, Any],
                    source: Path | str | None = None) -> dict[str, Any]:
    """A deep copy of ``data`` with every dotted key of ``overrides`` set, in the order given.

    ``source`` names where the overrides came from in errors (a campaign spec, ``--set``).
    """
    out = plain_copy(dict(data))
    for key, value in overrides.items():
        _set(out, key, value, source)
    return out


SET_SOURCE = "--set"


def parse_set(items: Sequence[str]) -> dict[str, Any]:
    """``["safety.kappa=2", "name=x"]`` from a command line: {dotted key: value}, in order.

    A value is read as a TOML value (``2``, ``2.5``, ``true``, ``[1, 0, 0]``, ``"text"``, ``{...}``); what
    is not one is taken as a plain string (``safety.filter=none``). ScenarioError (key ``--set``) for an
    item without ``=`` or with an empty key."""
    from quadcbf.scenarios.toml_files import tomllib

    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(SET_SOURCE, "", f"expected KEY=VALUE (a dotted scenario key such as "
                                                f"safety.kappa=2), got {item!r}")
        split_key(key, SET_SOURCE)
        try:
            value = tomllib.loads(f"v = {text.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = text.strip()
        out[key] = value
    return out


def _bracketed(key: str) -> str:
    """``obstacles.0.radius`` as the loader names it: ``obstacles[0].radius``."""
    out = ""
    for part in key.split("."):
        out += f"[{part}]" if part.isdigit() and out else (f".{part}" if out else part)
    return out


def load_with_overrides(name_or_path: str | Path, overrides: Mapping[str, Any] | None = None):
    """The scenario of a file or shipped name with dotted-key ``overrides`` applied, validated like the file.

    A problem with an overridden key is the loader's ScenarioError naming that key, with ``(from --set
    KEY=VALUE)`` added so the command line is seen to be its cause."""
    from quadcbf.scenarios.loader import load_scenario, parse_scenario, read_scenario_data

    if not overrides:
        return load_scenario(name_or_path)
    data, path = read_scenario_data(name_or_path)
    changed = apply_overrides(data, overrides, path)
    try:
        return parse_scenario(changed, path)
    except ScenarioError as err:
        culprit = next((k for k in overrides if err.key and (err.key == _bracketed(k) or
                                                              err.key.startswith(_bracketed(k) + ".") or
                                                              err.key.startswith(_bracketed(k) + "[") or
                                                              _bracketed(k).startswith(err.key + "."))), None)
        if culprit is None:
            raise
        raise ScenarioError(err.path, err.key, f"{err.reason} (from --set {culprit}="
                                               f"{overrides[culprit]!r})") from None
