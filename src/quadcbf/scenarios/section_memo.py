"""Validated scenario sections remembered by their data, so that many scenarios sharing a section validate it once.

A campaign's flights differ in their mission, obstacles and a few swept or drawn keys; their [vehicle],
[controller], [safety], [plant] ... tables are mostly the same data, and validating them again was about a
sixth of the time a campaign flight's scenario takes to validate (0.1 of 0.6 ms, measured).
``section(parse, table, *args)`` returns ``parse(table, *args)``, from memory when a table of equal data
(types included: 1, 1.0 and true are different keys), the same prefix and file and equal ``args`` was
parsed before. Only a section whose result is an immutable value of its table and arguments alone may be
remembered (no file read, no clock, no question to the environment). A
section that fails is never remembered: its ScenarioError is raised again, the same, each time.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any, TypeVar

from quadcbf.scenarios.validation import Table

T = TypeVar("T")

MAX_SECTIONS = 512
"""Sections kept; the memory is emptied when full (a campaign needs a handful, one per distinct table)."""

_MEMORY: dict[tuple, tuple[tuple, Any]] = {}
"""key -> (the arguments, the parsed section)."""


class _UnkeyableError(Exception):
    """A value frozen() cannot key: its section is parsed every time."""


def frozen(value: Any) -> Hashable:
    """``value`` (parsed TOML: tables, arrays, strings, numbers, booleans, dates) as a hashable key in which
    equal keys mean equal data of equal types (floats by their bits: -0.0 is not 0.0, and NaN keys NaN)."""
    cls = type(value)
    if cls is dict:
        return cls, tuple((k, frozen(v)) for k, v in value.items())
    if cls is list or cls is tuple:
        return cls, tuple(frozen(v) for v in value)
    if isinstance(value, float):
        return cls, value.hex()
    try:
        hash(value)
    except TypeError:
        raise _UnkeyableError from None
    return cls, value


def _argument_key(value: Any) -> Hashable:
    """An argument by its data, or an object that has none (a Vehicle of arrays) by its identity: the memory
    holds the arguments with the result, so the identity is not reused while the entry lives."""
    try:
        return frozen(value)
    except _UnkeyableError:
        return "object", id(value)


def section(parse: Callable[..., T], table: Table, *args: Any) -> T:
    """``parse(table, *args)``, remembered by (parse, the table's file, prefix and data, args)."""
    try:
        key = (parse, table.source, table.prefix, frozen(table.data), tuple(_argument_key(a) for a in args))
    except _UnkeyableError:
        return parse(table, *args)
    entry = _MEMORY.get(key)
    if entry is not None:
        return entry[1]
    value = parse(table, *args)
    if len(_MEMORY) >= MAX_SECTIONS:
        _MEMORY.clear()
    _MEMORY[key] = (args, value)
    return value


def forget() -> None:
    """Empty the memory (tests; a process that wants every section validated afresh)."""
    _MEMORY.clear()
