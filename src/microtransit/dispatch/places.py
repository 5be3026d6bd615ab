"""Places per kind (seats, wheelchair places) packed into one integer for the hot loops.

A request of ``p`` persons takes ``p`` seats, or, when it needs a wheelchair place, that
place and ``p - 1`` seats (docs/operating-rules.md "Places"). The route search checks a
load after every pickup; with two kinds of place that would be two comparisons per step,
so a load is one integer with a field per kind (:data:`FIELD_BITS` bits each) and a
vehicle's route starts from an *offset* that puts each field ``GUARD - 1 - places`` above
its load: a field reaches its guard bit exactly when its load exceeds the vehicle's places
of that kind, so ``load & OVER`` is true iff some kind is over (one ``and`` per step, as
fast as the single comparison it replaces). Loads stay far below ``GUARD``, so no field
carries into the next.
"""

from __future__ import annotations

FIELD_BITS = 20
GUARD = 1 << (FIELD_BITS - 1)
#: The guard bits of both fields: ``load & OVER`` is non-zero iff a kind is over its places.
OVER = GUARD | (GUARD << FIELD_BITS)


def pax_code(passengers: int, wheelchair: bool) -> int:
    """The places a request takes, packed: its seats, plus its wheelchair place."""
    w = 1 if wheelchair else 0
    return (passengers - w) + (w << FIELD_BITS)


def start_offset(seats: int, wheelchair_places: int) -> int:
    """What a vehicle's packed load starts from (see the module docstring)."""
    return (GUARD - 1 - seats) + ((GUARD - 1 - wheelchair_places) << FIELD_BITS)


def unpack(load: int, offset: int = 0) -> tuple[int, int]:
    """``(seats, wheelchair places)`` taken by a packed ``load`` started at ``offset``."""
    x = load - offset
    return x & ((1 << FIELD_BITS) - 1), x >> FIELD_BITS
