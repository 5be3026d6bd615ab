"""The plan chart shows every seed behind SFL I's points, beside the point, not under it."""

from __future__ import annotations

import matplotlib
import numpy as np

from microtransit.experiments.fleet_sizing import Target, plan_fleets
from microtransit.report.fleet_sizing import SEED_DX, plan_chart

from .test_plan import FakeRuns

matplotlib.use("Agg")


def test_each_seed_is_a_visible_ring_beside_its_point() -> None:
    plan = plan_fleets("belvedere", target=Target("wait_p95", 15.0, "every"), seeds=3,
                       run=FakeRuns(), start=4)
    ax = plan_chart(plan).axes[0]
    sfl1 = plan.sfls[0]
    rings = [ln for ln in ax.get_lines() if ln.get_marker() == "o" and ln.get_linestyle()
             == "None"]
    assert len(rings) == len(sfl1.evaluations)  # one group of rings per evaluated fleet
    line = next(ln for ln in ax.get_lines() if ln.get_label() == "SFL I")
    for ring, e, x in zip(rings, sfl1.evaluations, line.get_xdata(), strict=True):
        assert np.allclose(ring.get_xdata(), x + SEED_DX)  # beside the point
        assert np.allclose(ring.get_ydata(), np.array(e.values_s) / 60)  # every seed
        assert (ring.get_alpha() or 1.0) >= 0.8
        assert ring.get_markerfacecolor() in ("white", (1.0, 1.0, 1.0, 1.0))
    assert "SFL I: each seed" in [t.get_text() for t in ax.get_legend().get_texts()]
    # the y range holds every seed
    lo, hi = ax.get_ylim()
    seeds = np.concatenate([np.array(e.values_s) / 60 for e in sfl1.evaluations])
    assert lo <= seeds.min()
    assert seeds.max() <= hi
