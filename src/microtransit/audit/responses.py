"""Response delays (rule 7 of :mod:`microtransit.audit`, docs/design.md §6). SFL I: every
delay is a member of the set ``D``, drawn for an idle vehicle standing at a stop, driving
to an idle stop or to a rider who cancelled on the way, and the vehicle leaves no earlier
than the response to its last draw (and never leaves an idle stand without one). SFL
II-IV: no response delay at all.

Each vehicle's trips and legs are read into plain arrays once (:class:`_Trips`,
:class:`_Legs`): a day has thousands of draws, and filtering the tables with pandas for
each of them was most of the audit's time (docs/experiments.md, "`sweep paper`, second
round")."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from microtransit.audit._context import AuditContext, Stand, records
from microtransit.audit.tolerances import TOL


@dataclass(frozen=True)
class _Trips:
    """One vehicle's trips as arrays, what the rule asks of them."""

    since: np.ndarray  # when the work began: t_assigned (planned) or t_pickup
    until: np.ndarray  # when it ended: t_dropoff, else (planned) the cancel or no-show
    cancelled: np.ndarray | None  # status "cancelled" (None: the table has no t_cancel)
    t_cancel: np.ndarray | None
    pickup_stop: list[str]

    @classmethod
    def of(cls, tv: pd.DataFrame, *, planned: bool) -> _Trips:
        drop = tv["t_dropoff"].to_numpy()
        has_cancel = "t_cancel" in tv.columns
        cancelled = (tv["status"] == "cancelled").to_numpy(dtype=bool) if (
            "status" in tv.columns) else np.zeros(len(tv), dtype=bool)
        if planned and "t_no_show" in tv.columns:
            drop = np.where(np.isfinite(drop), drop, np.where(
                cancelled, tv["t_cancel"].to_numpy(), tv["t_no_show"].to_numpy()))
        since = tv["t_assigned" if planned else "t_pickup"].to_numpy()
        return cls(since, drop, cancelled if has_cancel else None,
                   tv["t_cancel"].to_numpy(dtype=np.float64) if has_cancel else None,
                   [str(s) for s in tv["pickup_stop"]] if has_cancel else [])

    def busy(self, t: float) -> bool:
        """Whether the vehicle had work at ``t``, before any plan applied at ``t``: somebody
        on board, or (planned) a request assigned earlier and not yet dropped off, nor given
        up on as a no-show, nor cancelled."""
        return bool(np.any((self.since < t - TOL) & (self.until > t + TOL)))

    def cancelled_by(self, t: float) -> set[str]:
        """The pickup stops of the vehicle's riders who had cancelled by ``t``."""
        if self.cancelled is None or self.t_cancel is None:
            return set()
        gone = np.flatnonzero(self.cancelled & (self.t_cancel <= t + TOL))
        return {self.pickup_stop[k] for k in gone}


@dataclass(frozen=True)
class _Legs:
    """One vehicle's legs (in time order) and stands, as arrays."""

    t_depart: np.ndarray
    t_arrive: np.ndarray
    unoccupied_relocation: np.ndarray  # a relocation leg
    empty_service: np.ndarray  # a service leg with nobody on board
    to_stop: list[str]
    stand_a: np.ndarray
    stand_b: np.ndarray

    @classmethod
    def of(cls, g: pd.DataFrame, sv: list[Stand]) -> _Legs:
        kind = g["kind"].to_numpy(dtype=object)
        return cls(g["t_depart"].to_numpy(dtype=np.float64),
                   g["t_arrive"].to_numpy(dtype=np.float64), kind == "relocate",
                   (kind == "service") & (g["onboard_requests"].to_numpy() == 0),
                   [str(s) for s in g["to_stop"]],
                   np.array([st.a for st in sv], dtype=np.float64),
                   np.array([st.b for st in sv], dtype=np.float64))

    def stand_of_draw(self, t: float, cancelled: set[str] | None) -> int | None:
        """The stand a draw at ``t`` belongs to: the one the vehicle stands in, or the one
        its leg ends in when it drives unoccupied (a driver told of work on the way): a
        relocation, or a service leg to a rider who cancelled on the way (``cancelled``:
        their pickup stops, None for any); None while in service."""
        inside = np.flatnonzero((self.stand_a - TOL <= t) & (t <= self.stand_b + TOL))
        if len(inside):
            return int(inside[0])
        on = np.flatnonzero((self.t_depart < t - TOL) & (self.t_arrive > t + TOL))
        if not len(on):
            return None
        for k in on:
            if not (self.unoccupied_relocation[k] or (self.empty_service[k] and (
                    cancelled is None or self.to_stop[k] in cancelled))):
                return None
        arrive = float(self.t_arrive[on[-1]])
        near = np.flatnonzero(np.abs(self.stand_a - arrive) <= TOL)
        return int(near[0]) if len(near) else None


def check_responses(ctx: AuditContext) -> list[str]:
    """SFL I: every drawn delay in ``D``, drawn for an idle vehicle, and respected before it
    leaves; SFL II-IV: no delay at all."""
    by_vehicle, stands, responses = ctx.by_vehicle, ctx.stands, ctx.responses
    sc = ctx.scenario
    if not sc.response_delay:
        if len(responses):
            return [f"{len(responses)} response delay(s) at SFL {sc.sfl}, which has none "
                    f"(first: vehicle {int(responses.iloc[0].vehicle_id)} at "
                    f"{float(responses.iloc[0].t):.1f})"]
        return []
    out = []
    d_set = np.sort(ctx.response_times)
    # With re-assignment a request can leave a vehicle unseen by the tables (trips name the
    # last vehicle only), so "assigned and not dropped off" is only evidence of work without it.
    planned = not sc.engine.reassigns(sc.sfl)
    by_trips = {v: _Trips.of(g, planned=planned) for v, g in ctx.trips_by_vehicle if len(g)}
    legs = {vid: _Legs.of(g, stands[vid]) for vid, g in by_vehicle.items()}
    # each draw belongs to the stand the vehicle leaves after responding: the one it stands
    # in, or the one its relocation leg ends in (a driver told of work on the way)
    draws: dict[tuple[int, int], list[tuple[float, float]]] = {}
    rows: list[Any] = records(responses)
    for r in rows:
        vid, t, d = int(r.vehicle_id), float(r.t), float(r.delay_s)
        k = int(np.searchsorted(d_set, d))
        near = [d_set[j] for j in (k - 1, k) if 0 <= j < len(d_set)]
        if not near or min(abs(x - d) for x in near) > 1e-9:
            out.append(f"vehicle {vid} response delay {d:g} s at {t:.1f} is not in the "
                       f"response-time set")
        tv = by_trips.get(vid)
        if tv is not None and tv.busy(t):
            out.append(f"vehicle {vid} response delay at {t:.1f} while not idle")
        if vid not in legs:
            continue  # it never moved: it stood at its first stop all day
        cancelled = None if not planned else set() if tv is None else tv.cancelled_by(t)
        n = legs[vid].stand_of_draw(t, cancelled)
        if n is None:
            out.append(f"vehicle {vid} response delay at {t:.1f} while driving in service")
            continue
        draws.setdefault((vid, n), []).append((t, d))
    for vid, sv in stands.items():
        out += _departures_after_draws(vid, sv, draws, by_trips.get(vid), planned=planned)
    return out


def _departures_after_draws(vid: int, sv: list[Stand],
                            draws: dict[tuple[int, int], list[tuple[float, float]]],
                            tv: _Trips | None, *, planned: bool) -> list[str]:
    """Each departure no earlier than the response to its stand's last draw; no departure
    after standing idle without a draw."""
    out = []
    for n, st in enumerate(sv):
        if not np.isfinite(st.b):
            continue
        mine = sorted(draws.get((vid, n), []))
        if mine:
            t, d = mine[-1]
            if st.b < t + d - TOL:
                out.append(f"vehicle {vid} left {st.stop} at {st.b:.1f}, before its "
                           f"response at {t:.1f} + {d:g} s")
        elif planned and not (tv is not None and tv.busy(st.a)):
            # it stood idle there, so it left on an instruction it had to respond to
            out.append(f"vehicle {vid} left {st.stop} at {st.b:.1f} after standing idle, "
                       "with no response delay")
    return out
