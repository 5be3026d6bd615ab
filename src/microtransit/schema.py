"""One typed schema for every settings table: each field's type and range, declared on it.

A settings dataclass declares each field with :func:`setting` (its default and its rule)
and calls :func:`check_fields` in ``__post_init__``. A value of the wrong type (``true``
for a count, ``2.5`` for a capacity, ``"no"`` for a switch), a NaN or infinity, or a value
out of range raises :class:`SettingError`, which names ``table.key``, the value and what
was expected; read from a file it becomes one :class:`~microtransit.errors.InputError`
line that names the file too. Integer values of a float field (TOML's ``dwell_s = 30``)
are stored as floats, so a scenario written back reads the same.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any, Literal

Kind = Literal["int", "float", "bool", "str", "choice"]


class SettingError(ValueError):
    """A setting's value has the wrong type or lies out of its range."""

    def __init__(self, key: str, value: Any, expected: str) -> None:
        self.key = key
        self.value = value
        self.expected = expected
        super().__init__(f"{key} = {toml_repr(value)}: expected {expected}")


@dataclass(frozen=True)
class Rule:
    """What one field accepts."""

    kind: Kind
    lo: float | None = None  # inclusive bounds (``lo_open``: lo itself excluded)
    hi: float | None = None
    lo_open: bool = False
    # the accepted values; a live collection (a base.registry.Registry) also admits names
    # registered after the field was declared
    choices: Collection[str] = ()
    optional: bool = False  # None (TOML: the key left out) allowed
    unit: str = ""

    def expected(self) -> str:
        """What the field accepts, in words."""
        if self.kind == "bool":
            text = "true or false"
        elif self.kind == "choice":
            text = "one of " + ", ".join(f'"{c}"' for c in self.choices)
        elif self.kind == "str":
            text = "a non-empty string"
        else:
            noun = "an integer" if self.kind == "int" else "a finite number"
            text = noun + self._range()
            if self.unit:
                text += f" ({self.unit})"
        return text + (" or nothing" if self.optional else "")

    def _range(self) -> str:
        lo, hi = _num(self.lo), _num(self.hi)
        if self.lo is not None and self.hi is not None:
            return f" from {lo} to {hi}" if not self.lo_open else f" above {lo} and at most {hi}"
        if self.lo is not None:
            return f" above {lo}" if self.lo_open else f" of at least {lo}"
        if self.hi is not None:
            return f" of at most {hi}"
        return ""

    def check(self, key: str, value: Any) -> Any:
        """``value`` normalised (an int for a float field becomes a float), or raise."""
        if value is None and self.optional:
            return None
        bad = SettingError(key, value, self.expected())
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise bad
            return value
        if self.kind in ("str", "choice"):
            if not isinstance(value, str) or not value:
                raise bad
            if self.kind == "choice" and value not in self.choices:
                raise bad
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        if self.kind == "int" and not isinstance(value, int):
            raise bad
        if not math.isfinite(value):
            raise bad
        if self.lo is not None and (value < self.lo or (self.lo_open and value == self.lo)):
            raise bad
        if self.hi is not None and value > self.hi:
            raise bad
        return float(value) if self.kind == "float" else value


def setting(default: Any, kind: Kind, **rule: Any) -> Any:
    """A dataclass field with ``default`` and its :class:`Rule`."""
    return dataclasses.field(default=default, metadata={"rule": Rule(kind, **rule)})


def rule_of(cls: type, name: str) -> Rule | None:
    """The rule declared on field ``name`` of ``cls`` (None for a nested table)."""
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f.metadata.get("rule")
    raise KeyError(name)


def check_fields(obj: Any, table: str) -> None:
    """Check (and normalise) every field of a frozen settings dataclass against its rule."""
    for f in dataclasses.fields(obj):
        rule: Rule | None = f.metadata.get("rule")
        if rule is None:
            continue
        key = f"{table}.{f.name}" if table else f.name
        value = rule.check(key, getattr(obj, f.name))
        object.__setattr__(obj, f.name, value)


def toml_repr(value: Any) -> str:
    """``value`` as TOML writes it (``true``, ``"abc"``, ``nan``), for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float) and not math.isfinite(value):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return repr(value)


def _num(x: float | None) -> str:
    if x is None:
        return ""
    return str(int(x)) if x == int(x) else f"{x:g}"
