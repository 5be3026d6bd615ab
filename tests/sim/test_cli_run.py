"""``microtransit run`` from the command line: the README's main job, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib

import pandas as pd
import pytest

from microtransit.zone import load_zone

CLI = [sys.executable, "-m", "microtransit.cli"]


def test_run_belvedere_base_day(tmp_path, data_dir):
    out = tmp_path / "run"
    proc = subprocess.run([*CLI, "run", "--zone", "belvedere", "--fleet", "4", "--sfl", "I",
                           "--out", str(out), "--data", str(data_dir), "--quiet"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["requests"] == 39
    assert summary["users"] == 43
    assert summary["audit"] == "passed"
    assert len(summary["km_per_vehicle"]) == 4


@pytest.mark.parametrize(("args", "message"), [
    (["--zone", "nowhere"], "unknown zone"),
    (["--sfl", "V"], "field '--sfl': expected one of"),
    (["--rebalance", "sometimes"], "--rebalance"),
    (["--requests", "day.csv", "--ridership", "3"], "--ridership cannot be given with it"),
    (["--requests", "day.csv", "--day", "2022-08-31"], "--day cannot be given with it"),
    (["--preset", "best"], "--preset"),
    (["--ride-weight", "-1"], "field '--ride-weight': expected a finite number from 0"),
])
def test_bad_options_exit_2_with_one_line(tmp_path, args, message):
    out = tmp_path / "run"
    proc = subprocess.run([*CLI, "run", *args, "--out", str(out), "--quiet"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert message in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()


def test_run_start_index_puts_vehicle_v_at_stop_v_stops_over_fleet(tmp_path, data_dir):
    # --start index: vehicle v starts at stop floor(v * stops / fleet) (FleetPy's even start)
    zone = load_zone("belvedere", data_dir=data_dir)
    n = len(zone.stop_id)
    cfg = tmp_path / "in.toml"
    cfg.write_text("fleet = 3\nsfl = \"II\"\nservice_start_s = 25200\nservice_end_s = 27000\n")
    day = tmp_path / "day.csv"  # one request: a short day
    day.write_text("request_id,user_id,passengers,pickup_stop,dropoff_stop,t_request\n"
                   f"q1,u1,1,{zone.stop_id[1]},{zone.stop_id[2]},25300\n")
    out = tmp_path / "run"
    proc = subprocess.run([*CLI, "run", "--config", str(cfg), "--requests", str(day),
                           "--start", "index", "--out", str(out), "--data", str(data_dir),
                           "--quiet"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    config = tomllib.loads((out / "config.toml").read_text())
    assert config["engine"]["fleet_start"] == "index"
    legs = pd.read_parquet(out / "legs.parquet")
    first = legs.groupby("vehicle_id").first()
    assert sorted(first.index) == [0, 1, 2]  # each leaves its start for an idle stop or work
    for vid, row in first.iterrows():
        assert row.from_stop == zone.stop_id[vid * n // 3]
    assert json.loads((out / "summary.json").read_text())["audit"] == "passed"
