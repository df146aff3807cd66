"""Typed, checked reads from a parsed TOML table, with errors that name the file and the dotted key.

The loader builds a scenario section by section; every value goes through one of these readers so the
same rules hold everywhere, for every section (new ones included): booleans are not numbers; integers
(also numpy's, from code) are accepted where floats are expected, and one too large for a float is an
error, not an OverflowError; NaN and infinities are refused unless a key explicitly allows ``inf``;
vectors have a fixed length; arrays have at most limits.MAX_ARRAY_ITEMS entries; unknown keys are
reported with the allowed ones and the closest match (typos are the usual cause). Values quoted in a
message are shortened, and a message is one line whatever the file's names hold.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import difflib
import math
import numbers
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from quadcbf.errors import InputError, one_line
from quadcbf.scenarios.limits import MAX_ARRAY_ITEMS, fmt

__all__ = ["ScenarioError", "Table", "check_number", "check_vector", "describe", "fmt", "reraise_as", "short_repr"]

_MISSING: Any = object()
SHORT_REPR_CHARS = 60
"""Longest quoted value in a message (a longer one is cut, with '...')."""


class ScenarioError(InputError):
    """A scenario file that cannot be used: which file, which dotted key, and why.

    ``path`` is the file (None for data parsed from memory), ``key`` the dotted key such as
    ``"obstacles[1].radius"`` (``""`` for the file as a whole), ``reason`` the human explanation.
    ``str()`` reads ``"{file}: {key}: {reason}"`` (the key part is left out when the key is empty).
    """

    def __init__(self, path: Path | str | None, key: str, reason: str) -> None:
        super().__init__(path, key, reason)
        self.path = Path(path) if path is not None else None
        self.key = key
        self.reason = reason

    def __str__(self) -> str:
        file = str(self.path) if self.path is not None else "<scenario>"
        text = f"{file}: {self.key}: {self.reason}" if self.key else f"{file}: {self.reason}"
        return one_line(text)


def short_repr(value: Any, limit: int = SHORT_REPR_CHARS) -> str:
    """``repr(value)``, cut to ``limit`` characters with '...' (a key or a string may be huge)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit] + "..."


def _integer_text(value: int) -> str:
    """An integer for a message; a huge one as its order of magnitude (str() refuses > 4300 digits)."""
    value = int(value)
    if value.bit_length() <= 64:
        return str(value)
    return f"about {'-' if value < 0 else ''}1e{math.floor(math.log10(abs(value)))}"


def _is_number(value: Any) -> bool:
    """A real number that is not a boolean: int, float and numpy's integer and float scalars."""
    if type(value) is float or type(value) is int:  # the common case, without the ABC check
        return True
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def describe(value: Any) -> str:
    """A TOML-flavoured description of a value's type, for 'expected X, got Y' messages."""
    if isinstance(value, (bool, np.bool_)):
        return f"a boolean ({str(bool(value)).lower()})"
    if isinstance(value, numbers.Integral):
        return f"an integer ({_integer_text(value)})"
    if isinstance(value, numbers.Real):
        return f"a float ({float(value)})"
    if isinstance(value, str):
        return f"a string ({short_repr(value)})"
    if isinstance(value, list):
        return f"an array of length {len(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, (dt.datetime, dt.date, dt.time)):
        return f"a date/time ({value})"
    return type(value).__name__


@contextlib.contextmanager
def reraise_as(source: Path | None, key: str) -> Iterator[None]:
    """Turn a ValueError raised by a constructor (trajectory, obstacle, config) into a ScenarioError."""
    try:
        yield
    except ScenarioError:
        raise
    except ValueError as exc:
        raise ScenarioError(source, key, str(exc)) from exc


class Table:
    """A TOML table being read: its data, its dotted prefix, and the file it came from."""

    def __init__(self, data: Mapping[str, Any], prefix: str, source: Path | None) -> None:
        self.data = data
        self.prefix = prefix
        self.source = source

    def key(self, name: str) -> str:
        """Dotted key of a member, e.g. ``obstacles[1].radius``."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, reason: str) -> ScenarioError:
        """An error about member ``name`` (``""`` for the table itself)."""
        return ScenarioError(self.source, self.key(name) if name else self.prefix, reason)

    def has(self, name: str) -> bool:
        return name in self.data

    def check_keys(self, allowed: Sequence[str], misplaced: Mapping[str, str] | None = None) -> None:
        """Refuse keys not in ``allowed``; ``misplaced`` gives a specific reason for known-elsewhere keys."""
        misplaced = misplaced or {}
        for name in self.data:
            if name in allowed:
                continue
            if name in misplaced:
                raise self.error(name, misplaced[name])
            close = difflib.get_close_matches(name, allowed, n=1, cutoff=0.6) if len(name) < 200 else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise self.error(name, f"unknown key {short_repr(name)}{hint} (allowed keys: {', '.join(allowed)})")

    def _get(self, name: str, default: Any) -> Any:
        if name in self.data:
            return self.data[name]
        if default is _MISSING:
            raise self.error(name, "required key is missing")
        return default

    def number(
        self,
        name: str,
        default: Any = _MISSING,
        *,
        positive: bool = False,
        nonnegative: bool = False,
        allow_inf: bool = False,
        within: tuple[float, float] | None = None,
        unit: str = "",
    ) -> float:
        """A finite float (``inf`` only if allowed), optionally > 0 or >= 0 and ``within`` [lo, hi]."""
        if name not in self.data and default is not _MISSING:
            return default
        return check_number(
            self._get(name, default), self.key(name), self.source,
            positive=positive, nonnegative=nonnegative, allow_inf=allow_inf, within=within, unit=unit,
        )

    def integer(self, name: str, default: Any = _MISSING, *, within: tuple[int, int] | None = None) -> int:
        """An integer (not a float, not a boolean; numpy's integers too), optionally ``within`` [lo, hi]."""
        value = self._get(name, default)
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
            raise self.error(name, f"expected an integer, got {describe(value)}")
        value = int(value)
        if within is not None and not within[0] <= value <= within[1]:
            raise self.error(name, f"must be an integer from {within[0]} to {within[1]}, got {_integer_text(value)}")
        return value

    def string(self, name: str, default: Any = _MISSING, *, choices: Sequence[str] | None = None) -> str:
        """A string, optionally one of ``choices`` (with the closest suggested on a miss)."""
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"expected a string, got {describe(value)}")
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, choices, n=1, cutoff=0.6) if len(value) < 200 else []
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise self.error(name, f"unknown value {short_repr(value)}{hint} (choose from {', '.join(choices)})")
        return value

    def boolean(self, name: str, default: Any = _MISSING) -> bool:
        value = self._get(name, default)
        if not isinstance(value, bool):
            raise self.error(name, f"expected true or false, got {describe(value)}")
        return value

    def vector(self, name: str, default: Any = _MISSING, length: int = 3, *,
               within: tuple[float, float] | None = None, unit: str = "") -> list[float]:
        """A list of ``length`` finite numbers, each optionally ``within`` [lo, hi]."""
        if name not in self.data and default is not _MISSING:
            return default
        return check_vector(self._get(name, default), self.key(name), self.source, length, within=within, unit=unit)

    def vectors(self, name: str, length: int = 3, *, within: tuple[float, float] | None = None,
                unit: str = "") -> list[list[float]]:
        """A list of vectors (e.g. waypoints), each checked as by :meth:`vector`."""
        value = self._get(name, _MISSING)
        if not isinstance(value, list):
            raise self.error(name, f"expected an array of {length}-vectors, got {describe(value)}")
        self._check_count(name, value)
        return [check_vector(v, f"{self.key(name)}[{i}]", self.source, length, within=within, unit=unit)
                for i, v in enumerate(value)]

    def numbers(self, name: str, *, positive: bool = False, within: tuple[float, float] | None = None,
                unit: str = "") -> list[float]:
        """A list of finite numbers of any length (e.g. segment durations)."""
        value = self._get(name, _MISSING)
        if not isinstance(value, list):
            raise self.error(name, f"expected an array of numbers, got {describe(value)}")
        self._check_count(name, value)
        return [
            check_number(v, f"{self.key(name)}[{i}]", self.source, positive=positive, within=within, unit=unit)
            for i, v in enumerate(value)
        ]

    def _check_count(self, name: str, value: list) -> None:
        """Refuse an array longer than limits.MAX_ARRAY_ITEMS (the reason is beside the limit)."""
        if len(value) > MAX_ARRAY_ITEMS:
            raise self.error(name, f"has {len(value):,} entries, more than the {MAX_ARRAY_ITEMS:,} a scenario "
                                   f"array may have (a long list of points belongs in a CSV trajectory)")

    def table(self, name: str, *, required: bool = False) -> Table:
        """A sub-table (an empty one when absent and not required)."""
        value = self._get(name, _MISSING if required else {})
        if not isinstance(value, dict):
            raise self.error(name, f"expected a table [{self.key(name)}], got {describe(value)}")
        return Table(value, self.key(name), self.source)

    def tables(self, name: str) -> list[Table]:
        """An array of tables (``[[name]]``), empty when absent."""
        value = self._get(name, [])
        if not isinstance(value, list):
            raise self.error(name, f"expected an array of tables [[{name}]], got {describe(value)}")
        self._check_count(name, value)
        out = []
        for i, item in enumerate(value):
            key = f"{self.key(name)}[{i}]"
            if not isinstance(item, dict):
                raise ScenarioError(self.source, key, f"expected a table, got {describe(item)}")
            out.append(Table(item, key, self.source))
        return out


def check_number(
    value: Any,
    key: str,
    source: Path | None,
    *,
    positive: bool = False,
    nonnegative: bool = False,
    allow_inf: bool = False,
    within: tuple[float, float] | None = None,
    unit: str = "",
) -> float:
    """``value`` as a float, refusing booleans, non-numbers, NaN, infinities and out-of-range values.

    ``within`` = (lo, hi) is a physically sensible range (scenarios/limits.py); ``inf``, when allowed,
    is exempt from its upper end.
    """
    if not _is_number(value):
        raise ScenarioError(source, key, f"expected a number, got {describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise ScenarioError(source, key, f"the integer {_integer_text(value)} is too large for a float "
                                         f"(at most about 1.8e308)") from None
    if math.isnan(x):
        raise ScenarioError(source, key, "must be a number, got nan")
    if math.isinf(x) and not (allow_inf and x > 0):
        raise ScenarioError(source, key, f"must be a finite number, got {x}")
    if positive and not x > 0:
        raise ScenarioError(source, key, f"must be > 0, got {fmt(x)}")
    if nonnegative and not x >= 0:
        raise ScenarioError(source, key, f"must be >= 0, got {fmt(x)}")
    if within is not None and not math.isinf(x):
        lo, hi = within
        if not lo <= x <= hi:
            units = f" {unit}" if unit else ""
            raise ScenarioError(source, key, f"must be between {lo:g} and {hi:g}{units}, got {fmt(x)}")
    return x


def check_vector(value: Any, key: str, source: Path | None, length: int = 3, *,
                 within: tuple[float, float] | None = None, unit: str = "") -> list[float]:
    """``value`` as a list of ``length`` finite floats, each optionally ``within`` [lo, hi]."""
    if not isinstance(value, list):
        raise ScenarioError(source, key, f"expected an array of {length} numbers, got {describe(value)}")
    if len(value) != length:
        raise ScenarioError(source, key, f"expected {length} numbers, got {len(value)}")
    return [check_number(v, f"{key}[{i}]", source, within=within, unit=unit) for i, v in enumerate(value)]
