"""``microtransit run`` from the command line: the README's main job, and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

CLI = [sys.executable, "-m", "microtransit.cli"]


@pytest.mark.data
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
