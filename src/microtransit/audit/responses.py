"""Response delays (rule 7 of :mod:`microtransit.audit`, docs/design.md §6). SFL I: every
delay is a member of the set ``D``, drawn for an idle vehicle standing at a stop, driving
to an idle stop or to a rider who cancelled on the way, and the vehicle leaves no earlier
than the response to its last draw (and never leaves an idle stand without one). SFL
II-IV: no response delay at all."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd

from microtransit.audit._context import AuditContext, Stand
from microtransit.audit.tolerances import TOL


def _busy(tv: pd.DataFrame | None, t: float, *, planned: bool) -> bool:
    """Whether the vehicle had work at ``t``, before any plan applied at ``t``: somebody on
    board, or (``planned``) a request assigned earlier and not yet dropped off, nor given
    up on as a no-show, nor cancelled."""
    if tv is None or not len(tv):
        return False
    drop = tv["t_dropoff"].to_numpy()
    if planned and "t_no_show" in tv.columns:
        cancelled = (tv["status"] == "cancelled").to_numpy()
        drop = np.where(np.isfinite(drop), drop, np.where(
            cancelled, tv["t_cancel"].to_numpy(), tv["t_no_show"].to_numpy()))
    since = tv["t_assigned" if planned else "t_pickup"].to_numpy()
    return bool(np.any((since < t - TOL) & (drop > t + TOL)))


def check_responses(ctx: AuditContext) -> list[str]:
    """SFL I: every drawn delay in ``D``, drawn for an idle vehicle, and respected before it
    leaves; SFL II-IV: no delay at all."""
    trips, by_vehicle, stands, responses = ctx.trips, ctx.by_vehicle, ctx.stands, ctx.responses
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
    by_trips = {int(v): g for v, g in trips.groupby("vehicle_id")}
    # each draw belongs to the stand the vehicle leaves after responding: the one it stands
    # in, or the one its relocation leg ends in (a driver told of work on the way)
    draws: dict[tuple[int, int], list[tuple[float, float]]] = {}
    rows: list[Any] = list(responses.itertuples(index=False))
    for r in rows:
        vid, t, d = int(r.vehicle_id), float(r.t), float(r.delay_s)
        k = int(np.searchsorted(d_set, d))
        near = [d_set[j] for j in (k - 1, k) if 0 <= j < len(d_set)]
        if not near or min(abs(x - d) for x in near) > 1e-9:
            out.append(f"vehicle {vid} response delay {d:g} s at {t:.1f} is not in the "
                       f"response-time set")
        if _busy(by_trips.get(vid), t, planned=planned):
            out.append(f"vehicle {vid} response delay at {t:.1f} while not idle")
        if vid not in by_vehicle:
            continue  # it never moved: it stood at its first stop all day
        n = _stand_of_draw(stands[vid], by_vehicle[vid], t,
                           _cancelled_by(by_trips.get(vid), t, planned=planned))
        if n is None:
            out.append(f"vehicle {vid} response delay at {t:.1f} while driving in service")
            continue
        draws.setdefault((vid, n), []).append((t, d))
    for vid, sv in stands.items():
        out += _departures_after_draws(vid, sv, draws, by_trips.get(vid), planned=planned)
    return out


def _cancelled_by(tv: pd.DataFrame | None, t: float, *, planned: bool) -> set[str] | None:
    """The pickup stops of the vehicle's riders who had cancelled by ``t`` (a service leg
    to one of them is a leg of an unoccupied vehicle once nobody else is planned); None
    (any stop) with re-assignment, where a request can also leave a vehicle unseen."""
    if not planned:
        return None
    if tv is None or "t_cancel" not in tv.columns:
        return set()
    gone = tv[(tv["status"] == "cancelled") & (tv["t_cancel"] <= t + TOL)]
    return {str(s) for s in gone["pickup_stop"]}


def _stand_of_draw(sv: list[Stand], g: pd.DataFrame, t: float,
                   cancelled: set[str] | None) -> int | None:
    """The stand a draw at ``t`` belongs to: the one the vehicle stands in, or the one its
    leg ends in when it drives unoccupied (a driver told of work on the way): a relocation,
    or a service leg to a rider who cancelled on the way (``cancelled``: their pickup
    stops, None for any); None while in service."""
    n = next((n for n, st in enumerate(sv) if st.a - TOL <= t <= st.b + TOL), None)
    if n is not None:
        return n
    on = g[(g.t_depart < t - TOL) & (g.t_arrive > t + TOL)]
    if not len(on):
        return None
    unoccupied = (on.kind == "relocate") | (on.kind == "service") & (
        on.onboard_requests == 0) & (True if cancelled is None else on.to_stop.isin(cancelled))
    if unoccupied.all():
        arrive = float(on.t_arrive.iloc[-1])
        return next((n for n, st in enumerate(sv) if abs(st.a - arrive) <= TOL), None)
    return None


def _departures_after_draws(vid: int, sv: list[Stand],
                            draws: dict[tuple[int, int], list[tuple[float, float]]],
                            tv: pd.DataFrame | None, *, planned: bool) -> list[str]:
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
        elif planned and not _busy(tv, st.a, planned=True):
            # it stood idle there, so it left on an instruction it had to respond to
            out.append(f"vehicle {vid} left {st.stop} at {st.b:.1f} after standing idle, "
                       "with no response delay")
    return out


