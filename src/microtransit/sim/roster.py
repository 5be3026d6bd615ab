"""Who is on duty: shifts, the drive back to the end stop, and breaks (docs/operating-rules.md
"Shifts and breaks").

A vehicle with shifts is, at each decision time, one of

- ``off``: before a shift, or after it (back at its end stop): not dispatched, not
  rebalanced, not counted anywhere;
- ``on``: in service; the dispatcher gives it only routes that end, with the drive to its
  end stop (without one: to an idle stop), one epoch before its shift ends (the engine
  acts once per epoch, so a vehicle idle then still reaches its end stop by the shift end);
- ``home``: its shift is ending: it finishes nothing new and drives to its end stop, then
  goes ``off``;
- ``to-break``: idle when its break is due, driving to the nearest idle stop for it;
- ``break``: taking its break at an idle stop, for the break's length.

A break is taken at the first decision time from its earliest start at which the vehicle
is idle: at once when it stands at an idle stop, else on arrival at the nearest one. While
a break is due, the end limit is the break's latest start (less an epoch) with the drive
to an idle stop, so the vehicle is idle there by then (a human driver's response delay
may make it later by at most that delay).
With a group's ``break_rule = "staggered"`` the earliest starts of a group's vehicles are
spread evenly over the window (vehicle ``k`` of ``n`` from ``earliest + k (latest -
earliest) / n``), so a group idle together does not all break at once. A vehicle without
shifts is always ``on`` (the paper).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from microtransit.fleet import VehicleSpec


@dataclass
class Duty:
    """One vehicle's duty state and record."""

    state: str  # "off" | "on" | "home" | "break"
    shift: int = 0  # index of the current (or next) shift
    next_break: int = 0  # index of the next break not yet taken
    break_until: float = -math.inf
    # (start, end of service, back at the end stop) per shift worked
    shifts_worked: list[tuple[float, float, float]] = field(default_factory=list)
    breaks_taken: list[tuple[float, float]] = field(default_factory=list)  # (start, end)


class Roster:
    """The duty of every vehicle over the day (see the module docstring)."""

    def __init__(self, specs: list[VehicleSpec], epoch_s: float) -> None:
        self.specs = specs
        self.epoch_s = float(epoch_s)
        self.timed = any(sp.shifts for sp in specs)
        self.duty = [Duty("off" if sp.shifts else "on") for sp in specs]
        self._started: list[float] = [math.nan] * len(specs)
        self._ended: list[float] = [math.nan] * len(specs)
        # each vehicle's rank in its group, and the group's size: staggered break starts
        sizes: dict[int, int] = {}
        self._rank: list[int] = []
        for sp in specs:
            self._rank.append(sizes.get(sp.group, 0))
            sizes[sp.group] = self._rank[-1] + 1
        staggered = [sp.break_rule == "staggered" for sp in specs]
        self._size = [sizes[sp.group] if st else 1 for sp, st in zip(specs, staggered,
                                                                       strict=True)]
        self._rank = [r if st else 0 for r, st in zip(self._rank, staggered, strict=True)]

    def break_from(self, i: int, k: int) -> float:
        """The earliest start of vehicle ``i``'s break ``k``, staggered in its group."""
        b = self.specs[i].breaks[k]
        return b.earliest_s + self._rank[i] * (b.latest_s - b.earliest_s) / self._size[i]

    def retired(self) -> bool:
        """Whether every vehicle has shifts and all of them are over (no more service)."""
        return all(sp.shifts and d.state == "off" and d.shift >= len(sp.shifts)
                   for sp, d in zip(self.specs, self.duty, strict=True))

    def on_duty(self, i: int) -> bool:
        """Whether vehicle ``i`` may be given work (dispatched) or rebalanced."""
        return self.duty[i].state == "on"

    def done(self, i: int) -> bool:
        """Whether vehicle ``i`` is out of service for good or between shifts."""
        return self.duty[i].state == "off"

    def end_limit(self, i: int) -> tuple[float, str]:
        """``(end_by, why)`` of vehicle ``i``'s routes: ``why`` is ``"shift"`` (the route
        must end, with the drive to its end stop, by ``end_by``), ``"break"`` (with the
        drive to an idle stop) or ``""`` (no limit: ``end_by`` is inf)."""
        sp, d = self.specs[i], self.duty[i]
        if not sp.shifts or d.shift >= len(sp.shifts):
            return math.inf, ""
        end = sp.shifts[d.shift][1]
        if d.next_break < len(sp.breaks):
            b = sp.breaks[d.next_break]
            if b.latest_s < end:
                return b.latest_s - self.epoch_s, "break"
        return end - self.epoch_s, "shift"

    def update(self, i: int, t: float, *, idle: bool, standing: bool, at_idle_stop: bool,
               time_home: float, since: float = math.nan) -> str:
        """Advance vehicle ``i``'s duty at decision time ``t``; returns what the engine must
        do: ``"go-home"`` (send it to its end stop), ``"go-break"`` (to an idle stop, for
        its break), ``"arrived"`` (back at its end stop: out of service) or ``""``.

        ``idle``: nothing on board or planned; ``standing``: at a stop, not driving;
        ``at_idle_stop``: standing at an idle stop; ``time_home``: seconds from ``t`` to
        its end stop (0 at it); ``since``: when it reached the stop it stands at (its
        return, when that is its end stop).
        """
        sp, d = self.specs[i], self.duty[i]
        if not sp.shifts:
            return ""
        if d.state == "off":
            if d.shift < len(sp.shifts) and t >= sp.shifts[d.shift][0]:
                d.state = "on"
                # in service from its shift start (the engine first sees it at a decision),
                # or from its return, when its last shift's drive back ran past that start
                back = d.shifts_worked[-1][2] if d.shifts_worked else -math.inf
                self._started[i] = max(sp.shifts[d.shift][0], back)
            else:
                return ""
        if d.state == "break":
            if t < d.break_until:
                return ""
            d.state = "on"
        # a break starts when the vehicle is free at its stop: after the dwell of its last
        # visit there (``since``), which may end after the decision time
        start = t if math.isnan(since) else max(t, since)
        if d.state == "to-break":
            if standing and at_idle_stop:
                self._start_break(i, start)
                return ""
            return "go-break"
        if d.state == "on":
            end = sp.shifts[d.shift][1]
            if idle and t + self.epoch_s + time_home > end - self.epoch_s:
                d.state = "home"
                self._ended[i] = t
            elif (idle and d.next_break < len(sp.breaks)
                  and t >= self.break_from(i, d.next_break)):
                if standing and at_idle_stop:
                    self._start_break(i, start)
                    return ""
                d.state = "to-break"
                return "go-break"
            else:
                return ""
        if d.state == "home":
            if standing and time_home == 0.0:
                back = t if math.isnan(since) else min(max(since, self._ended[i]), t)
                d.shifts_worked.append((self._started[i], self._ended[i], back))
                d.state = "off"
                d.shift += 1
                # breaks of the shift just ended that were never taken are skipped
                while (d.next_break < len(sp.breaks) and d.shift < len(sp.shifts)
                       and sp.breaks[d.next_break].earliest_s < sp.shifts[d.shift][0]):
                    d.next_break += 1
                return "arrived"
            return "go-home"
        return ""

    def _start_break(self, i: int, t: float) -> None:
        d = self.duty[i]
        b = self.specs[i].breaks[d.next_break]
        d.state = "break"
        d.break_until = t + b.length_s
        d.breaks_taken.append((t, d.break_until))
        d.next_break += 1

    def worked(self, i: int) -> list[tuple[float, float, float]]:
        """Vehicle ``i``'s shifts worked, ``(start, end of service, back at the end stop)``;
        a shift still running (the day ran out of work before it ended) is counted as
        worked to its end, where the vehicle stands."""
        sp, d = self.specs[i], self.duty[i]
        out = list(d.shifts_worked)
        if sp.shifts and d.state != "off" and d.shift < len(sp.shifts):
            end = sp.shifts[d.shift][1]
            out.append((self._started[i], end, end))
        return out
