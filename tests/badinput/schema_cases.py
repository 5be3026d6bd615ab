"""Bad values for every field of a settings dataclass, generated from its declared rule.

Each field (``microtransit.schema.rule_of``) gets: a boolean where it wants no boolean (a
string or an integer where it wants one), a value of the wrong kind (a fraction for an
integer, a word for a number, a number for a string), NaN for a number, the empty string
for a string, an unlisted word for a choice, and the values just outside its bounds (its
open lower bound itself).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from microtransit.schema import Rule, rule_of


def bad_values(rule: Rule) -> list[tuple[str, Any]]:
    """``(label, value)`` pairs ``rule`` must refuse."""
    if rule.kind == "bool":
        return [("string", "no"), ("int", 1)]
    if rule.kind in ("str", "choice"):
        extra = ("unlisted", "no-such-choice") if rule.kind == "choice" else ("empty", "")
        return [("bool", True), ("number", 5), extra]
    out: list[tuple[str, Any]] = [("bool", True)]
    if rule.kind == "int":
        out.append(("fraction", 2.5))
        below: Any = None if rule.lo is None else int(rule.lo) - 1
        above: Any = None if rule.hi is None else int(rule.hi) + 1
    else:
        out += [("string", "four"), ("nan", float("nan"))]
        if rule.lo is None:
            below = None
        elif rule.lo_open:
            below = rule.lo  # the open bound itself
        else:
            below = rule.lo / 1000 if rule.lo > 0 else rule.lo - 1.0  # e.g. epoch_s = 0.001
        above = None if rule.hi is None else rule.hi * 2
    if below is not None:
        out.append(("below-lo", below))
    if above is not None:
        out.append(("above-hi", above))
    return out


def field_cases(cls: type) -> list[tuple[str, str, Any]]:
    """``(case id, field name, value)`` for every ruled field of ``cls``, every bad value."""
    cases = []
    for f in dataclasses.fields(cls):
        rule = rule_of(cls, f.name)
        if rule is None:  # a nested table
            continue
        cases += [(f"{f.name}-{label}", f.name, value) for label, value in bad_values(rule)]
    return cases
