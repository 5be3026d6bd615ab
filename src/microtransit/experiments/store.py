"""A resumable results store: one directory per finished run, written atomically.

Layout of a sweep directory::

    DIR/
      sweep.json          the last grid run here (scenario dicts and their keys)
      runs/<key>/         a finished run: summary.json, config.toml (+ the run's tables)
      failed/<key>.json   a failed run: its scenario, the error and the traceback
      .tmp/               runs in flight (removed when a sweep starts)
      .lock               held (flock) by the sweep using the directory

``<key>`` is a readable prefix plus a stable hash of the scenario dict (sha256 of its
canonical JSON): the same scenario always maps to the same directory. A run is written
into ``.tmp/`` and renamed to ``runs/<key>`` only when complete, so a killed sweep loses
at most its runs in flight and never leaves a half-written run in ``runs/``.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import logging
import math
import os
import re
import shutil
import socket
import time
import tomllib
import traceback
import uuid
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from microtransit.base.outputs import (
    check_output_dir,
    matches_marker,
    read_marker,
    sign,
    update_marker,
    verifies,
    write_marker,
)
from microtransit.config import Scenario
from microtransit.errors import InputError, MicrotransitError
from microtransit.experiments.results import LeftOut, run_problem, warn_left_out

log = logging.getLogger("microtransit")

#: A run function: simulate ``scenario``, optionally writing tables into ``out_dir`` (a
#: directory that does not exist yet; the function may create and fill it), and return
#: the summary dict (docs/design.md §14, summary.json).
RunFunction = Callable[[Scenario, Path], Mapping[str, Any]]

SUMMARY = "summary.json"
CONFIG = "config.toml"
TIMING_KEYS = frozenset({"wall_s"})


def scenario_hash(scenario: Scenario | Mapping[str, Any]) -> str:
    """Stable hash of a scenario: sha256 of its canonical JSON dict, 16 hex digits."""
    d = scenario.to_dict() if isinstance(scenario, Scenario) else dict(scenario)
    text = json.dumps(d, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def run_key(scenario: Scenario) -> str:
    """Directory name of a run: ``<zone>-f<fleet>-<sfl>-r<ridership>-s<seed>-<hash>``."""
    zone = re.sub(r"[^A-Za-z0-9_-]+", "_", scenario.zone)
    prefix = f"{zone}-f{scenario.fleet}-{scenario.sfl}-r{scenario.ridership}-s{scenario.seed}"
    return f"{prefix}-{scenario_hash(scenario)}"


@dataclass(frozen=True)
class Task:
    """One run to do: picklable, so it can travel to a worker process or a Dask worker.

    ``lease`` is the token the sweep that made the task wrote into the directory's
    ``.lock`` (``host pid uuid``); a worker writes nothing unless the lock still holds it
    and, on the sweep's host, that process still runs (see :func:`lease_held`).
    """

    key: str
    scenario: dict[str, Any]
    root: str
    run_fn: RunFunction
    lease: str = ""


def lease_held(root: Path, lease: str) -> bool:
    """Whether the sweep that issued ``lease`` still holds ``root``'s lock."""
    if not lease:
        return True  # a task run outside a sweep (tests, tools): nothing to check
    try:
        current = (root / ".lock").read_text(encoding="utf-8").strip()
    except OSError:
        return False
    if current != lease:
        return False
    host, pid, _ = [*lease.split(), "", "", ""][:3]
    if host == socket.gethostname() and pid.isdigit():
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
    return True


class LeaseLostError(MicrotransitError):
    """The sweep that issued a task is gone or another one took its directory."""


@dataclass(frozen=True)
class Outcome:
    """What a worker reports back for one task."""

    key: str
    ok: bool
    wall_s: float
    error: str | None = None
    skipped: bool = False


def execute(task: Task) -> Outcome:
    """Run one task in the calling process and commit its result to the store.

    Never raises for a failing run function: the failure is recorded in
    ``failed/<key>.json`` and reported in the outcome.
    """
    root = Path(task.root)
    final = root / "runs" / task.key
    if (final / SUMMARY).is_file():
        return Outcome(task.key, ok=True, wall_s=0.0, skipped=True)
    tmp = _make_run_tmp(root, task.key)
    out_dir = tmp / "run"
    t0 = time.perf_counter()
    scenario = Scenario.from_dict(task.scenario)
    try:
        if not lease_held(root, task.lease):
            raise LeaseLostError(f"{root}: the sweep that started this run is gone")
        summary = dict(task.run_fn(scenario, out_dir))
        out_dir.mkdir(parents=True, exist_ok=True)
        if not (out_dir / SUMMARY).is_file():
            _write_json(out_dir / SUMMARY, summary)
        if not (out_dir / CONFIG).is_file():
            (out_dir / CONFIG).write_text(scenario.to_toml())
        _fsync_dir(out_dir)
        if not lease_held(root, task.lease):  # the sweep died while this run was simulated
            raise LeaseLostError(f"{root}: the sweep that started this run is gone")
        final.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(out_dir, final)  # atomic: the run appears complete or not at all
        except OSError:
            if not (final / SUMMARY).is_file():
                raise
            log.info("run %s was finished by another worker", task.key)
        _remove_failure_record(root, task.key)
        return Outcome(task.key, ok=True, wall_s=time.perf_counter() - t0)
    except LeaseLostError as exc:
        return Outcome(task.key, ok=False, wall_s=time.perf_counter() - t0, error=str(exc))
    except Exception as exc:
        wall = time.perf_counter() - t0
        message = f"{type(exc).__name__}: {exc}"
        if not lease_held(root, task.lease):
            return Outcome(task.key, ok=False, wall_s=wall, error=message)
        record_failure(root, task.key, task.scenario, message, traceback.format_exc(), wall)
        log.warning("run %s failed: %s", task.key, message)
        return Outcome(task.key, ok=False, wall_s=wall, error=message)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _make_run_tmp(root: Path, key: str) -> Path:
    """``.tmp/<key>.<pid>.<hex>.<mac>/``: its name carries its own signature, so a run
    killed at any moment (even between making the directory and writing into it) leaves
    an entry the next sweep can prove it made, and nothing else is ever removed there."""
    base = f"{key}.{os.getpid()}.{uuid.uuid4().hex[:8]}"
    mac = sign({"run": base})
    tmp = root / ".tmp" / (f"{base}.{mac}" if mac else base)
    tmp.mkdir(parents=True)
    return tmp


def _is_own_tmp(p: Path) -> bool:
    """Whether ``.tmp/`` entry ``p`` is a run in flight the tool made (its signed name)."""
    base, _, mac = p.name.rpartition(".")
    return bool(base) and verifies({"run": base, "mac": mac})


def record_failure(
    root: Path, key: str, scenario: Mapping[str, Any], error: str, tb: str, wall_s: float
) -> None:
    """Write ``failed/<key>.json`` atomically, signed so a later success may remove it."""
    (root / "failed").mkdir(parents=True, exist_ok=True)
    record: dict[str, Any] = _jsonable({"key": key, "scenario": dict(scenario), "error": error,
                                        "traceback": tb, "wall_s": wall_s})
    record["mac"] = sign(record)
    _write_json(root / "failed" / f"{key}.json", record)


def _remove_failure_record(root: Path, key: str) -> None:
    """Drop ``failed/<key>.json`` after a success, only if it is the tool's record."""
    path = root / "failed" / f"{key}.json"
    try:
        record = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if isinstance(record, dict) and record.get("key") == key and verifies(record):
        with contextlib.suppress(FileNotFoundError):
            path.unlink()


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "w") as fh:
            json.dump(_jsonable(obj), fh, indent=1, sort_keys=True)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:  # a full disk: no half-written temporary file left behind
        tmp.unlink(missing_ok=True)
        raise


def _jsonable(obj: Any) -> Any:
    """Plain JSON types (numpy scalars and arrays become numbers and lists; NaN -> null)."""
    if isinstance(obj, Mapping):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _jsonable(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _fsync_dir(path: Path) -> None:
    for p in path.iterdir():
        if p.is_file():
            with open(p, "rb") as fh:
                os.fsync(fh.fileno())


class ResultStore:
    """A sweep directory (layout in the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    # --- paths -----------------------------------------------------------------------------
    @property
    def runs_dir(self) -> Path:
        """``DIR/runs``: one directory per finished run."""
        return self.root / "runs"

    @property
    def failed_dir(self) -> Path:
        """``DIR/failed``: one JSON record per failed run."""
        return self.root / "failed"

    def run_dir(self, scenario: Scenario) -> Path:
        """Where ``scenario``'s finished run lives (``runs/<key>``, :func:`run_key`)."""
        return self.runs_dir / run_key(scenario)

    # --- state -----------------------------------------------------------------------------
    def is_done(self, scenario: Scenario) -> bool:
        """Whether ``scenario`` has a finished run (its ``summary.json`` exists)."""
        return (self.run_dir(scenario) / SUMMARY).is_file()

    def finished_keys(self) -> list[str]:
        """The keys of the finished runs, sorted."""
        if not self.runs_dir.is_dir():
            return []
        return sorted(p.name for p in self.runs_dir.iterdir() if (p / SUMMARY).is_file())

    def failures(self) -> list[dict[str, Any]]:
        """The failed-run records (``failed/*.json``), sorted by key."""
        if not self.failed_dir.is_dir():
            return []
        out = []
        for p in sorted(self.failed_dir.glob("*.json")):
            try:
                with open(p, encoding="utf-8") as fh:
                    record = json.load(fh)
            except (ValueError, OSError) as exc:  # a damaged record does not hide the rest
                log.warning("failure record %s unreadable (%s); skipped", p, exc)
                continue
            if isinstance(record, dict):
                out.append(record)
        return out

    def summary(self, key: str) -> dict[str, Any]:
        """The ``summary.json`` of run ``key``; a damaged one is an
        :class:`~microtransit.errors.InputError` naming the file."""
        path = self.runs_dir / key / SUMMARY
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (ValueError, OSError) as exc:  # truncated, garbage, unreadable
            raise InputError(f"not a run summary: {str(exc).splitlines()[0]}",
                             file=path) from None
        if not isinstance(data, dict):
            raise InputError("not a run summary (not a JSON object)", file=path)
        return data

    def summaries(self) -> Iterator[tuple[str, dict[str, Any]]]:
        """``(key, summary)`` of every finished run, by key."""
        for key in self.finished_keys():
            yield key, self.summary(key)

    def run_scenario(self, key: str, summary: Mapping[str, Any]) -> dict[str, Any]:
        """The scenario table of finished run ``key``: its summary's ``scenario``, else its
        ``config.toml``. InputError (naming the file) if there is none, or if it is not the
        scenario whose hash the run's key ends with (edited after the run)."""
        data = summary.get("scenario")
        file = self.runs_dir / key / (SUMMARY if data is not None else CONFIG)
        if data is None:
            try:
                with open(file, "rb") as fh:
                    data = tomllib.load(fh)
            except (OSError, ValueError) as exc:  # missing, not UTF-8, not TOML
                raise InputError(f"no scenario ({type(exc).__name__})", file=file) from None
            return data
        if not isinstance(data, dict):
            raise InputError("its scenario is not a table", file=file)
        Scenario.from_dict(data, file=file)  # a bad value named first, then an edit
        try:
            same = scenario_hash(data) == key.rsplit("-", 1)[-1]
        except (TypeError, ValueError):  # NaN or a non-JSON value in it
            same = False
        if not same:
            raise InputError("its scenario is not the one the run's directory name was made "
                             "from (edited after the run)", file=file)
        return data

    def load_summaries(self) -> pd.DataFrame:
        """The runs taken as results, as :meth:`load_results` gives them (the runs left out
        get a warning each)."""
        return self.load_results()[0]

    def load_results(self, *, warn: bool = True) -> tuple[pd.DataFrame, list[LeftOut]]:
        """One row per finished run taken as a result: scenario fields flattened (``zone``,
        ``fleet``, ``sfl``, ``ridership``, ``seed``, ``rebalance_mode``, ...) beside the
        summary metrics; and the finished runs left out, with why.

        Every finished run is checked by :func:`~microtransit.experiments.results.run_problem`
        (its summary against the schema, its tables readable); one that fails is left out
        with a warning naming it (unless not ``warn``: then the caller says it, with
        :func:`~microtransit.experiments.results.warn_left_out`), and never enters a
        table or figure.

        Raises
        ------
        InputError
            If the directory holds no finished run, or none that can be used.
        """
        rows: list[dict[str, Any]] = []
        left_out: list[LeftOut] = []
        for key in self.finished_keys():
            run_dir = self.runs_dir / key
            try:
                s = self.summary(key)
            except InputError as exc:  # truncated, garbage, unreadable
                left_out.append(LeftOut(key, f"summary.json {exc.reason}"))
                continue
            try:
                scenario = self.run_scenario(key, s)
            except InputError as exc:
                where = Path(exc.file or key).name + (f", field '{exc.field}'" if exc.field
                                                      else "")
                left_out.append(LeftOut(key, f"{where}: {exc.reason}"))
                continue
            problem = run_problem(run_dir, s, scenario)
            if problem is not None:
                left_out.append(LeftOut(key, problem))
                continue
            row: dict[str, Any] = {"key": key, "scenario": scenario}
            for k, v in scenario.items():
                if isinstance(v, dict):
                    row.update({f"{k}_{kk}": vv for kk, vv in v.items()})
                else:
                    row[k] = v
            row.update({k: v for k, v in s.items() if k != "scenario"})
            rows.append(row)
        if not rows and left_out:
            first = left_out[0]
            raise InputError(f"no run can be used: all {len(left_out)} finished runs are left "
                             f"out ({first.key}: {first.reason})", file=self.runs_dir)
        if not rows:
            raise InputError("no finished run in this sweep directory", file=self.runs_dir)
        if warn:
            warn_left_out(left_out)
        return pd.DataFrame(rows), left_out

    # --- the sweep's own files -------------------------------------------------------------
    def write_grid(self, scenarios: Sequence[Scenario]) -> None:
        """Write ``sweep.json``: the grid's scenarios with their keys (atomically), and
        record it in the marker. A ``sweep.json`` the marker does not record as the tool's
        (someone else's, or edited) is refused, not overwritten."""
        self.root.mkdir(parents=True, exist_ok=True)
        path = self.root / "sweep.json"
        marker = read_marker(self.root)
        if (path.exists() or path.is_symlink()) and (
                marker is None or not matches_marker(self.root, "sweep.json", marker)):
            raise InputError("was not written by microtransit or changed since; not "
                             "overwritten (move it away, or give a new --out)", file=path)
        _write_json(
            path, {"runs": [{"key": run_key(s), "scenario": s.to_dict()} for s in scenarios]},
        )
        update_marker(self.root, "sweep", ["sweep.json"])

    def read_grid(self) -> list[Scenario]:
        """The last grid written by :meth:`write_grid` (empty if none)."""
        path = self.root / "sweep.json"
        if not path.is_file():
            return []
        try:
            with open(path, encoding="utf-8") as fh:
                data = json.load(fh)
            runs = data["runs"]
            return [Scenario.from_dict(r["scenario"], file=path) for r in runs]
        except InputError:
            raise
        except (ValueError, OSError, KeyError, TypeError) as exc:
            raise InputError(f"not a sweep grid: {type(exc).__name__} "
                             f"{str(exc).splitlines()[0] if str(exc) else ''}".strip(),
                             file=path) from None

    def clean_tmp(self) -> int:
        """Remove runs left in flight by a killed sweep; return how many.

        Called under the sweep's lock, so no run of this directory is in flight. Only
        entries the tool provably made (a signed tag naming the entry) are removed; anything
        else in ``.tmp/`` is left alone, with a warning.
        """
        tmp = self.root / ".tmp"
        if tmp.is_symlink() or not tmp.is_dir():
            return 0
        n = 0
        for p in sorted(tmp.iterdir()):
            if p.is_dir() and not p.is_symlink() and _is_own_tmp(p):
                shutil.rmtree(p)
                n += 1
            else:
                log.warning("%s was not made by microtransit; left alone", p)
        return n

    def remove_if_unused(self) -> None:
        """Remove a sweep directory this process just made and that holds no run: only its
        own entries (marker, lock, empty ``runs/``, ``failed/``, ``.tmp/``, the recorded
        ``sweep.json``) are removed; anything else keeps the directory."""
        marker = read_marker(self.root)
        if marker is None or marker["kind"] != "sweep":
            return
        if (self.root / "sweep.json").is_file() and matches_marker(self.root, "sweep.json",
                                                                     marker):
            (self.root / "sweep.json").unlink()
        for name in ("runs", "failed", ".tmp"):
            with contextlib.suppress(OSError):
                (self.root / name).rmdir()  # only when empty
        for name in (".lock", ".microtransit"):
            with contextlib.suppress(FileNotFoundError):
                (self.root / name).unlink()
        with contextlib.suppress(OSError):
            self.root.rmdir()

    @contextlib.contextmanager
    def lock(self) -> Iterator[str]:
        """Hold the directory's lock for one sweep; released even on SIGKILL (flock).

        Yields the lease token written into ``.lock`` (``host pid uuid``), which the
        sweep's tasks carry (:func:`lease_held`).

        Raises
        ------
        MicrotransitError
            If another sweep holds it.
        """
        check_output_dir(self.root, "sweep")  # new, empty, or a sweep the tool proves it wrote
        self.root.mkdir(parents=True, exist_ok=True)
        if read_marker(self.root) is None:  # new or empty (just checked)
            write_marker(self.root, "sweep", files=())
        with open(self.root / ".lock", "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise MicrotransitError(
                    f"{self.root}: another sweep is using this directory"
                ) from None
            lease = f"{socket.gethostname()} {os.getpid()} {uuid.uuid4().hex}"
            try:
                fh.seek(0)
                fh.truncate()
                fh.write(lease + "\n")
                fh.flush()
                yield lease
            finally:
                with contextlib.suppress(OSError):
                    fh.seek(0)
                    fh.truncate()  # the lease ends with the sweep
                    fh.flush()
                fcntl.flock(fh, fcntl.LOCK_UN)


def comparable(summary: Mapping[str, Any]) -> dict[str, Any]:
    """A summary without its timing fields (``wall_s``, dispatch times): equal for equal runs."""
    return {
        k: v
        for k, v in summary.items()
        if k not in TIMING_KEYS and not k.startswith("dispatch_s_")
    }
