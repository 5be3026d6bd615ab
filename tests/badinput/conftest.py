"""Harness of the bad-input suite: the real CLI entry point, called in-process.

``refuse(*args)`` runs ``microtransit.cli.main()`` with ``sys.argv`` patched (no subprocess:
one import for the whole suite), inside the test's own working directory, and asserts what
every bad input must give (docs/simulation.md "Outputs"; the rules in docs/design.md): exit
code 2, exactly one non-empty line on stderr, no traceback, and nothing written or deleted
in the working directory or the shared data directory. The zone cache is the one place a
case may write; it lives in a separate directory for the session.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import sys
import traceback
import warnings
from collections.abc import Callable, Iterator
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

from microtransit.base.paths import CACHE_ENV

Snapshot = dict[str, tuple[str, int, int, str]]


def snapshot(root: Path, *, contents: bool = True) -> Snapshot:
    """Every entry under ``root``: kind, size, mtime (ns) and (for files) a content hash."""
    out: Snapshot = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in (*dirnames, *filenames):
            p = Path(dirpath) / name
            st = p.lstat()
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = ("link", 0, st.st_mtime_ns, os.readlink(p))
            elif p.is_dir():
                out[rel] = ("dir", 0, st.st_mtime_ns, "")
            else:
                digest = hashlib.sha256(p.read_bytes()).hexdigest() if contents else ""
                out[rel] = ("file", st.st_size, st.st_mtime_ns, digest)
    return out


def invoke(args: tuple[str, ...] | list[str]) -> tuple[int, str, str]:
    """``microtransit ARGS`` in this process: (exit code, stderr, stdout).

    An exception escaping ``main()`` is what the console script would print as a traceback
    with exit code 1, so it is returned as such.
    """
    err, out = io.StringIO(), io.StringIO()
    saved_argv = sys.argv
    sys.argv = ["microtransit", *args]
    # click names the program after __main__; the console script's has no package
    main_module = sys.modules["__main__"]
    saved_package = getattr(main_module, "__package__", None)
    main_module.__package__ = None
    # main()'s logging.basicConfig is a no-op under pytest (the root logger has pytest's
    # handlers), so log records reach stderr through a handler of our own, as they would
    handler = logging.StreamHandler(err)
    handler.setLevel(logging.WARNING)
    handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    root.addHandler(handler)
    code: int
    try:
        from microtransit.cli import main

        with redirect_stderr(err), redirect_stdout(out), warnings.catch_warnings():
            _interpreter_warning_filters()
            try:
                main()
                code = 0
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
            except Exception:  # what the console script prints as a traceback
                err.write(traceback.format_exc())
                code = 1
    finally:
        root.removeHandler(handler)
        sys.argv = saved_argv
        main_module.__package__ = saved_package
    return code, err.getvalue(), out.getvalue()


def _interpreter_warning_filters() -> None:
    """The filters of a plain ``python`` (pytest turns warnings into errors): a warning is
    printed on stderr, as the console script would print it."""
    warnings.resetwarnings()
    warnings.simplefilter("default")
    for category in (DeprecationWarning, PendingDeprecationWarning, ImportWarning,
                     ResourceWarning):
        warnings.simplefilter("ignore", category)

    def show(message: Warning | str, category: type[Warning], filename: str, lineno: int,
             file: object = None, line: str | None = None) -> None:
        sys.stderr.write(warnings.formatwarning(message, category, filename, lineno, line))

    warnings.showwarning = show  # not pytest's recorder: restored by catch_warnings


@pytest.fixture(scope="session", autouse=True)
def _zone_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A zone cache of the suite's own, outside every case's working directory."""
    path = tmp_path_factory.mktemp("zone-cache")
    saved = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(path)
    yield path
    if saved is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = saved


@pytest.fixture
def work(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The case's working directory (the CLI's relative default outputs land here)."""
    root = tmp_path / "work"
    root.mkdir()
    monkeypatch.chdir(root)
    return root


Refuse = Callable[..., str]


@pytest.fixture
def refuse(work: Path, request: pytest.FixtureRequest) -> Refuse:
    """``refuse(*args, says=(...))``: the CLI refuses ARGS as bad input; returns stderr.

    Asserts exit code 2, one non-empty stderr line with no traceback that contains every
    string of ``says``, and that neither ``work`` nor the shared data directory changed.
    """
    from microtransit.base.paths import data_dir
    from microtransit.errors import InputError

    try:
        shared: Path | None = data_dir()
    except InputError:
        shared = None

    def _refuse(*args: str | Path, says: tuple[str, ...] | str = ()) -> str:
        argv = [str(a) for a in args]
        before = snapshot(work)
        shared_before = snapshot(shared, contents=False) if shared else {}
        code, err, _ = invoke(argv)
        assert "Traceback" not in err, err
        assert code == 2, f"exit {code}: {err}"
        lines = err.splitlines()
        assert len(lines) == 1, f"not one line: {err!r}"
        assert lines[0].strip(), f"an empty line: {err!r}"
        for text in (says,) if isinstance(says, str) else says:
            assert text in err, f"{text!r} not in {err!r}"
        assert snapshot(work) == before, "the working directory changed"
        if shared:
            assert snapshot(shared, contents=False) == shared_before, "shared data changed"
        return err

    return _refuse


@pytest.fixture(scope="session")
def stops(data_dir: Path, _zone_cache: Path) -> tuple[str, str, str]:
    """Three stop ids of belvedere (its zone built once, into the suite's cache)."""
    from microtransit.zone import load_zone

    a, b, c = load_zone("belvedere", data_dir=data_dir).stop_id[:3]
    return a, b, c


@pytest.fixture(scope="session")
def finished_sweep(tmp_path_factory: pytest.TempPathFactory, data_dir: Path,
                   _zone_cache: Path) -> Path:
    """A sweep directory with one finished run (belvedere, 3 shuttles, SFL II), written
    by the real ``microtransit sweep``; cases copy it into their working directory."""
    root = tmp_path_factory.mktemp("sweep")
    grid = root / "grid.toml"
    grid.write_text('[[product]]\nzone = "belvedere"\nfleet = 3\nsfl = "II"\n')
    code, err, _ = invoke(["sweep", str(grid), "--out", str(root / "sw"), "--executor",
                           "serial", "--data", str(data_dir)])
    assert code == 0, err
    return root / "sw"


@pytest.fixture(scope="session")
def finished_run(tmp_path_factory: pytest.TempPathFactory, data_dir: Path,
                 _zone_cache: Path) -> Path:
    """A run directory written by the real ``microtransit run`` (belvedere, 3 shuttles,
    SFL II); cases copy it into their working directory."""
    root = tmp_path_factory.mktemp("run")
    code, err, _ = invoke(["run", "--quiet", "--zone", "belvedere", "--fleet", "3", "--sfl",
                           "II", "--data", str(data_dir), "--out", str(root / "run")])
    assert code == 0, err
    return root / "run"
