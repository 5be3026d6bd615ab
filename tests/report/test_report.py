from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from microtransit.base.offline import linked_resources
from microtransit.errors import InputError
from microtransit.experiments import ResultStore
from microtransit.report import build_report, scenario_stats
from microtransit.report.findings import check_findings
from microtransit.report.tables import (
    add_variant,
    ci95,
    empty_km_table,
    km_per_vehicle,
    paper_empty_km_table,
    pooled_sd,
    sweep_cost_table,
)

FIGURES = [
    f"{name}_{zone}.png"
    for zone in ("belvedere", "west-atlanta")
    for name in ("wait_by_sfl", "travel_by_sfl", "wait_by_ridership", "km_per_shuttle",
                 "ridesharing")
    if name != "wait_by_ridership"
] + [f"wait_by_ridership_{z}_{s}.png" for z in ("belvedere", "west-atlanta") for s in ("I", "III")]


def test_report_builds_with_every_figure_table_and_map(fake_sweep: Path,
                                                       tmp_path: Path) -> None:
    rep = build_report(fake_sweep, out_dir=tmp_path / "rep")
    out = tmp_path / "rep"
    assert sorted(p.name for p in rep.figures) == sorted(FIGURES)
    for name in FIGURES:
        data = (out / "figures" / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        assert len(data) > 5000
    assert {p.name for p in rep.tables} == {
        "empty_km_belvedere.csv", "empty_km_west-atlanta.csv", "cost_per_user_belvedere.csv",
        "cost_per_user_west-atlanta.csv", "waits.csv"}
    page = rep.html.read_text()
    assert page.count("src='data:image/png;base64,") == len(FIGURES)
    # one self-contained file: the map's page sits in an iframe's srcdoc (tests/report/
    # test_offline.py loads it in a browser with the network off)
    assert linked_resources(page) == []
    assert page.count("<iframe") == page.count(" srcdoc=") == 1
    assert "The paper's findings beside ours" in page
    for f in rep.findings:
        assert f.topic in page
    assert rep.map is not None
    tracks = rep.map.read_text()
    assert linked_resources(tracks) == []
    assert 'id="mt-slider"' in tracks
    # the default mapped run: Belvedere, 4 shuttles, SFL III, base ridership
    assert "belvedere-f4-III-r1-s0-" in page
    waits = pd.read_csv(out / "tables" / "waits.csv")
    assert len(waits) == 72
    assert set(waits.loc[waits["sfl"] == "I", "n"]) == {3}
    assert set(waits.loc[waits["sfl"] != "I", "n"]) == {1}


def test_sfl_one_is_the_mean_over_seeds_with_a_ci(fake_sweep: Path) -> None:
    runs = ResultStore(fake_sweep).load_summaries()
    stats = scenario_stats(runs)
    sel = (runs["zone"] == "belvedere") & (runs["fleet"] == 3) & (runs["sfl"] == "I") & (
        runs["ridership"] == 2)
    vals = runs.loc[sel, "empty_km"].to_numpy()
    row = stats[(stats["zone"] == "belvedere") & (stats["fleet"] == 3)
                & (stats["sfl"] == "I") & (stats["ridership"] == 2)].iloc[0]
    assert row["n"] == 3
    assert row["empty_km"] == pytest.approx(vals.mean())
    # t(0.975, 2) = 4.302653
    assert row["empty_km_ci"] == pytest.approx(4.302653 * vals.std(ddof=1) / math.sqrt(3),
                                               rel=1e-6)
    table = empty_km_table(stats, "belvedere", with_ci=True)
    assert table.loc["I", (2, 3)] == f"{vals.mean():.1f} ± {row['empty_km_ci']:.1f}"
    assert "±" not in table.loc["II", (2, 3)]
    assert table.shape == paper_empty_km_table("belvedere").shape == (4, 9)


def test_cost_table_uses_the_sweeps_users(fake_sweep: Path) -> None:
    stats = scenario_stats(ResultStore(fake_sweep).load_summaries())
    t = sweep_cost_table(stats, "belvedere")
    assert t.loc[35, (1, 3)] == 31.74  # the stand-in has the paper's 43 users
    assert t.loc[50, (3, 5)] == 26.64


def test_ci_and_pooled_sd_by_hand() -> None:
    assert math.isnan(ci95([3.0]))
    assert ci95([1.0, 3.0]) == pytest.approx(12.706205 * math.sqrt(2) / math.sqrt(2), rel=1e-6)
    rng = np.random.default_rng(1)
    a, b = rng.normal(0, 1, 50), rng.normal(3, 2, 70)
    got = pooled_sd(np.array([50, 70]), np.array([a.mean(), b.mean()]),
                    np.array([a.std(ddof=1), b.std(ddof=1)]))
    assert got == pytest.approx(np.concatenate([a, b]).std(ddof=1))


def _stats(waits: dict[tuple[str, int, str, int], float]) -> pd.DataFrame:
    rows = [{"zone": z, "fleet": f, "sfl": s, "ridership": r, "n": 1, "wait_mean_s": w * 60,
             "wait_p95_s": 2 * w * 60, "travel_mean_s": 600.0, "km_total": 100.0 * f,
             "empty_km": 40.0, "ridesharing_rate": 0.1, "users": 43.0}
            for (z, f, s, r), w in waits.items()]
    return pd.DataFrame(rows)


def test_findings_directions_on_hand_made_numbers() -> None:
    waits = {("belvedere", f, s, 1): w - f for s, w in
             (("I", 20.0), ("II", 19.0), ("III", 18.0), ("IV", 17.0)) for f in (3, 4)}
    waits[("belvedere", 4, "IV", 1)] = 30.0  # breaks "waits fall with fleet" once, IV < III once
    found = {f.topic: f for f in check_findings(_stats(waits), pd.DataFrame(columns=["km"]))}
    assert found["SFL II waits below SFL I"].verdict == "reproduced"
    assert found["SFL II waits below SFL I"].ours == "holds in 2 of 2 zone x fleet cells"
    assert found["SFL IV waits below SFL III"].verdict == "not reproduced"  # 1 of 2
    # the failing series is named, as a reader finds it in the wait tables
    assert found["Waits fall with fleet size"].ours == (
        "holds in 3 of 4 zone x SFL x ridership series; not in belvedere SFL IV 1x")
    assert found["SFL IV waits below SFL III"].ours == (
        "holds in 1 of 2 zone x fleet cells; not in belvedere 4 shuttles")
    assert found["Waits fall with fleet size"].verdict == "mostly"
    assert found["Belvedere: mean wait, SFL I/II, base ridership"].ours == "15.0-17.0 min"
    assert found["Belvedere: mean wait, SFL I/II, base ridership"].verdict == "differs"
    assert found["West Atlanta: mean wait, SFL I/II, base ridership"].verdict == "not checked"
    assert found["No shuttle over about 300 km a day"].verdict == "not checked"


def test_variants_are_named_by_the_fields_that_vary(fake_sweep: Path) -> None:
    runs = ResultStore(fake_sweep).load_summaries()
    assert set(add_variant(runs)["variant"]) == {"default"}
    two = runs.head(2).copy()
    sc = dict(two["scenario"].iloc[0])
    two["scenario"] = [sc, {**sc, "rebalance": {**sc["rebalance"], "mode": "parked-aware"}}]
    assert list(add_variant(two)["variant"]) == ["rebalance.mode=paper",
                                                 "rebalance.mode=parked-aware"]


def test_km_per_vehicle_is_long(fake_sweep: Path) -> None:
    runs = ResultStore(fake_sweep).load_summaries()
    km = km_per_vehicle(runs)
    assert len(km) == int(runs["fleet"].sum())


def _tree(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): (p.read_bytes() if p.is_file() else b"")
            for p in sorted(root.rglob("*"))}


def test_report_errors(tmp_path: Path, fake_sweep: Path) -> None:
    with pytest.raises(InputError, match="not a sweep directory"):
        build_report(tmp_path)
    (tmp_path / "runs").mkdir()
    with pytest.raises(InputError, match="no finished run"):
        build_report(tmp_path)
    with pytest.raises(InputError, match="no such sweep directory"):
        build_report(tmp_path / "missing")
    assert not (tmp_path / "missing").exists()
    with pytest.raises(InputError, match="no such run"):
        build_report(fake_sweep, out_dir=tmp_path / "r", map_run="nope")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["runs"]  # nothing written


def test_report_writes_nothing_when_its_inputs_are_damaged(tmp_path: Path,
                                                          fake_sweep: Path) -> None:
    import shutil

    sweep = tmp_path / "sweep"
    shutil.copytree(fake_sweep, sweep)
    shutil.rmtree(sweep / "report", ignore_errors=True)
    (sweep / "sweep.json").write_text('{"runs": [')  # truncated
    before = _tree(sweep)
    with pytest.raises(InputError, match="not a sweep grid"):
        build_report(sweep)
    assert _tree(sweep) == before


def test_a_damaged_run_is_left_out_of_the_report(tmp_path: Path, fake_sweep: Path,
                                                 caplog: pytest.LogCaptureFixture) -> None:
    # a truncated summary.json no longer stops the report: that run is left out, named
    # (issue 16 item 12; tests/badinput/test_report.py has the tampered values)
    import shutil

    sweep = tmp_path / "sweep"
    shutil.copytree(fake_sweep, sweep)
    shutil.rmtree(sweep / "report", ignore_errors=True)
    key = sorted((sweep / "runs").iterdir())[0]
    text = (key / "summary.json").read_text()
    (key / "summary.json").write_text(text[: len(text) // 2])
    with caplog.at_level("WARNING", logger="microtransit"):
        rep = build_report(sweep, out_dir=tmp_path / "rep")
    assert any(key.name in r.getMessage() for r in caplog.records)
    page = rep.html.read_text()
    assert f"<code>{key.name}</code>: summary.json not a run summary" in page


def test_report_out_never_replaces_foreign_files(tmp_path: Path, fake_sweep: Path) -> None:
    out = tmp_path / "thesis"
    out.mkdir()
    (out / "ch1.tex").write_text("chapter one")
    with pytest.raises(InputError, match="did not write"):
        build_report(fake_sweep, out_dir=out)
    assert sorted(p.name for p in out.iterdir()) == ["ch1.tex"]
    # an earlier report is replaced; a file someone added to it stops that
    rep = tmp_path / "rep"
    build_report(fake_sweep, out_dir=rep)
    first = (rep / "report.html").stat().st_mtime_ns
    again = build_report(fake_sweep, out_dir=rep)
    assert again.html == rep / "report.html"
    assert (rep / "report.html").stat().st_mtime_ns >= first
    (rep / "notes.md").write_text("mine")
    with pytest.raises(InputError, match="did not write"):
        build_report(fake_sweep, out_dir=rep)
    assert (rep / "notes.md").read_text() == "mine"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep", "thesis"]


def test_findings_not_reproduced_carry_the_measured_reason() -> None:
    from microtransit.report.findings import Finding
    from microtransit.report.html import _why_html

    ok = Finding("SFL IV drives the fewest km", "p", "o", "reproduced", "direction")
    bad = Finding("SFL IV drives the fewest km", "p", "o", "not reproduced", "direction")
    assert _why_html([ok]) == ""
    page = _why_html([bad])
    assert "relocation km than SFL III" in page
    assert page.count("<li>") == 1
