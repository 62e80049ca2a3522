"""Reading a config's TOML tables: `Table` knows a table's key path and its allowed keys, and its getters check
each value's type, range and unit, so that every problem is a `ConfigError` whose message starts with the key path
at fault (``arm.links[1].mass: must be zero or positive (kg), got -1``) and an unknown key gets a "did you mean".
The schema itself (which tables and keys a config has) is `config`'s.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from typing import Any

from ..errors import ConfigError, DlccError

ROOT_KEYS = ("name", "title", "arm", "base", "motors", "redundancy", "trajectory", "options", "uncertainty")
"""The config's top-level keys; one found inside a table was written below a [table] header (TOML puts it there),
which the unknown-key message points out."""

MAX_MAGNITUDE = 1e9
"""Larger numbers (in SI units) are refused as non-physical; they would overflow the dynamics (l², m·l², ...)."""

DEG = "_deg"
"""Suffix of a key given in degrees instead of radians."""

MISSING: Any = object()
"""The default of a getter whose key is required."""


def kind(value: Any) -> str:
    """What a TOML value is, for a message: "a boolean", "an array", ..."""
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "a table"
    return f"a {type(value).__name__}"


def suggest(word: str, choices: Collection[str], what: str = "known keys") -> str:
    """The end of an unknown-name message: the closest of `choices`, else all of them listed as `what`."""
    close = difflib.get_close_matches(word, sorted(choices), n=1, cutoff=0.6)
    return f"did you mean '{close[0]}'?" if close else f"{what}: {', '.join(sorted(choices)) or '(none)'}"


def indexed(path: str, i: int) -> str:
    """The key path of an array's entry i (0-based, as TOML's arrays and the messages count)."""
    return f"{path}[{i}]"


class Table:
    """A TOML table at a key path that knows its allowed keys; getters check type, range and unit."""

    def __init__(self, value: Any, path: str, keys: Collection[str]) -> None:
        if not isinstance(value, dict):
            raise ConfigError(f"{path or 'the config'}: must be a table, got {kind(value)}")
        self.data = value
        self.path = path
        for key in value:
            if key not in keys:
                hint = (f" ('{key}' is a top-level key: put it above the first [table] header)"
                        if path and key in ROOT_KEYS else "")
                raise ConfigError(f"{self.at(key)}: unknown key; {suggest(key, keys)}{hint}")

    def at(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def raw(self, key: str, what: str, default: Any = MISSING) -> Any:
        if key in self.data:
            return self.data[key]
        if default is MISSING:
            raise ConfigError(f"{self.at(key)}: missing; give {what}")
        return default

    def number(self, key: str, unit: str, *, sign: str = "any", default: Any = MISSING) -> float:
        """A finite number; sign "positive" (> 0), "nonnegative" (>= 0) or "any"."""
        value = self.raw(key, f"a number in {unit}", default)
        return number(value, self.at(key), unit, sign)

    def integer(self, key: str, what: str, default: Any = MISSING) -> int:
        value = self.raw(key, what, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{self.at(key)}: must be an integer ({what}), got {kind(value)} {value!r}")
        return value

    def string(self, key: str, what: str, default: Any = MISSING, choices: Collection[str] | None = None) -> str:
        value = self.raw(key, what, default)
        if not isinstance(value, str):
            raise ConfigError(f"{self.at(key)}: must be a string ({what}), got {kind(value)} {value!r}")
        if choices is not None and value not in choices:
            close = difflib.get_close_matches(value, list(choices), n=1, cutoff=0.5)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"{self.at(key)}: '{value}' is not one of {', '.join(choices)}{hint}")
        return value

    def boolean(self, key: str, what: str, default: Any = MISSING) -> bool:
        value = self.raw(key, what, default)
        if not isinstance(value, bool):
            raise ConfigError(f"{self.at(key)}: must be true or false ({what}), got {kind(value)} {value!r}")
        return value

    def array(self, key: str, what: str, default: Any = MISSING) -> list[Any]:
        value = self.raw(key, what, default)
        if not isinstance(value, list):
            raise ConfigError(f"{self.at(key)}: must be an array ({what}), got {kind(value)}")
        return value

    def angle(self, key: str, default: Any = MISSING) -> float:
        """An angle given as `key` in rad or `key_deg` in degrees (not both)."""
        if key in self.data and key + DEG in self.data:
            raise ConfigError(f"{self.at(key + DEG)}: {self.at(key)} is given too; give the angle once")
        if key + DEG in self.data:
            return math.radians(number(self.data[key + DEG], self.at(key + DEG), "deg", "any"))
        if key not in self.data and default is MISSING:
            raise ConfigError(f"{self.at(key)}: missing; give {key} in rad or {key + DEG} in degrees")
        return self.number(key, "rad", default=default)


def number(value: Any, path: str, unit: str, sign: str) -> float:
    """`value` at key `path` as a finite, physical float; sign as for `Table.number`."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{path}: must be a number ({unit}), got {kind(value)} {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f"{path}: must be finite, got {value}")
    if abs(value) > MAX_MAGNITUDE:
        raise ConfigError(f"{path}: {value:g} {unit} is not physical; values are limited to ±{MAX_MAGNITUDE:g}")
    if sign == "positive" and value <= 0:
        raise ConfigError(f"{path}: must be positive ({unit}), got {value:g}")
    if sign == "nonnegative" and value < 0:
        raise ConfigError(f"{path}: must be zero or positive ({unit}), got {value:g}")
    return value


@contextmanager
def errors_at(path: str) -> Iterator[None]:
    """Turn a dlcc error raised by a dataclass's own validation into a ConfigError at `path`."""
    try:
        yield
    except ConfigError:
        raise
    except DlccError as exc:
        raise ConfigError(f"{path}: {exc}") from exc


def vector3(t: Table, key: str, unit: str, default: Any = MISSING) -> list[float]:
    """Three numbers at `key` of table t (a position, a vector of angles), each in `unit`."""
    values = t.array(key, f"three numbers ({unit})", default)
    if len(values) != 3:
        raise ConfigError(f"{t.at(key)}: give three numbers ({unit}), got {len(values)}")
    return [number(v, indexed(t.at(key), i), unit, "any") for i, v in enumerate(values)]
