from __future__ import annotations

import re
from decimal import Decimal
from pathlib import Path

import pytest

from microtransit.metrics import cost_per_user, cost_per_user_cents
from microtransit.paper import (
    COST_TABLE_ERRATA,
    COST_TABLES,
    EMPTY_KM_TABLE,
    HOURLY_COSTS,
    PAPER_COST_TABLES,
    PAPER_EMPTY_KM,
    PAPER_FLEETS,
    PAPER_TRIPS,
    PAPER_USERS,
)
from microtransit.report.costs import cost_table

TEX = Path(__file__).resolve().parents[3] / "shared" / "reference" / "irdc-paper.tex"

# The paper's tables 6-9 are transcribed cell by cell in microtransit.paper (checked against
# the .tex below when it is present), and so are the cells the paper got wrong
# (COST_TABLE_ERRATA: table 8, 2x ridership, $90-$100, with the correct values).
TABLE_ZONE = {t: zone for zone, tables in COST_TABLES.items() for t in tables}


def _cells():
    for table, rows in PAPER_COST_TABLES.items():
        zone = TABLE_ZONE[table]
        for hourly, values in rows.items():
            cols = [(r, f) for r in (1, 2, 3) for f in PAPER_FLEETS[zone]]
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
    assert wrong == COST_TABLE_ERRATA


def test_cost_table_layout_matches_the_paper() -> None:
    t = cost_table(PAPER_USERS["west-atlanta"], PAPER_FLEETS["west-atlanta"])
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
        assert parsed == PAPER_COST_TABLES[table]


@pytest.mark.skipif(not TEX.is_file(), reason="paper source not available")
def test_empty_km_and_counts_match_the_paper_source() -> None:
    tex = TEX.read_text()
    labels = {"belvedere": "belvedere", "west-atlanta": "westatlanta"}
    for zone, suffix in labels.items():
        assert EMPTY_KM_TABLE[zone] in (4, 5)
        end = tex.index("\\label{tab:empty-miles-" + suffix + "}")
        body = tex[tex.rindex("\\begin{tabular}", 0, end):end]
        # the header gives the trip counts |N| and fleet sizes |V|
        trips = [int(n) for n in re.findall(r"\|N\| = (\d+)", body)]
        assert trips == [PAPER_TRIPS[zone][r] for r in (1, 2, 3)]
        fleets = [int(v) for v in re.findall(r"\|V\| = (\d+)", body)]
        assert fleets == list(PAPER_FLEETS[zone]) * 3
        rows = {}
        for line in body.split("\\\\"):
            m = re.match(r"\s*\$(I{1,3}|IV)\$", line.split("\\midrule")[-1])
            if m:
                nums = [float(x) for x in re.findall(r"\d+\.\d", line)]
                rows[m.group(1)] = {r: tuple(nums[3 * (r - 1):3 * r]) for r in (1, 2, 3)}
        assert rows == PAPER_EMPTY_KM[zone]
    # trips and users per ridership level, as Section 4.3 prints them ("39 completed trips
    # (43 users)", ...): Belvedere 1x-3x, then West Atlanta 1x-3x
    printed = re.findall(r"(\d+) completed trips \((?:\\revision\{)?(\d+)\}? users\)", tex)
    assert [(int(n), int(u)) for n, u in printed] == [
        (PAPER_TRIPS[z][r], PAPER_USERS[z][r]) for z in ("belvedere", "west-atlanta")
        for r in (1, 2, 3)]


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
