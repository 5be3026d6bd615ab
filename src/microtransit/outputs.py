"""Where the tool writes: output directories it owns, checked before any work starts.

The rule (docs/simulation.md "Outputs"): the tool never deletes or overwrites anything it
did not write.

* A run, sweep, report or plan directory carries a marker file, ``.microtransit``, naming
  its kind and every file the tool put there.
* ``--out`` may name a path that does not exist (its missing parents are created), an
  empty directory, or a directory of the same kind written earlier by the tool. Anything
  else (a file, a directory holding other files, ``.``) is refused with one line.
* An earlier run, report or plan is replaced only with ``force=True`` (``--force``), and
  only if it holds nothing but the files its marker lists. A sweep directory is resumed,
  never replaced.
* The directory is written under a temporary sibling ``.NAME.XXXXXXXX`` that is renamed
  into place when complete. The sibling carries ``.microtransit-tmp`` with the writer's
  process id, so a later call can remove siblings left by a killed writer, and nothing else.
* Writability is probed (a file created and removed) before the work starts, so a run
  does not fail on its last step.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Literal

import microtransit
from microtransit.errors import InputError

Kind = Literal["run", "sweep", "report", "plan"]
MARKER = ".microtransit"
TMP_MARKER = ".microtransit-tmp"


def read_marker(path: Path) -> dict[str, object] | None:
    """The marker of a directory the tool wrote, or None."""
    try:
        data = json.loads((path / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "kind" in data else None


def write_marker(path: Path, kind: Kind, files: Iterable[str] | None = None) -> None:
    """Mark ``path`` as a ``kind`` directory of the tool, listing the files it wrote."""
    listed = sorted(files) if files is not None else sorted(
        p.name for p in path.iterdir() if p.name != MARKER)
    data = {"kind": kind, "microtransit_version": microtransit.__version__, "files": listed}
    (path / MARKER).write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")


def check_output_dir(path: str | Path, kind: Kind, *, force: bool = False,
                     flag: str = "--out") -> Path:
    """Refuse, before any work, an output directory the tool may not write.

    Returns the path. Raises :class:`InputError` (one line naming ``flag``) when the path
    is empty, is a file, holds files the tool did not write, is another kind of output,
    is an earlier output and ``force`` is not set (sweeps are resumed instead), or cannot
    be written.
    """
    if str(path).strip() == "":
        raise InputError("an empty path is not a directory to write", field=flag)
    out = Path(path)
    if out.exists() or out.is_symlink():
        _check_existing(out, kind, force=force, flag=flag)
    elif out.resolve().parent == out.resolve():
        raise InputError("cannot write the file-system root", file=out, field=flag)
    probe_writable(_nearest_existing(out.parent, flag), flag=flag)
    if out.is_dir():
        probe_writable(out, flag=flag)
    return out


def _check_existing(out: Path, kind: Kind, *, force: bool, flag: str) -> None:
    if not out.is_dir():
        raise InputError(f"exists and is not a directory: {kind} output needs a new or empty "
                         "directory", file=out, field=flag)
    if out.resolve() == Path.cwd().resolve() or out.resolve() == Path.home().resolve():
        raise InputError(f"is the working or home directory; give a new directory for the "
                         f"{kind}", file=out, field=flag)
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    marker = read_marker(out) or _legacy_marker(out, entries)
    if marker is None:
        shown = ", ".join(entries[:3]) + (" ..." if len(entries) > 3 else "")
        raise InputError(f"holds files microtransit did not write ({shown}); give a new "
                         "directory", file=out, field=flag)
    if marker["kind"] != kind:
        raise InputError(f"is a {marker['kind']} directory, not a {kind} directory",
                         file=out, field=flag)
    if kind == "sweep":
        return  # a sweep directory is resumed
    if not force:
        raise InputError(f"holds an earlier {kind}; pass --force to replace it", file=out,
                         field=flag)
    foreign = foreign_entries(out, marker)
    if foreign:
        raise InputError(f"holds files microtransit did not write ({', '.join(foreign[:3])}); "
                         "not replaced", file=out, field=flag)


#: What the tool wrote before directories carried a marker (version 0.1 run and sweep
#: directories are still recognised, and replaced or resumed like marked ones).
_LEGACY_FILES: dict[str, frozenset[str]] = {
    "run": frozenset({"trips.parquet", "legs.parquet", "epochs.parquet", "responses.parquet",
                      "summary.json", "config.toml"}),
    "sweep": frozenset({"sweep.json", "runs", "failed", ".tmp", ".lock", "report"}),
    "report": frozenset({"report.html", "map.html", "figures", "tables"}),
}


def _legacy_marker(out: Path, entries: list[str]) -> dict[str, object] | None:
    names = set(entries)
    if {"summary.json", "config.toml"} <= names:
        return {"kind": "run", "files": sorted(_LEGACY_FILES["run"])}
    if "sweep.json" in names:
        return {"kind": "sweep", "files": sorted(_LEGACY_FILES["sweep"])}
    if "report.html" in names:
        return {"kind": "report", "files": sorted(_LEGACY_FILES["report"])}
    return None


def foreign_entries(out: Path, marker: dict[str, object]) -> list[str]:
    """Entries of ``out`` its marker does not list (someone else's files)."""
    listed = marker.get("files")
    known = set(listed) if isinstance(listed, list) else set()
    return sorted(p.name for p in out.iterdir() if p.name != MARKER and p.name not in known)


def _nearest_existing(path: Path, flag: str) -> Path:
    p = path if str(path) else Path(".")
    while not p.exists():
        if p.is_symlink():
            raise InputError("a dangling symbolic link in the path", file=p, field=flag)
        p = p.parent
    if not p.is_dir():
        raise InputError("is a file, so nothing can be written under it", file=p, field=flag)
    return p


def probe_writable(directory: Path, *, flag: str = "--out") -> None:
    """Create and remove a file in ``directory``; refuse it if that fails."""
    try:
        fd, name = tempfile.mkstemp(prefix=".microtransit-probe.", dir=directory)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise InputError(f"cannot write here: {exc.strerror or exc}", file=directory,
                         field=flag) from None


def check_output_file(path: str | Path, *, force: bool = False, flag: str = "--out") -> Path:
    """Refuse an output file that exists (unless ``force``), is a directory, or is unwritable."""
    if str(path).strip() == "":
        raise InputError("an empty path is not a file to write", field=flag)
    out = Path(path)
    if out.is_dir():
        raise InputError("is a directory, not a file", file=out, field=flag)
    if out.exists() and not force:
        raise InputError("exists; pass --force to replace it", file=out, field=flag)
    probe_writable(_nearest_existing(out.parent, flag), flag=flag)
    return out


@contextlib.contextmanager
def output_dir(path: str | Path, kind: Kind, *, force: bool = False) -> Iterator[Path]:
    """Yield a temporary sibling to fill; on success it replaces ``path``, marked.

    On any error the sibling is removed and ``path`` is left as it was. Call
    :func:`check_output_dir` first (this checks again: the state may have changed).
    """
    out = Path(path)
    check_output_dir(out, kind, force=force)
    out.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temps(out)
    tmp = make_temp_dir(out)
    try:
        yield tmp
        finish_temp_dir(tmp)
        write_marker(tmp, kind)
        _swap_into_place(tmp, out, kind, force=force)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def make_temp_dir(out: Path) -> Path:
    """A temporary sibling of ``out`` (usual permissions), tagged with this process."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; an output directory is not
    (tmp / TMP_MARKER).write_text(f"{socket.gethostname()} {os.getpid()}\n", encoding="utf-8")
    return tmp


def finish_temp_dir(tmp: Path) -> None:
    """Drop the in-flight tag of a temporary directory about to be renamed into place."""
    (tmp / TMP_MARKER).unlink(missing_ok=True)


def _swap_into_place(tmp: Path, out: Path, kind: Kind, *, force: bool) -> None:
    finish_temp_dir(tmp)
    if not out.exists():
        os.replace(tmp, out)
        return
    if out.is_dir() and not any(out.iterdir()):
        out.rmdir()
        os.replace(tmp, out)
        return
    marker = read_marker(out)
    if marker is None or marker["kind"] != kind or not force or foreign_entries(out, marker):
        raise InputError(f"changed while the {kind} was written; left as it was", file=out)
    trash = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
    (trash / TMP_MARKER).write_text(f"{socket.gethostname()} {os.getpid()}\n", encoding="utf-8")
    os.replace(out, trash / out.name)
    os.replace(tmp, out)
    shutil.rmtree(trash, ignore_errors=True)


def remove_stale_temps(out: Path) -> int:
    """Remove temporary siblings of ``out`` left by a writer that no longer runs.

    Only directories named ``.NAME.*`` that carry :data:`TMP_MARKER` naming a process of
    this host that is gone are removed. Returns how many.
    """
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        return 0
    host = socket.gethostname()
    removed = 0
    for p in parent.glob(f".{out.name}.*"):
        try:
            tag = (p / TMP_MARKER).read_text(encoding="utf-8").split()
        except OSError:
            continue
        if len(tag) != 2 or tag[0] != host or not tag[1].isdigit() or _alive(int(tag[1])):
            continue
        shutil.rmtree(p, ignore_errors=True)
        removed += 1
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
