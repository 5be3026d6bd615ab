"""summarize() on small hand-built trips / legs / epochs tables with hand-computed KPIs.

The tables have the columns (and dtypes) the event log writes (microtransit.sim.log), so
these are the frames run_day passes as ``summarize(trips, legs, epochs, fleet=...,
service_hours=...)``. numpy's default percentile interpolates linearly: for n sorted
values the 95th percentile sits at position 0.95 * (n - 1).
"""

from __future__ import annotations

import math

import pandas as pd
import pytest

from microtransit.metrics import summarize
from microtransit.paper import HOURLY_COSTS
from microtransit.sim.log import EPOCH_COLUMNS, LEG_COLUMNS, TRIP_COLUMNS


def trips_frame(rows):
    """rows: (passengers, t_request, t_pickup, t_dropoff, vehicle_id, direct_time_s)."""
    full = [(f"r{i}", f"u{i}", p, "A", "B", t_req, t_req, t_pu, t_do, vid, direct)
            for i, (p, t_req, t_pu, t_do, vid, direct) in enumerate(rows)]
    df = pd.DataFrame(full, columns=TRIP_COLUMNS[:11])
    # the operating-rule columns (docs/operating-rules.md): every trip served, no rules
    nan = float("nan")
    for col, value in (("status", "served"), ("promised_pickup_by", nan), ("t_booked", nan),
                       ("t_cancel", nan), ("no_show", False), ("t_no_show", nan)):
        df[col] = value
    assert list(df.columns) == TRIP_COLUMNS
    return df.astype({"passengers": "int64", "t_request": "float64", "t_assigned": "float64",
                      "t_pickup": "float64", "t_dropoff": "float64", "vehicle_id": "int64",
                      "direct_time_s": "float64"})


def legs_frame(rows):
    """rows: (vehicle_id, distance_m, onboard_passengers, onboard_requests, kind)."""
    full = [(vid, 10.0 * i, 10.0 * i + 5, "A", "B", 0.0, 0.0, 0.0, 0.0, dist, pax, req, kind,
             "B") for i, (vid, dist, pax, req, kind) in enumerate(rows)]
    df = pd.DataFrame(full, columns=LEG_COLUMNS)
    return df.astype({"vehicle_id": "int64", "onboard_passengers": "int64",
                      "onboard_requests": "int64", "t_depart": "float64",
                      "t_arrive": "float64", "distance_m": "float64"})


def epochs_frame(rows):
    """rows: (status, solve_s, penalty_capped)."""
    full = [(i, 30.0 * i, 0, 0, 0, 0, solve, 0.0, status,
             "SolverError: x" if status == "fallback" else None, capped, 0, 0, 0)
            for i, (status, solve, capped) in enumerate(rows)]
    df = pd.DataFrame(full, columns=EPOCH_COLUMNS)
    return df.astype({"epoch": "int64", "pending": "int64", "columns": "int64",
                      "lp_iterations": "int64", "cg_iterations": "int64",
                      "penalty_capped": "int64", "idle_moving": "int64",
                      "relocations": "int64", "reassigned": "int64", "objective": "float64",
                      "solve_s": "float64"})


# ----- a small day: 4 requests, 3 vehicles (vehicle 2 never moves), 6 epochs --------------

TRIPS = trips_frame([
    # pax, t_request, t_pickup, t_dropoff, vehicle, direct  ->  wait, travel
    (1, 0.0, 60.0, 360.0, 0, 240.0),      # 60, 300
    (2, 100.0, 220.0, 520.0, 0, 200.0),   # 120, 300
    (1, 200.0, 380.0, 980.0, 1, 300.0),   # 180, 600
    (1, 300.0, 540.0, 840.0, 1, 150.0),   # 240, 300
])
LEGS = legs_frame([
    # vehicle, metres, onboard passengers, onboard requests, kind
    (0, 1000.0, 0, 0, "service"),    # empty
    (0, 2000.0, 1, 1, "service"),    # one request on board: neither empty nor shared
    (0, 1500.0, 3, 2, "service"),    # two requests: shared
    (0, 500.0, 0, 0, "relocate"),    # empty and relocation
    (1, 3000.0, 2, 1, "service"),    # 2 passengers but 1 request: not shared
    (1, 800.0, 0, 0, "relocate"),    # empty and relocation
    (1, 1700.0, 3, 3, "service"),    # three requests: shared
    (1, 0.0, 0, 0, "service"),       # a zero-length (cut) leg adds nothing
])
EPOCHS = epochs_frame([
    # status, solve_s, penalty_capped
    ("empty", 0.0, 0),
    ("optimal", 0.2, 0),
    ("fallback", 1.0, 0),
    ("time_limit", 0.4, 1),
    ("empty", 5.0, 0),       # an empty epoch's time is not dispatch time, however large
    ("fallback", 0.6, 2),
])


@pytest.fixture(scope="module")
def summary():
    return summarize(TRIPS, LEGS, EPOCHS, fleet=3)


def test_counts(summary):
    assert summary["requests"] == 4
    assert summary["users"] == 5  # 1 + 2 + 1 + 1 passengers


def test_waits(summary):
    # waits 60, 120, 180, 240
    assert summary["wait_mean_s"] == pytest.approx(150.0)  # 600 / 4
    # deviations -90, -30, 30, 90: (8100 + 900 + 900 + 8100) / (4 - 1) = 6000
    assert summary["wait_sd_s"] == pytest.approx(math.sqrt(6000.0))
    # position 0.95 * 3 = 2.85: 180 + 0.85 * (240 - 180) = 231
    assert summary["wait_p95_s"] == pytest.approx(231.0)
    assert summary["wait_max_s"] == 240.0


def test_travel_times(summary):
    # travel 300, 300, 600, 300
    assert summary["travel_mean_s"] == pytest.approx(375.0)  # 1500 / 4
    # deviations -75, -75, 225, -75: (3 * 5625 + 50625) / 3 = 22500 = 150^2
    assert summary["travel_sd_s"] == pytest.approx(150.0)
    # sorted 300, 300, 300, 600; position 2.85: 300 + 0.85 * 300 = 555
    assert summary["travel_p95_s"] == pytest.approx(555.0)
    assert summary["travel_max_s"] == 600.0
    # (240 + 200 + 300 + 150) / 4 = 890 / 4
    assert summary["direct_mean_s"] == pytest.approx(222.5)


def test_km(summary):
    # vehicle 0: 1 + 2 + 1.5 + 0.5 = 5.0; vehicle 1: 3 + 0.8 + 1.7 + 0 = 5.5;
    # vehicle 2 has no legs and is still listed, with 0
    assert summary["km_per_vehicle"] == pytest.approx([5.0, 5.5, 0.0])
    assert len(summary["km_per_vehicle"]) == 3
    assert summary["km_total"] == pytest.approx(10.5)  # 5.0 + 5.5 + 0
    # onboard_passengers == 0, relocation legs included: 1.0 + 0.5 + 0.8 (+ 0 cut leg)
    assert summary["empty_km"] == pytest.approx(2.3)
    # onboard_requests > 1: 1.5 (two requests) + 1.7 (three); the 3 km leg with two
    # passengers of one request is not shared
    assert summary["shared_km"] == pytest.approx(3.2)
    assert summary["ridesharing_rate"] == pytest.approx(3.2 / 10.5)
    # kind == "relocate": 0.5 + 0.8
    assert summary["relocation_km"] == pytest.approx(1.3)


def test_cost_per_user(summary):
    costs = summary["cost_per_user"]
    # one entry per hourly cost 20, 25, ..., 100 $/h
    assert list(costs) == [str(c) for c in range(20, 105, 5)]
    assert list(costs) == [str(c) for c in HOURLY_COSTS]
    # hourly cost * 13 h * 3 vehicles / 5 users
    assert costs["20"] == pytest.approx(156.0)   # 20 * 13 * 3 / 5
    assert costs["55"] == pytest.approx(429.0)   # 55 * 13 * 3 / 5
    assert costs["100"] == pytest.approx(780.0)  # 100 * 13 * 3 / 5


def test_cost_per_user_uses_service_hours():
    costs = summarize(TRIPS, LEGS, EPOCHS, fleet=3, service_hours=10.0)["cost_per_user"]
    assert costs["20"] == pytest.approx(120.0)   # 20 * 10 * 3 / 5
    assert costs["100"] == pytest.approx(600.0)  # 100 * 10 * 3 / 5


def test_epochs_and_dispatch_time(summary):
    assert summary["epochs"] == 6
    # non-empty epochs: optimal 0.2, fallback 1.0, time_limit 0.4, fallback 0.6
    assert summary["dispatch_epochs"] == 4
    assert summary["fallbacks"] == 2  # status "fallback"; "time_limit" is not one
    assert summary["penalty_capped_epochs"] == 2  # penalty_capped 1 and 2 (> 0)
    # (0.2 + 1.0 + 0.4 + 0.6) / 4 = 2.2 / 4; the empty epochs' 0.0 and 5.0 are left out
    assert summary["dispatch_s_mean"] == pytest.approx(0.55)
    # sorted 0.2, 0.4, 0.6, 1.0; position 2.85: 0.6 + 0.85 * 0.4 = 0.94
    assert summary["dispatch_s_p95"] == pytest.approx(0.94)
    assert summary["dispatch_s_max"] == pytest.approx(1.0)  # not 5.0 (empty epoch)


def test_day_end(summary):
    # the last drop-off (request r2), not the last request or the last leg
    assert summary["day_end_s"] == 980.0


def test_summary_keys(summary):
    # the fields this file checks are all there is (run_day adds its own afterwards)
    assert set(summary) == {
        "requests", "users", "requests_served", "served_rate", "requests_rejected",
        "rejected_rate", "requests_cancelled", "cancelled_rate", "requests_no_show",
        "no_show_rate", "promises_late", "wait_mean_s", "wait_sd_s", "wait_p95_s", "wait_max_s",
        "travel_mean_s", "travel_sd_s", "travel_p95_s", "travel_max_s", "direct_mean_s",
        "km_total", "km_per_vehicle", "empty_km", "shared_km", "ridesharing_rate",
        "relocation_km", "cost_per_user", "dispatch_s_mean", "dispatch_s_p95",
        "dispatch_s_max", "epochs", "dispatch_epochs", "fallbacks", "penalty_capped_epochs",
        "day_end_s",
    }


def test_inputs_are_not_modified():
    trips, legs, epochs = TRIPS.copy(), LEGS.copy(), EPOCHS.copy()
    summarize(trips, legs, epochs, fleet=3)
    pd.testing.assert_frame_equal(trips, TRIPS)
    pd.testing.assert_frame_equal(legs, LEGS)
    pd.testing.assert_frame_equal(epochs, EPOCHS)


# ----- edge cases -------------------------------------------------------------------------


def test_one_request_and_a_vehicle_that_never_moves():
    trips = trips_frame([(1, 50.0, 80.0, 280.0, 0, 180.0)])  # wait 30, travel 200
    legs = legs_frame([(0, 500.0, 0, 0, "service"), (0, 1000.0, 1, 1, "service")])
    epochs = epochs_frame([("empty", 0.0, 0), ("empty", 0.0, 0)])
    s = summarize(trips, legs, epochs, fleet=2)
    assert s["requests"] == 1
    assert s["users"] == 1
    # a single value: mean = p95 = max = the value, and the spread is 0 (not NaN)
    assert (s["wait_mean_s"], s["wait_sd_s"], s["wait_p95_s"], s["wait_max_s"]) == (
        30.0, 0.0, 30.0, 30.0)  # 80 - 50
    assert (s["travel_mean_s"], s["travel_sd_s"], s["travel_p95_s"], s["travel_max_s"]) == (
        200.0, 0.0, 200.0, 200.0)  # 280 - 80
    assert s["direct_mean_s"] == 180.0
    # vehicle 0: 0.5 + 1.0 km; vehicle 1 never moves
    assert s["km_per_vehicle"] == pytest.approx([1.5, 0.0])
    assert s["km_total"] == pytest.approx(1.5)
    assert s["empty_km"] == pytest.approx(0.5)
    assert s["shared_km"] == 0.0  # never more than one request on board
    assert s["ridesharing_rate"] == 0.0
    assert s["relocation_km"] == 0.0
    assert s["cost_per_user"]["20"] == pytest.approx(520.0)  # 20 * 13 * 2 / 1
    # only empty epochs: no dispatch time at all
    assert s["epochs"] == 2
    assert s["dispatch_epochs"] == 0
    assert (s["dispatch_s_mean"], s["dispatch_s_p95"], s["dispatch_s_max"]) == (0.0, 0.0, 0.0)
    assert s["fallbacks"] == 0
    assert s["penalty_capped_epochs"] == 0
    assert s["day_end_s"] == 280.0


def test_no_vehicle_moves():
    # one request, but no legs at all: every vehicle listed with 0 km, and the
    # ridesharing rate is 0 rather than 0 / 0
    trips = trips_frame([(2, 0.0, 0.0, 0.0, 0, 0.0)])
    s = summarize(trips, legs_frame([]), epochs_frame([("optimal", 0.3, 0)]), fleet=3)
    assert s["km_per_vehicle"] == [0.0, 0.0, 0.0]
    assert s["km_total"] == 0.0
    assert s["empty_km"] == 0.0
    assert s["shared_km"] == 0.0
    assert s["ridesharing_rate"] == 0.0
    assert s["users"] == 2
    assert s["cost_per_user"]["20"] == pytest.approx(390.0)  # 20 * 13 * 3 / 2
    assert s["dispatch_epochs"] == 1
    assert s["dispatch_s_mean"] == pytest.approx(0.3)


def test_no_requests():
    # no trips: no users, so no cost per user, and the trip statistics are NaN
    s = summarize(trips_frame([]), legs_frame([(0, 700.0, 0, 0, "relocate")]),
                  epochs_frame([("empty", 0.0, 0)]), fleet=1)
    assert s["requests"] == 0
    assert s["users"] == 0
    assert s["cost_per_user"] == {}
    assert math.isnan(s["wait_mean_s"])
    assert math.isnan(s["travel_p95_s"])
    assert math.isnan(s["day_end_s"])
    assert s["km_total"] == pytest.approx(0.7)
    assert s["empty_km"] == pytest.approx(0.7)
    assert s["relocation_km"] == pytest.approx(0.7)


def test_riders_kpis_are_over_served_trips():
    # r0 served (wait 60 s, ride 100 s), r1 rejected, r2 cancelled: waits and users count
    # only r0; the rates count every request
    trips = trips_frame([(1, 0.0, 60.0, 160.0, 0, 80.0), (2, 10.0, float("nan"), float("nan"),
                                                          -1, 80.0),
                         (1, 20.0, float("nan"), float("nan"), -1, 80.0)])
    trips["status"] = ["served", "rejected", "cancelled"]
    legs = legs_frame([(0, 1000.0, 1, 1, "service")])
    epochs = pd.DataFrame([], columns=EPOCH_COLUMNS)
    s = summarize(trips, legs, epochs, fleet=1)
    assert s["requests"] == 3
    assert s["users"] == 1
    assert s["wait_mean_s"] == 60.0
    assert s["travel_mean_s"] == 100.0
    assert s["requests_served"] == 1
    assert s["rejected_rate"] == pytest.approx(1 / 3)
    assert s["cancelled_rate"] == pytest.approx(1 / 3)
    assert s["no_show_rate"] == 0.0
    assert s["promises_late"] == 0
    trips["promised_pickup_by"] = [59.0, 100.0, 100.0]  # r0 picked up at 60 s: 1 s late
    assert summarize(trips, legs, epochs, fleet=1)["promises_late"] == 1
