"""Dataclass fields computed on first access: the evaluation hands out its results without a second pass over the
outputs, and a field nobody reads costs nothing.

A class that derives from `Lazy` (before `@dataclass(frozen=True)`) is built by `build(cls, ready, later)`: the
fields in `ready` are set, those in `later` are zero-argument functions called the first time the field is read
(then stored). Everything else (equality, repr, `dataclasses.replace`, pickling, copying) reads the fields as usual
and so computes them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from functools import cache
from typing import Any, TypeVar

T = TypeVar("T")


class Lazy:
    """Mixin: see the module docstring."""

    def __getattribute__(self, name: str) -> Any:
        # not __getattr__: a field with a default is a class attribute, found before __getattr__ is asked
        later = object.__getattribute__(self, "__dict__").get("_later")
        make = later.get(name) if later else None
        if make is not None:
            # set before it leaves `later`: a second thread reading the field meanwhile computes it too (the same
            # value) instead of finding it neither pending nor set
            value = make()
            object.__setattr__(self, name, value)
            later.pop(name, None)
            return value
        return object.__getattribute__(self, name)

    def __getstate__(self) -> dict[str, Any]:
        state = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}  # type: ignore[arg-type]
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        for k, v in state.items():
            object.__setattr__(self, k, v)


@cache
def _field_names(cls: type) -> frozenset[str]:
    return frozenset(f.name for f in dataclasses.fields(cls))


_checked: set[tuple] = set()


def build(cls: type[T], ready: dict[str, Any], later: dict[str, Callable[[], Any]]) -> T:
    """An instance of the (frozen) dataclass `cls` with the fields `ready` set and the fields `later` computed when
    first read; every field must be in one of them. `later` becomes the instance's own (give a fresh dict)."""
    key = (cls, tuple(ready), tuple(later))
    if key not in _checked:  # the same call site gives the same keys: check each combination once
        names = _field_names(cls)
        if names != ready.keys() | later.keys() or ready.keys() & later.keys():
            raise TypeError(f"{cls.__name__}: give each of {sorted(names)} once, ready or later")
        if len(_checked) < 4096:
            _checked.add(key)
    obj = object.__new__(cls)
    fields = object.__getattribute__(obj, "__dict__")  # what object.__setattr__ would set, field by field
    fields.update(ready)
    fields["_later"] = later
    return obj
