"""Settings that can never let a day finish, found before the day (docs/dispatch.md,
"Settings that cannot finish a day").

Two things are known before the first epoch and decide whether a request can ever be
served:

- **Seats.** A group larger than ``dispatch.capacity`` fits in no shuttle. Request files
  are checked row by row when read; a generated day (``ridership``, ``day``) is checked
  here, against the same setting.
- **What serving costs against what waiting costs.** The dispatcher leaves a request
  unserved when its penalty ``g_n`` (:func:`microtransit.dispatch.master.penalty`) is below
  what serving it adds to the route cost. Serving request ``n`` decided at epoch start
  ``t`` adds at least ``wait_weight * (t_dec - e_n) + ride_weight * (dwell_s + direct_n)``:
  no pickup before the decision takes effect (``t_dec = t + epoch_s`` under the paper's
  plan latency, ``t`` without), no ride shorter than a dwell plus the direct trip, and no
  other rider or driving made cheaper by adding a stop. If at every epoch start up to the
  day's limit that lower bound exceeds ``g_n``, no column serving ``n`` can ever beat
  leaving it (with every vehicle empty, a route's cost is at least the sum of its
  requests' bounds). When that holds for every request, nothing is ever served and the day
  cannot finish: the scenario is refused, naming the setting. When it holds for some, the
  day may still fail; the engine then names the setting in its late error.

Under the paper's penalty (``delta_s * 2^(age / 10 epoch_s)``, capped at ``penalty_cap``)
the margin ``g_n - bound`` is convex in the epoch start while the penalty is below its
cap and falls once capped, so it is largest at one of four epoch starts: the first and the
last of the request, and the two either side of the cap; only those are evaluated.
"""

from __future__ import annotations

import math

import numpy as np

from microtransit._types import BoolArray
from microtransit.config import DispatchParams
from microtransit.demand.model import Demand
from microtransit.dispatch.master import penalty
from microtransit.dispatch.types import RequestTable
from microtransit.errors import InputError

#: The dispatch settings that set the price of serving against waiting, in the order a
#: refusal names the first one that differs from the paper's.
PRICE_SETTINGS = ("epoch_s", "wait_weight", "ride_weight", "delta_s", "penalty_cap",
                  "dwell_s")


def check_capacity(demand: Demand, params: DispatchParams) -> None:
    """InputError (naming ``dispatch.capacity``, the largest group and its request) if a
    group of the day does not fit in one shuttle."""
    pax = np.asarray(demand.passengers, dtype=np.int64)
    over = np.flatnonzero(pax > params.capacity)
    if not len(over):
        return
    n = int(over[np.argmax(pax[over])])
    raise InputError(
        f"{params.capacity} seats per shuttle, but the day holds {len(over)} group(s) larger "
        f"(up to {int(pax[n])} riders, request {demand.request_id[n]}): they can never be "
        f"served; raise dispatch.capacity to at least {int(pax[n])}",
        field="dispatch.capacity")


def epoch_starts(service_start_s: float, epoch_s: float, t_limit_s: float) -> int:
    """How many epoch starts ``service_start_s + k * epoch_s`` lie at or before the limit."""
    return math.floor((t_limit_s - service_start_s) / epoch_s) + 1


def never_worth_serving(requests: RequestTable, params: DispatchParams, *,
                        service_start_s: float, t_limit_s: float,
                        latency: str = "epoch") -> BoolArray:
    """For each request, whether serving it costs more than leaving it unserved at every
    epoch start up to ``t_limit_s`` (the bound of the module docstring), under the engine's
    plan ``latency`` (``EngineParams.latency``)."""
    n = len(requests)
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    l = params.epoch_s  # noqa: E741 (the paper's l)
    lag = l if latency == "epoch" else 0.0
    k_last = epoch_starts(service_start_s, l, t_limit_s) - 1
    e = requests.t_request
    # the first epoch start that shows the request (strictly after it under latency)
    first = np.ceil((e - service_start_s) / l).astype(np.int64)
    on_edge = service_start_s + first * l == e
    first = np.maximum(first + (on_edge & (lag > 0)), 0)
    cap_age = 10.0 * l * math.log2(params.penalty_cap / params.delta_s)
    below_cap = np.floor((e + cap_age - service_start_s) / l).astype(np.int64)
    ride = params.ride_weight * (params.dwell_s + requests.direct_s)
    for i in range(n):
        if first[i] > k_last:  # never shown before the limit: nothing to price
            out[i] = True
            continue
        ks = {int(first[i]), k_last}
        ks.update(int(np.clip(k, first[i], k_last)) for k in (below_cap[i], below_cap[i] + 1))
        worth = False
        for k in ks:
            t = service_start_s + k * l
            g, _ = penalty(t, float(e[i]), params, direct_s=float(requests.direct_s[i]))
            if g >= params.wait_weight * (t + lag - e[i]) + ride[i]:
                worth = True
                break
        out[i] = not worth
    return out


def price_setting(params: DispatchParams) -> str:
    """The dispatch setting a refusal names: the first of :data:`PRICE_SETTINGS` that
    differs from the paper's value (``wait_weight`` when none does)."""
    paper = DispatchParams()
    return next((f for f in PRICE_SETTINGS if getattr(params, f) != getattr(paper, f)),
                "wait_weight")


def price_text(params: DispatchParams, latency: str = "epoch") -> str:
    """The settings that price serving against waiting, in words, for messages."""
    weights = f"wait_weight = {params.wait_weight:g}, ride_weight = {params.ride_weight:g}"
    if params.penalty_rule == "service":
        return f"{weights}, the service penalty rule"
    return (f"{weights}, epoch_s = {params.epoch_s:g} s, latency = {latency}, against "
            f"the paper penalty delta_s = {params.delta_s:g} s doubling every 10 epochs up to "
            f"penalty_cap = {params.penalty_cap:g}")


def check_serving_pays(requests: RequestTable, params: DispatchParams, *,
                       service_start_s: float, t_limit_s: float,
                       latency: str = "epoch") -> BoolArray:
    """:func:`never_worth_serving`; InputError (naming :func:`price_setting`) if that
    holds for every request of a non-empty day."""
    never = never_worth_serving(requests, params, service_start_s=service_start_s,
                                t_limit_s=t_limit_s, latency=latency)
    if len(never) and never.all():
        name = price_setting(params)
        value = getattr(params, name)
        shown = f"{value:g}" if isinstance(value, float) else str(value)
        raise InputError(
            f"{shown} leaves no request of the day ever worth serving: at "
            f"every epoch until {t_limit_s / 3600:.1f} h serving costs more than leaving it "
            f"unserved ({price_text(params, latency)}); change dispatch.{name}, or use "
            'dispatch.penalty_rule = "service"', field=f"dispatch.{name}")
    return never
