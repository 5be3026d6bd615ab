"""The output swap under SIGKILL, at every step, and on a full disk.

microtransit.base.outputs writes a directory under a signed, tagged temporary sibling and
swaps it into place. A writer killed at any step must leave the old or the new output at
``--out`` (never neither, never a mix), and the next call for that path must clean what
it left, touching nothing else. The writer runs in a subprocess that kills itself at the
named step (the module's ``_checkpoint`` seam).
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from microtransit.base import outputs
from microtransit.base.outputs import MARKER, TAG, check_output_dir, output_dir, read_marker
from microtransit.errors import InputError

OLD = {"a.txt": "old a\n", "sub/b.txt": "old b\n", "only-old.txt": "gone later\n"}
NEW = {"a.txt": "new a\n", "sub/b.txt": "new b\n", "sub/deeper/c.txt": "new c\n"}

WRITER = textwrap.dedent("""
    import os, signal, sys
    from pathlib import Path
    import microtransit.base.outputs as o

    out, step, exchange = Path(sys.argv[1]), sys.argv[2], sys.argv[3] == "1"
    files = {"a.txt": "new a\\n", "sub/b.txt": "new b\\n", "sub/deeper/c.txt": "new c\\n"}

    def checkpoint(name):
        if name == step:
            os.kill(os.getpid(), signal.SIGKILL)

    o._checkpoint = checkpoint
    if not exchange:
        o._exchange = lambda a, b: False  # a system without renameat2
    with o.output_dir(out, "run", force=True) as tmp:
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text)
""")

STEPS_REPLACE = ["tagged", "filled", "marked", "swapped", "removing", "old-removed"]
STEPS_FALLBACK = ["marked", "old-moved", "swapped", "removing", "old-removed"]
STEPS_FIRST = ["tagged", "filled", "marked", "swapped", "old-removed"]


def _write(out: Path, files: dict[str, str]) -> None:
    with output_dir(out, "run", force=True) as tmp:
        for rel, text in files.items():
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            (tmp / rel).write_text(text)


def _content(out: Path) -> dict[str, str]:
    return {p.relative_to(out).as_posix(): p.read_text() for p in sorted(out.rglob("*"))
            if p.is_file() and p.name not in (MARKER, TAG)}


def _kill_at(out: Path, step: str, *, exchange: bool = True) -> int:
    proc = subprocess.run([sys.executable, "-c", WRITER, str(out), step,
                           "1" if exchange else "0"], capture_output=True, text=True,
                          timeout=120, env=os.environ.copy())
    return proc.returncode


@pytest.mark.parametrize("step", STEPS_REPLACE)
def test_kill_while_replacing(tmp_path: Path, step: str) -> None:
    out = tmp_path / "run"
    _write(out, OLD)
    (tmp_path / "someone-elses.txt").write_text("keep\n")
    assert _kill_at(out, step) == -9
    # at the kill: the old or the new output is at --out, whole
    assert _content(out) in (OLD, NEW), step
    expected = OLD if step in ("tagged", "filled", "marked") else NEW
    assert _content(out) == expected
    # the next call cleans what the killed writer left, and nothing else
    check_output_dir(out, "run", force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "someone-elses.txt"]
    assert not (out / TAG).exists()
    marker = read_marker(out)
    assert marker is not None
    assert outputs.foreign_entries(out, marker) == []
    _write(out, {"x.txt": "again\n"})  # and it can be replaced again
    assert _content(out) == {"x.txt": "again\n"}


@pytest.mark.parametrize("step", STEPS_FALLBACK)
def test_kill_while_replacing_without_atomic_exchange(tmp_path: Path, step: str) -> None:
    """Two renames: a kill between them leaves --out missing; the next call rolls the new
    output forward (its tag names where the old one went)."""
    out = tmp_path / "run"
    _write(out, OLD)
    assert _kill_at(out, step, exchange=False) == -9
    if step != "old-moved":
        assert _content(out) in (OLD, NEW)
    check_output_dir(out, "run", force=True)
    assert _content(out) == (OLD if step == "marked" else NEW)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


@pytest.mark.parametrize("step", STEPS_FIRST)
def test_kill_while_writing_a_new_output(tmp_path: Path, step: str) -> None:
    out = tmp_path / "run"
    assert _kill_at(out, step) == -9
    done = step in ("swapped", "old-removed")
    assert out.exists() == done
    check_output_dir(out, "run", force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["run"] if done else [])
    if done:
        assert _content(out) == NEW
        assert not (out / TAG).exists()


def test_full_disk_while_tagging_leaves_nothing(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    real = outputs._write_new_text

    def full(path: Path, text: str) -> None:
        if path.name == TAG:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, text)

    monkeypatch.setattr(outputs, "_write_new_text", full)
    with pytest.raises(OSError), output_dir(tmp_path / "run", "run"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_orphans_with_a_broken_tag_are_cleaned_and_nothing_else(tmp_path: Path) -> None:
    out = tmp_path / "run"
    old = time.time() - 2 * outputs.ORPHAN_AGE_S
    orphan = tmp_path / ".run.mt-new-dead0001"  # killed, or a full disk, while tagging
    orphan.mkdir()
    (orphan / TAG).write_text("")
    empty = tmp_path / ".run.mt-new-dead0002"  # killed before the tag
    empty.mkdir()
    users = tmp_path / ".run.mt-new-mine"  # looks alike, holds a user's file
    users.mkdir()
    (users / TAG).write_text("")
    (users / "draft.tex").write_text("mine\n")
    forged = tmp_path / ".run.mt-new-forged"  # a tag that names a dead process, unsigned
    forged.mkdir()
    (forged / TAG).write_text(json.dumps({"host": os.uname().nodename, "pid": 999999999,
                                          "mac": "0" * 64}))
    (forged / "keep.txt").write_text("keep\n")
    young = tmp_path / ".run.mt-new-young"  # a writer may be on it right now
    young.mkdir()
    for p in (orphan, empty, users, forged):
        os.utime(p, (old, old))
    check_output_dir(out, "run")
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == [".run.mt-new-forged", ".run.mt-new-mine", ".run.mt-new-young"]
    assert (users / "draft.tex").read_text() == "mine\n"


def test_a_marker_signed_with_another_key_does_not_verify(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "run"
    _write(out, OLD)
    monkeypatch.setenv(outputs.KEY_ENV, str(tmp_path / "other.key"))
    monkeypatch.setattr(outputs, "_key_cache", {})
    assert read_marker(out) is None
    with pytest.raises(InputError, match="does not verify"):
        check_output_dir(out, "run", force=True)
    assert _content(out) == OLD
