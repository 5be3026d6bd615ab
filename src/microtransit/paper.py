"""The paper's published numbers, in one place (docs/design.md §9-§11).

Everything here is transcribed from *The Impact of Shared Autonomous Vehicles in
Microtransit Systems: A Case Study in Atlanta*; each constant cites its section or table
(tables numbered as in docs/design.md: 4-5 empty km, 6-9 cost per user). The report
(:mod:`microtransit.report`), the paper grid (:mod:`microtransit.experiments.grids`), the
driver response times (:mod:`microtransit.demand.response`) and the tests read them from
here; nothing else restates them. Where a constant is our reading of a sentence rather
than a number the paper prints, its comment says so.

This module imports nothing from the package, so any module may import it.
"""

from __future__ import annotations

# --- scenarios (Section 4.2 "Experimental Scenarios", table "Summary of Scenario Makeups") --

#: The two case-study zones, in the order the paper reports them.
ZONES: tuple[str, ...] = ("belvedere", "west-atlanta")
#: Fleet sizes per zone: the pilot's fleet (4 and 6, Section 4.1) minus and plus one.
PAPER_FLEETS: dict[str, tuple[int, ...]] = {
    "belvedere": (3, 4, 5),
    "west-atlanta": (5, 6, 7),
}
#: Ridership levels: the base day (1x), 2x and 3x (Section 4.2 "Ridership Sampling").
RIDERSHIP_LEVELS: tuple[int, ...] = (1, 2, 3)

# --- demand (Section 4.3 "Experimental Setup") ----------------------------------------------

#: Users per ridership level (a trip request carries 1-4 users).
PAPER_USERS: dict[str, dict[int, int]] = {
    "belvedere": {1: 43, 2: 82, 3: 122},
    "west-atlanta": {1: 89, 2: 182, 3: 270},
}
#: Completed trips per ridership level (the ``|N|`` headers of tables 4-9).
PAPER_TRIPS: dict[str, dict[int, int]] = {
    "belvedere": {1: 39, 2: 78, 3: 117},
    "west-atlanta": {1: 82, 2: 164, 3: 246},
}

# --- model parameters (table "Relevant Experimental Parameters", Section 4.3) -------------

#: Epoch length ``l`` (s), after Riley et al. (2019).
EPOCH_S = 30.0
#: Penalty scale ``delta`` of the unserved penalty ``g_n`` (s).
DELTA_S = 420.0
#: Shuttle capacity ``Q_shuttle`` (persons).
CAPACITY = 6
#: MPC demand window ``L`` (s).
REBALANCE_WINDOW_S = 3600.0
#: Service hours of the pilot zones (s after midnight), 06:00-19:00.
SERVICE_HOURS: tuple[float, float] = (6 * 3600.0, 19 * 3600.0)

# --- driver response times (Section 4.2 "Pilot Driver Behavior Sampling"; Section 4.3) -----

#: Observed response times of idle drivers in August 2022.
RESPONSE_COUNT = 1619
RESPONSE_MEAN_S = 43.14
RESPONSE_MEDIAN_S = 18.0
#: The response time threshold ``Delta`` (table "Relevant Experimental Parameters").
RESPONSE_THRESHOLD_S = 300.0

# --- costs (Section 4.8 "Analysis of Operational Costs", tables 6-9) ------------------------

#: Hours of service a day (06:00-19:00, Section 4.3), the cost formula's multiplier.
DAILY_SERVICE_HOURS = 13
#: Hourly shuttle costs of tables 6-9, $/h: 20-50 in tables 6-7, 55-100 in tables 8-9.
HOURLY_COSTS: tuple[int, ...] = tuple(range(20, 101, 5))
#: Which paper table shows which zone: empty km, and cost per user (main text, appendix).
EMPTY_KM_TABLE: dict[str, int] = {"belvedere": 4, "west-atlanta": 5}
COST_TABLES: dict[str, tuple[int, int]] = {"belvedere": (6, 8), "west-atlanta": (7, 9)}

#: Tables 6-9 as printed: table -> hourly cost -> cells for ridership 1x, 2x, 3x, each
#: with the zone's three fleet sizes (:data:`PAPER_FLEETS`).
PAPER_COST_TABLES: dict[int, dict[int, tuple[float, ...]]] = {
    6: {
        20: (18.14, 24.19, 30.23, 9.51, 12.68, 15.85, 6.39, 8.52, 10.66),
        25: (22.67, 30.23, 37.79, 11.89, 15.85, 19.82, 7.99, 10.66, 13.32),
        30: (27.21, 36.28, 45.35, 14.27, 19.02, 23.78, 9.59, 12.79, 15.98),
        35: (31.74, 42.33, 52.91, 16.65, 22.20, 27.74, 11.19, 14.92, 18.65),
        40: (36.28, 48.37, 60.47, 19.02, 25.37, 31.71, 12.79, 17.05, 21.31),
        45: (40.81, 54.42, 68.02, 21.40, 28.54, 35.67, 14.39, 19.18, 23.98),
        50: (45.35, 60.47, 75.58, 23.78, 31.71, 39.63, 15.98, 21.31, 26.64),
    },
    7: {
        20: (14.61, 17.53, 20.45, 7.14, 8.57, 10.00, 4.81, 5.78, 6.74),
        25: (18.26, 21.91, 25.56, 8.93, 10.71, 12.50, 6.02, 7.22, 8.43),
        30: (21.91, 26.29, 30.67, 10.71, 12.86, 15.00, 7.22, 8.67, 10.11),
        35: (25.56, 30.67, 35.79, 12.50, 15.00, 17.50, 8.43, 10.11, 11.80),
        40: (29.21, 35.06, 40.90, 14.29, 17.14, 20.00, 9.63, 11.56, 13.48),
        45: (32.87, 39.44, 46.01, 16.07, 19.29, 22.50, 10.83, 13.00, 15.17),
        50: (36.52, 43.82, 51.12, 17.86, 21.43, 25.00, 12.04, 14.44, 16.85),
    },
    8: {
        55: (49.88, 66.51, 83.14, 26.16, 34.88, 43.60, 17.58, 23.44, 29.30),
        60: (54.42, 72.56, 90.70, 28.54, 38.05, 47.56, 19.18, 25.57, 31.97),
        65: (58.95, 78.60, 98.26, 30.91, 41.22, 51.52, 20.78, 27.70, 34.63),
        70: (63.49, 84.65, 105.81, 33.29, 44.39, 55.49, 22.38, 29.84, 37.30),
        75: (68.02, 90.70, 113.37, 35.67, 47.56, 59.45, 23.98, 31.97, 39.96),
        80: (72.56, 96.74, 120.93, 38.05, 50.73, 63.41, 25.57, 34.10, 42.62),
        85: (77.09, 102.79, 128.49, 40.43, 53.90, 67.38, 27.17, 36.23, 45.29),
        90: (81.63, 108.84, 136.05, 45.18, 60.24, 75.30, 28.77, 38.36, 47.95),
        95: (86.16, 114.88, 143.60, 47.56, 63.41, 79.27, 30.37, 40.49, 50.61),
        100: (90.70, 120.93, 151.16, 50.00, 66.67, 83.33, 31.97, 42.62, 53.28),
    },
    9: {
        55: (40.17, 48.20, 56.24, 19.64, 23.57, 27.50, 13.24, 15.89, 18.54),
        60: (43.82, 52.58, 61.35, 21.43, 25.71, 30.00, 14.44, 17.33, 20.22),
        65: (47.47, 56.97, 66.46, 23.21, 27.86, 32.50, 15.65, 18.78, 21.91),
        70: (51.12, 61.35, 71.57, 25.00, 30.00, 35.00, 16.85, 20.22, 23.59),
        75: (54.78, 65.73, 76.69, 26.79, 32.14, 37.50, 18.06, 21.67, 25.28),
        80: (58.43, 70.11, 81.80, 28.57, 34.29, 40.00, 19.26, 23.11, 26.96),
        85: (62.08, 74.49, 86.91, 30.36, 36.43, 42.50, 20.46, 24.56, 28.65),
        90: (65.73, 78.88, 92.02, 32.14, 38.57, 45.00, 21.67, 26.00, 30.33),
        95: (69.38, 83.26, 97.13, 33.93, 40.71, 47.50, 22.87, 27.44, 32.02),
        100: (73.03, 87.64, 102.25, 35.71, 42.86, 50.00, 24.07, 28.89, 33.70),
    },
}
#: Cells of tables 6-9 the paper got wrong, with their correct values, keyed
#: ``(table, hourly cost, ridership, fleet)`` (docs/experiments.md). Table 8, 2x (82
#: users): the $90 and $95 rows hold the $95 and $100 rows' values (shifted up one row),
#: and the $100 row divides by the 78 trips instead of the 82 users.
COST_TABLE_ERRATA: dict[tuple[int, int, int, int], float] = {
    (8, 90, 2, 3): 42.80, (8, 90, 2, 4): 57.07, (8, 90, 2, 5): 71.34,
    (8, 95, 2, 3): 45.18, (8, 95, 2, 4): 60.24, (8, 95, 2, 5): 75.30,
    (8, 100, 2, 3): 47.56, (8, 100, 2, 4): 63.41, (8, 100, 2, 5): 79.27,
}

# --- shuttle distances (Section 4.6 "Analysis of Shuttle Distances") ------------------------

#: Tables 4 and 5: total empty km, zone -> SFL -> ridership -> by fleet size.
PAPER_EMPTY_KM: dict[str, dict[str, dict[int, tuple[float, float, float]]]] = {
    "belvedere": {
        "I": {1: (98.4, 132.2, 161.8), 2: (200.1, 226.8, 257.4), 3: (304.5, 334.2, 366.1)},
        "II": {1: (104.1, 147.6, 163.5), 2: (207.4, 222.0, 292.3), 3: (310.5, 339.2, 387.6)},
        "III": {1: (88.6, 124.9, 147.1), 2: (182.5, 201.9, 213.4), 3: (299.1, 252.5, 264.5)},
        "IV": {1: (88.6, 105.5, 109.6), 2: (186.5, 192.6, 194.7), 3: (285.8, 296.5, 304.8)},
    },
    "west-atlanta": {
        "I": {1: (276.2, 285.3, 264.8), 2: (490.5, 569.7, 560.6), 3: (552.1, 629.0, 685.8)},
        "II": {1: (293.2, 273.8, 273.9), 2: (548.8, 589.6, 587.6), 3: (564.8, 660.2, 752.8)},
        "III": {1: (236.9, 211.1, 224.6), 2: (420.3, 415.6, 440.6), 3: (446.9, 486.0, 478.2)},
        "IV": {1: (272.0, 271.7, 281.0), 2: (405.4, 393.5, 442.5), 3: (435.7, 466.3, 471.8)},
    },
}
#: "Shuttles traveled no more than approximately 300 kilometers throughout the entire
#: simulation day", km per shuttle.
MAX_KM_PER_SHUTTLE = 300.0
#: Our reading of "all shuttles exhibit relatively similar travel distances" (the paper
#: prints no number): coefficient of variation of km per shuttle below this.
BALANCE_CV = 0.25

# --- waits (Section 4.5 "Analysis of Waiting and Travel Times") -----------------------------

#: Mean wait per trip of SFLs I and II at base ridership, a range in minutes.
MEAN_WAIT_RANGE_MIN: dict[str, tuple[float, float]] = {
    "belvedere": (7.0, 10.0),
    "west-atlanta": (6.0, 8.0),
}
#: 95th-percentile wait over all SFLs and fleet sizes, minutes, by ridership level.
WAIT_P95_MIN: dict[str, dict[int, float]] = {
    "belvedere": {1: 19.35, 3: 53.05},
    "west-atlanta": {1: 14.89, 3: 37.13},
}
