"""Record a city-scale run's dispatch inputs once, then replay them into a dispatcher.

Column generation's speed-ups that claim to be exact must give the same decision on the
same inputs; a whole run only shows that indirectly (one different epoch changes every
later one). This records what the engine gave the dispatcher at every epoch of a
:mod:`bench_scale` case (the day, then each epoch's ``t_epoch``, vehicles and pending
requests) into a pickle, and replays those inputs into a fresh dispatcher in order, so
that two versions of the code can be compared epoch by epoch on identical inputs: the
decision's hash (plans, assignments, objective, status) and its CPU time.

Usage::

    python benchmarks/replay_epochs.py record --case 10x --minutes 10 --out rec.pkl
    python benchmarks/replay_epochs.py from-store --db sqlite:///service.sqlite --out rec.pkl
    python benchmarks/replay_epochs.py replay rec.pkl --out replay.json [--profile prof.out]
    python benchmarks/replay_epochs.py compare before.json after.json

``from-store`` records a served day instead (``microtransit serve``'s store, e.g. the one
:mod:`bench_serve` loads, ``bench_serve.py --record-epochs``): it replays the store's
inputs through the service as a restart does, taking each decision from the store, and
keeps what each epoch gave the dispatcher, with the hash of the decision the service made
(``replay`` counts the epochs whose decision equals it). Its ``day`` is the day's last
(every request booked): as in ``run``, a dispatcher is given the whole day's requests and
plans only for the pending ones.

The recording runs column generation with its wall-clock budgets lifted
(``time_limit_s`` 3600 s, ``mip_time_limit_s`` 600 s), and the replay uses the recorded
dispatch parameters, so that neither depends on the machine's load.
"""

from __future__ import annotations

import argparse
import cProfile
import hashlib
import json
import os
import pickle
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).parent))

from bench_scale import CASES, START_S, parse_setting

LIFTED = ["dispatch.time_limit_s=3600", "dispatch.mip_time_limit_s=600"]


class Recorder:
    """A dispatcher wrapper that keeps the day and every epoch's inputs."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.day: Any = None
        self.epochs: list[dict[str, Any]] = []

    def prepare(self, day: Any) -> None:
        self.day = day
        self.inner.prepare(day)

    def dispatch(self, **epoch: Any) -> Any:
        self.epochs.append({"t_epoch": epoch["t_epoch"], "vehicles": list(epoch["vehicles"]),
                            "pending": list(epoch["pending"])})
        return self.inner.dispatch(**epoch)


def record(case: str, sfl: str, minutes: float | None, settings: list[str], out: Path,
           dispatcher: str = "cg") -> None:
    import numpy as np

    from microtransit.config import Scenario
    from microtransit.demand.city_scale import nyc_scaled_morning
    from microtransit.dispatch.registry import make_dispatcher
    from microtransit.sim import simulate
    from microtransit.zone import load_zone

    scale, fleet = CASES[case]
    zone = load_zone("nyc-midtown")
    demand = nyc_scaled_morning(zone, scale, seed=0)
    overrides: dict[str, Any] = {
        "zone": "nyc-midtown", "fleet": fleet, "sfl": sfl, "dispatcher": dispatcher,
        "dispatch.preset": "service", "rebalance.enabled": False, "rebalance.park": "anywhere"}
    if minutes is not None:
        end = START_S + minutes * 60.0
        demand = demand.select(np.flatnonzero(demand.t_request < end))
        overrides["service_end_s"] = end
    overrides.update(parse_setting(s) for s in [*LIFTED, *settings])
    scenario = Scenario().with_overrides(overrides)
    rec = Recorder(make_dispatcher(scenario))
    simulate(zone, demand, scenario, dispatcher=rec)
    with open(out, "wb") as fh:
        pickle.dump({"case": case, "sfl": sfl, "minutes": minutes, "settings": settings,
                     "dispatcher": dispatcher,
                     "params": scenario.dispatch, "day": rec.day, "epochs": rec.epochs}, fh)
    print(f"recorded {len(rec.epochs)} epochs into {out}", file=sys.stderr)


class _UnrecordedError(Exception):
    """The store has no decision for this epoch (the service stopped during it)."""


def from_store(db: str, out: Path) -> None:
    """Record a served day's dispatch inputs from its store (see the module's doc)."""
    import tomllib

    from microtransit.config import Scenario
    from microtransit.service import core
    from microtransit.service.store import Store
    from microtransit.zone import load_zone

    store = Store(db)
    text = store.get_meta("scenario")
    if text is None:
        raise SystemExit(f"{db}: no served day in this store")
    scenario = Scenario.from_dict(tomllib.loads(text))
    day: list[Any] = [None]
    epochs: list[dict[str, Any]] = []

    class Capturing(core.RecordingDispatcher):
        def prepare(self, ctx: Any) -> None:
            day[0] = ctx
            super().prepare(ctx)

        def dispatch(self, **epoch: Any) -> Any:
            if epoch["t_epoch"] not in self.recorded:
                raise _UnrecordedError
            result = super().dispatch(**epoch)
            epochs.append({"t_epoch": epoch["t_epoch"], "vehicles": list(epoch["vehicles"]),
                           "pending": list(epoch["pending"]),
                           "served_hash": decision_hash(result)})
            return result

    class Replaying(core.RecordingRebalancer):
        def rebalance(self, **epoch: Any) -> Any:
            if epoch["t_now"] not in self.recorded:
                raise _UnrecordedError
            return super().rebalance(**epoch)

    patched = core.RecordingDispatcher, core.RecordingRebalancer
    core.RecordingDispatcher, core.RecordingRebalancer = Capturing, Replaying  # type: ignore[misc]
    try:
        core.Service(load_zone(scenario.zone), scenario, store,
                     lookahead=store.get_meta("lookahead"),
                     acknowledge=store.get_meta("acknowledge") or "off").close()
    except _UnrecordedError:
        pass  # the epochs before it are all there
    finally:
        core.RecordingDispatcher, core.RecordingRebalancer = patched  # type: ignore[misc]
        store.close()
    with open(out, "wb") as fh:
        pickle.dump({"case": "served", "store": db, "sfl": scenario.sfl, "minutes": None,
                     "settings": [], "dispatcher": scenario.dispatcher,
                     "params": scenario.dispatch, "day": day[0], "epochs": epochs}, fh)
    new = [len(e["pending"]) for e in epochs]
    print(f"recorded {len(epochs)} epochs of the served day into {out} (pending requests "
          f"per epoch: max {max(new, default=0)})", file=sys.stderr)


def decision_hash(result: Any) -> str:
    """A hash of everything a decision says (not its timing)."""
    s = result.stats
    text = repr((sorted(result.plans.items()), sorted(result.assigned.items()),
                 s.objective, s.status, s.columns, s.cg_iterations, s.reassigned))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def replay(path: Path, out: Path, profile: Path | None, settings: list[str],
           dispatcher: str | None = None) -> None:
    import dataclasses

    import numpy as np

    from microtransit.dispatch.cg import ColumnGenerationDispatcher
    from microtransit.dispatch.insertion import InsertionDispatcher

    with open(path, "rb") as fh:
        rec = pickle.load(fh)
    params = rec["params"]
    for key, value in (parse_setting(s) for s in settings):
        section, _, name = key.rpartition(".")
        if section == "dispatch.pricing":
            params = dataclasses.replace(
                params, pricing=dataclasses.replace(params.pricing, **{name: value}))
        elif section == "dispatch":
            params = dataclasses.replace(params, **{name: value})
        else:
            raise SystemExit(f"replay --set takes dispatch.* keys, not {key!r}")
    name = dispatcher or rec.get("dispatcher", "cg")
    disp = (InsertionDispatcher(params) if name == "insertion"
            else ColumnGenerationDispatcher(params))
    disp.prepare(rec["day"])
    prof = cProfile.Profile() if profile is not None else None
    rows = []
    for e in rec["epochs"]:
        c0 = time.process_time()
        if prof is not None:
            prof.enable()
        res = disp.dispatch(t_epoch=e["t_epoch"], vehicles=e["vehicles"], pending=e["pending"])
        if prof is not None:
            prof.disable()
        rows.append({"t_epoch": e["t_epoch"], "cpu_s": time.process_time() - c0,
                     "wall_s": res.stats.solve_s, "pending": len(e["pending"]),
                     "status": res.stats.status, "objective": res.stats.objective,
                     "hash": decision_hash(res)})
        if "served_hash" in e:  # recorded from a served day: the service's own decision
            rows[-1]["same_as_served"] = rows[-1]["hash"] == e["served_hash"]
    if prof is not None:
        assert profile is not None
        prof.dump_stats(str(profile))
    busy = np.asarray([r["cpu_s"] for r in rows if r["status"] != "empty"])
    summary = {"epochs": len(busy), "cpu_mean_s": float(busy.mean()),
               "cpu_p95_s": float(np.percentile(busy, 95)), "cpu_max_s": float(busy.max()),
               "cpu_sum_s": float(busy.sum()),
               # wall: what CPU time misses when the dispatcher has worker processes
               "wall_sum_s": float(sum(r["wall_s"] for r in rows if r["status"] != "empty")),
               "objective_sum": float(sum(r["objective"] for r in rows
                                          if r["status"] != "empty")),
               "load_avg": os.getloadavg()[0], "settings": settings}
    if any("same_as_served" in r for r in rows):
        summary["same_as_served"] = sum(bool(r.get("same_as_served")) for r in rows)
    out.write_text(json.dumps({"summary": summary, "epochs": rows}, indent=1))
    print(json.dumps(summary))


def compare(a: Path, b: Path) -> None:
    ra, rb = json.loads(a.read_text()), json.loads(b.read_text())
    diff = [(x["t_epoch"], x["hash"], y["hash"]) for x, y in
            zip(ra["epochs"], rb["epochs"], strict=True) if x["hash"] != y["hash"]]
    print(f"{a}: {ra['summary']}")
    print(f"{b}: {rb['summary']}")
    print(f"epochs with a different decision: {len(diff)} of {len(ra['epochs'])}")
    for t, ha, hb in diff[:10]:
        print(f"  t={t:.0f}: {ha} != {hb}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("--case", default="10x", choices=sorted(CASES))
    r.add_argument("--sfl", default="II")
    r.add_argument("--dispatcher", default="cg")
    r.add_argument("--minutes", type=float, default=None)
    r.add_argument("--set", dest="settings", action="append", default=[])
    r.add_argument("--out", type=Path, required=True)
    f = sub.add_parser("from-store")
    f.add_argument("--db", required=True, help="the served day's store URL")
    f.add_argument("--out", type=Path, required=True)
    p = sub.add_parser("replay")
    p.add_argument("recording", type=Path)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--profile", type=Path, default=None)
    p.add_argument("--dispatcher", choices=("cg", "insertion"), default=None,
                   help="default: the recording's")
    p.add_argument("--set", dest="settings", action="append", default=[],
                   help="dispatch.* or dispatch.pricing.* KEY=VALUE")
    c = sub.add_parser("compare")
    c.add_argument("a", type=Path)
    c.add_argument("b", type=Path)
    args = ap.parse_args()
    if args.cmd == "record":
        record(args.case, args.sfl, args.minutes, args.settings, args.out, args.dispatcher)
    elif args.cmd == "from-store":
        from_store(args.db, args.out)
    elif args.cmd == "replay":
        replay(args.recording, args.out, args.profile, args.settings, args.dispatcher)
    else:
        compare(args.a, args.b)


if __name__ == "__main__":
    main()
