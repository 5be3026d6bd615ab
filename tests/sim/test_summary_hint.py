"""The run summary prints the ride-to-direct ratio and hints at --preset service when high."""

from __future__ import annotations

import io
import re
from typing import Any

import pytest
from rich.console import Console

from microtransit.commands.run import print_summary
from microtransit.config import DispatchParams, Scenario


def summary(travel_s: float, direct_s: float) -> dict[str, Any]:
    return {"requests": 39, "users": 43, "wait_mean_s": 300.0, "wait_p95_s": 600.0,
            "travel_mean_s": travel_s, "direct_mean_s": direct_s, "km_total": 10.0,
            "empty_km": 4.0, "km_per_vehicle": [5.0, 5.0], "ridesharing_rate": 0.1,
            "dispatch_s_mean": 0.01, "dispatch_s_p95": 0.02, "dispatch_s_max": 0.03,
            "fallbacks": 0, "day_end_s": 68400.0, "wall_s": 1.0}


def printed(s: dict[str, Any], scenario: Scenario | None) -> str:
    buf = io.StringIO()
    print_summary(Console(file=buf, width=200), s, scenario)
    return buf.getvalue()


@pytest.mark.parametrize(("travel", "direct", "ratio", "hint"), [
    (780.0, 200.0, "3.90x", True),   # the paper preset's rides on a real zone
    (400.0, 200.0, "2.00x", True),
    (390.0, 200.0, "1.95x", False),
])
def test_ratio_and_hint(travel: float, direct: float, ratio: str, hint: bool) -> None:
    out = printed(summary(travel, direct), Scenario())
    assert re.search(rf"ride / direct time \(means\)\s*│ {re.escape(ratio)}", out)
    assert ("--preset service" in out) is hint
    if hint:
        assert f"rides take {travel / direct:.1f}x their direct time" in out


def test_no_hint_when_the_cost_already_weighs_rides() -> None:
    service = Scenario(dispatch=DispatchParams.from_preset("service"))
    assert "--preset service" not in printed(summary(780.0, 200.0), service)
    assert "hint" not in printed(summary(780.0, 200.0), None)
    assert re.search(r"ride / direct time \(means\)\s*│ - ",
                     printed(summary(0.0, float("nan")), None))
