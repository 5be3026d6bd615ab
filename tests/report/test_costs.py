from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import pytest

from microtransit.report.costs import (
    HOURLY_COSTS,
    PAPER_USERS,
    cost_per_user,
    cost_per_user_cents,
    cost_table,
)

TEX = Path(__file__).resolve().parents[3] / "shared" / "reference" / "irdc-paper.tex"

# The paper's tables 6-9 transcribed cell by cell (checked against the .tex below when it is
# present). Columns: ridership 1x, 2x, 3x, each with the zone's three fleet sizes.
PAPER: dict[int, dict[int, tuple[float, ...]]] = {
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
TABLE_ZONE = {6: "belvedere", 7: "west-atlanta", 8: "belvedere", 9: "west-atlanta"}
FLEETS = {"belvedere": (3, 4, 5), "west-atlanta": (5, 6, 7)}

# Cells the paper got wrong: table 8 (Belvedere, appendix), 2x ridership (82 users), every
# fleet size, hourly costs $90, $95 and $100. The $90 and $95 rows hold the values of the
# $95 and $100 rows (shifted up one row), and the $100 row divides by the 78 trips instead
# of the 82 users (100 x 13 x 3 / 78 = 50.00, 100 x 13 x 4 / 78 = 66.67,
# 100 x 13 x 5 / 78 = 83.33). Correct values: $90: 42.80, 57.07, 71.34;
# $95: 45.18, 60.24, 75.30; $100: 47.56, 63.41, 79.27.
PAPER_ERRORS: dict[tuple[int, int, int, int], float] = {
    (8, 90, 2, 3): 42.80, (8, 90, 2, 4): 57.07, (8, 90, 2, 5): 71.34,
    (8, 95, 2, 3): 45.18, (8, 95, 2, 4): 60.24, (8, 95, 2, 5): 75.30,
    (8, 100, 2, 3): 47.56, (8, 100, 2, 4): 63.41, (8, 100, 2, 5): 79.27,
}


def _cells():
    for table, rows in PAPER.items():
        zone = TABLE_ZONE[table]
        for hourly, values in rows.items():
            cols = [(r, f) for r in (1, 2, 3) for f in FLEETS[zone]]
            for (r, f), v in zip(cols, values, strict=True):
                yield table, zone, hourly, r, f, v


def test_every_paper_cell_is_reproduced_except_the_papers_own_errors() -> None:
    wrong = {}
    n = 0
    for table, zone, hourly, r, f, paper in _cells():
        ours = cost_per_user_cents(hourly, f, PAPER_USERS[zone][r])
        n += 1
        if ours != Decimal(f"{paper:.2f}"):
            wrong[(table, hourly, r, f)] = float(ours)
    assert n == (7 + 7 + 10 + 10) * 9
    assert wrong == PAPER_ERRORS


def test_cost_table_layout_matches_the_paper() -> None:
    t = cost_table(PAPER_USERS["west-atlanta"], FLEETS["west-atlanta"])
    assert list(t.index) == list(HOURLY_COSTS) == list(range(20, 101, 5))
    assert t.loc[35, (1, 5)] == 25.56
    assert t.loc[50, (3, 7)] == 16.85
    assert t.loc[100, (2, 6)] == 42.86


def test_cost_per_user_formula_and_exact_rounding() -> None:
    assert cost_per_user(35, 3, 43) == pytest.approx(35 * 13 * 3 / 43)
    # 1 x 13 x 1 / 8 = 1.625 exactly: half a cent rounds up, which float round() would not
    assert round(13 / 8, 2) == 1.62
    assert cost_per_user_cents(1, 1, 8) == Decimal("1.63")
    with pytest.raises(ValueError):
        cost_per_user(20, 3, 0)


@pytest.mark.skipif(not TEX.is_file(), reason="paper source not available")
def test_transcription_matches_the_paper_source() -> None:
    tex = TEX.read_text()
    labels = {6: "belvedere", 7: "westatlanta", 8: "belvedere-additional",
              9: "westatlanta-additional"}
    for table, suffix in labels.items():
        end = tex.index("\\label{tab:cost-per-rider-ridership-" + suffix + "}")
        body = tex[tex.rindex("\\begin{tabular}", 0, end):end]
        parsed = {}
        for line in body.split("\\\\"):
            nums = re.findall(r"(?<![\w.])\d+(?:\.\d+)?", line.split("\\midrule")[-1])
            if len(nums) == 10:
                parsed[int(nums[0])] = tuple(float(x) for x in nums[1:])
        assert parsed == PAPER[table]


def test_balance_is_judged_per_zone_and_fleet() -> None:
    import pandas as pd

    from microtransit.report.findings import MOSTLY, REPRODUCED, balance_finding

    def km(groups: list[tuple[str, int, list[float]]]) -> pd.DataFrame:
        return pd.DataFrame([{"zone": z, "fleet": f, "sfl": "I", "ridership": 1, "seed": 0,
                              "vehicle": v, "km": k}
                             for z, f, kms in groups for v, k in enumerate(kms)])

    # belvedere 3: CV of (100, 100, 100) = 0; belvedere 5: of (0, 200) = 1.0
    mixed = balance_finding(km([("belvedere", 3, [100.0] * 3), ("belvedere", 5, [0.0, 200.0]),
                                ("west-atlanta", 5, [40.0, 60.0])]))
    # the pooled median (0.2) would pass; per group one of three fails
    assert mixed.verdict == MOSTLY
    assert "belvedere 3: 0.00, 5: 1.00; west-atlanta 5: 0.20" in mixed.ours
    assert "2 of 3 groups below 0.25" in mixed.ours
    even = balance_finding(km([("belvedere", 3, [90.0, 110.0]), ("belvedere", 4, [100.0] * 4)]))
    assert even.verdict == REPRODUCED
