"""Where the tool writes: output directories it owns, proven before anything is replaced.

The rule (docs/simulation.md "Where the tool writes"): the tool never deletes or
overwrites anything it did not write, and never takes a file's word for it.

* A run, sweep, report or plan directory carries a marker, ``.microtransit``: its kind
  and, for every file the tool wrote there (at any depth), its size and sha256. The
  marker is signed (HMAC-SHA256) with a key kept in the user's data directory
  (:func:`key_path`), so a marker made by hand, copied from another machine or edited
  does not verify, and a directory whose marker does not verify is not the tool's.
* ``--out`` may name a path that does not exist (its missing parents are created), an
  empty directory, or a directory of the same kind whose marker verifies. Anything else
  (a file, a symbolic link, a directory holding other files, ``.``) is refused, with one
  line, before any work starts.
* An earlier run, report or plan is replaced only with ``force=True`` (``--force``; a
  report is rebuilt from its sweep without it), and only when every entry of its whole
  tree is a file its marker lists with that size and hash: a file added or edited by
  someone else stops the replace, naming it. A sweep directory is resumed, never replaced.
* A directory is written under a temporary sibling ``.NAME.mt-new-XXXXXXXX`` that carries
  a signed tag (:data:`TAG`) naming its writer, and is then swapped into place with one
  atomic exchange of the two paths (Linux ``renameat2(RENAME_EXCHANGE)``; elsewhere two
  renames). At every moment either the old or the new output is at ``--out``, and what a
  killed writer leaves (its temporary sibling, the replaced output, the tag) is
  recognised by its signed tag and cleaned by the next call for that path.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import hashlib
import hmac
import json
import os
import secrets
import socket
import stat
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any, Literal

from microtransit._version import VERSION
from microtransit.errors import InputError

Kind = Literal["run", "sweep", "report", "plan", "gofs"]
MARKER = ".microtransit"
#: The signed tag of a directory in flight (a temporary sibling, or a swap not finished).
TAG = ".microtransit-tmp"
#: Marker format: 2 = signed, every file with its size and sha256 (1 = names only).
FORMAT = 2
KEY_ENV = "MICROTRANSIT_KEY_FILE"
#: An in-flight entry whose tag is empty or unreadable (a writer killed, or a full disk,
#: while writing it) is litter once it is this old and holds nothing else.
ORPHAN_AGE_S = 60.0

_key_cache: dict[str, bytes] = {}


# --- the signing key ---------------------------------------------------------------------------


def key_path() -> Path:
    """Where the signing key lives: ``$MICROTRANSIT_KEY_FILE``, else ``output.key`` in the
    user data directory (kept apart from the zone cache, which may be cleared)."""
    env = os.environ.get(KEY_ENV)
    if env:
        return Path(env)
    from platformdirs import user_data_dir

    return Path(user_data_dir("microtransit")) / "output.key"


def _key(*, create: bool) -> bytes | None:
    """The user's signing key (created on first use when ``create``), or None."""
    path = key_path()
    cached = _key_cache.get(str(path))
    if cached is not None:
        return cached
    try:
        key = bytes.fromhex(path.read_text(encoding="ascii").strip())
    except (OSError, ValueError):
        key = b""
    if len(key) < 16 and create:
        key = _create_key(path)
    if len(key) < 16:
        return None
    _key_cache[str(path)] = key
    return key


def _create_key(path: Path) -> bytes:
    """Write a new random key with owner-only permissions; another process may win the
    race, so the key on disk is what is returned."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=".output.key.", dir=path.parent)
        with os.fdopen(fd, "w", encoding="ascii") as fh:
            fh.write(secrets.token_hex(32) + "\n")
        try:
            os.link(name, path)  # fails if another process created it first
        except FileExistsError:
            pass
        finally:
            os.unlink(name)
        return bytes.fromhex(path.read_text(encoding="ascii").strip())
    except (OSError, ValueError):
        return b""  # an unwritable home: outputs are written, but never replaced


def sign(payload: dict[str, Any]) -> str | None:
    """HMAC-SHA256 of ``payload`` (canonical JSON, without its ``mac``) under the key."""
    key = _key(create=True)
    if key is None:
        return None
    return _mac(key, payload)


def _mac(key: bytes, payload: dict[str, Any]) -> str:
    body = {k: v for k, v in payload.items() if k != "mac"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hmac.new(key, text.encode(), hashlib.sha256).hexdigest()


def verifies(payload: object) -> bool:
    """Whether ``payload`` (a parsed marker or tag) carries a valid signature."""
    if not isinstance(payload, dict) or not isinstance(payload.get("mac"), str):
        return False
    key = _key(create=False)
    return key is not None and hmac.compare_digest(payload["mac"], _mac(key, payload))


def _read_json(path: Path) -> object:
    try:
        if path.is_symlink() or not path.is_file():
            return None
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


# --- markers -----------------------------------------------------------------------------------


def file_entry(path: Path) -> dict[str, Any]:
    """``{"size", "sha256"}`` of a file, as a marker records it."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"size": path.stat().st_size, "sha256": h.hexdigest()}


def _walk(root: Path) -> Iterator[tuple[str, os.stat_result]]:
    """Every entry under ``root`` as (relative POSIX path, lstat), never following links,
    parents before children; the marker and tag at the top are left out."""
    stack = [root]
    while stack:
        d = stack.pop()
        for entry in sorted(os.scandir(d), key=lambda e: e.name):
            rel = Path(entry.path).relative_to(root).as_posix()
            if rel in (MARKER, TAG):
                continue
            st = entry.stat(follow_symlinks=False)
            yield rel, st
            if stat.S_ISDIR(st.st_mode):
                stack.append(Path(entry.path))


def write_marker(path: Path, kind: Kind, files: Iterable[str] | None = None,
                 **extra: Any) -> dict[str, Any]:
    """Mark ``path`` as a ``kind`` directory of the tool, signed.

    ``files`` (relative paths) are recorded with their size and hash; by default every
    file under ``path``. Directories are recorded too, so an empty one the tool made is
    not taken for someone else's. ``extra`` fields (e.g. a run's ``status``) are signed
    with the rest.
    """
    if files is None:
        entries = list(_walk(path))
        names = [rel for rel, st in entries if stat.S_ISREG(st.st_mode)]
        dirs = sorted(rel for rel, st in entries if stat.S_ISDIR(st.st_mode))
    else:
        names, dirs = sorted(files), []
    data: dict[str, Any] = {
        "kind": kind, "format": FORMAT, "microtransit_version": VERSION, **extra,
        "files": {rel: file_entry(path / rel) for rel in sorted(names)}, "dirs": dirs,
    }
    data["mac"] = sign(data)
    text = json.dumps(data, indent=1, sort_keys=True) + "\n"
    _write_new_text(path / MARKER, text)
    return data


def _write_new_text(path: Path, text: str) -> None:
    """Write ``path`` through a temporary sibling renamed over it (never half a file)."""
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(name, 0o666 & ~umask)
        os.replace(name, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(name)
        raise


def read_marker(path: Path) -> dict[str, Any] | None:
    """The marker of ``path`` if it verifies (signed with this user's key, format 2),
    else None: an unverified marker is only a file's claim."""
    data = _read_json(path / MARKER)
    if not (isinstance(data, dict) and data.get("format") == FORMAT and verifies(data)
            and isinstance(data.get("files"), dict)):
        return None
    return data


def update_marker(path: Path, kind: Kind, files: Iterable[str]) -> dict[str, Any]:
    """Re-sign ``path``'s marker with ``files`` (re-hashed) recorded, keeping the rest
    (a sweep records its ``sweep.json`` each time it writes it)."""
    old = read_marker(path) or {}
    listed = dict(old.get("files") or {})
    for rel in files:
        listed[rel] = file_entry(path / rel)
    data = {k: v for k, v in old.items() if k not in ("files", "mac")}
    data.update({"kind": kind, "format": FORMAT, "microtransit_version": VERSION,
                 "files": dict(sorted(listed.items())), "dirs": old.get("dirs", [])})
    data["mac"] = sign(data)
    _write_new_text(path / MARKER, json.dumps(data, indent=1, sort_keys=True) + "\n")
    return data


def matches_marker(path: Path, rel: str, marker: dict[str, Any]) -> bool:
    """Whether file ``rel`` under ``path`` is still the one the marker recorded."""
    entry = marker.get("files", {}).get(rel)
    p = path / rel
    if not isinstance(entry, dict) or p.is_symlink() or not p.is_file():
        return False
    try:
        return p.stat().st_size == entry.get("size") and file_entry(p) == entry
    except OSError:
        return False


def foreign_entries(out: Path, marker: dict[str, Any]) -> list[str]:
    """Entries anywhere under ``out`` that are not exactly what the marker records: a
    file it does not list or whose size or hash changed, a directory it does not list,
    a symbolic link or any other kind of file. Empty when the tool may replace ``out``."""
    files = marker.get("files") or {}
    dirs = set(marker.get("dirs") or [])
    foreign: list[str] = []
    for rel, st in _walk(out):
        if stat.S_ISDIR(st.st_mode):
            if rel not in dirs and not any(f.startswith(rel + "/") for f in files):
                foreign.append(rel + "/")
        elif not stat.S_ISREG(st.st_mode):
            foreign.append(rel)
        else:
            entry = files.get(rel)
            if (not isinstance(entry, dict) or st.st_size != entry.get("size")
                    or file_entry(out / rel)["sha256"] != entry.get("sha256")):
                foreign.append(rel)
    return foreign


# --- checks before any work --------------------------------------------------------------------


def check_output_dir(path: str | Path, kind: Kind, *, force: bool = False,
                     flag: str = "--out") -> Path:
    """Refuse, before any work, an output directory the tool may not write.

    Returns the path. Raises :class:`InputError` (one line naming ``flag``, which the
    Python API sets to its argument's name) when the path is empty, a symbolic link or a
    file, holds anything the tool cannot prove it wrote, is another kind of output, is an
    earlier output and ``force`` is not set (sweeps are resumed instead), or cannot be
    written. Litter of an interrupted earlier write to this path is cleaned first.
    """
    if str(path).strip() == "":
        raise InputError("an empty path is not a directory to write", field=flag)
    out = Path(path)
    if out.is_symlink():
        raise InputError("is a symbolic link; give the real directory (the tool never "
                         "writes or deletes through a link)", file=out, field=flag)
    _refuse_linked_parent(out, flag)
    if out.parent.is_dir():
        recover(out)
    if out.exists():
        _check_existing(out, kind, force=force, flag=flag)
    elif out.resolve().parent == out.resolve():
        raise InputError("cannot write the file-system root", file=out, field=flag)
    probe_writable(_nearest_existing(out.parent, flag), flag=flag)
    if out.is_dir():
        probe_writable(out, flag=flag)
    return out


def _refuse_linked_parent(out: Path, flag: str) -> None:
    """A dangling link on the way would be created through; refuse it up front."""
    p = out.parent
    while str(p) not in ("", ".", "/") and not p.exists():
        if p.is_symlink():
            raise InputError("a dangling symbolic link in the path", file=p, field=flag)
        p = p.parent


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
    marker = read_marker(out)
    if marker is None:
        raise InputError(_unproven(out, entries, kind), file=out, field=flag)
    if marker["kind"] != kind:
        raise InputError(f"is a {marker['kind']} directory, not a {kind} directory",
                         file=out, field=flag)
    if kind == "sweep":  # resumed (microtransit.experiments.store), never replaced; the
        # files it rewrites (sweep.json) must still be the ones it recorded
        changed = [rel for rel in ("sweep.json",) if (out / rel).exists()
                   and not matches_marker(out, rel, marker)]
        if changed:
            raise InputError(f"holds files microtransit did not write or that changed since "
                             f"({_shown(changed)}); not resumed", file=out, field=flag)
        return
    if not force:
        how = "pass --force" if flag.startswith("--") else "pass force=True"
        raise InputError(f"holds an earlier {kind}; {how} to replace it", file=out,
                         field=flag)
    foreign = foreign_entries(out, marker)
    if foreign:
        raise InputError(f"holds files microtransit did not write or that changed since "
                         f"({_shown(foreign)}); not replaced", file=out, field=flag)


def _unproven(out: Path, entries: list[str], kind: Kind) -> str:
    """Why ``out`` is not taken for an earlier output, and how to reuse what is there."""
    shown = _shown(entries)
    if MARKER in entries:
        why = (f"its {MARKER} marker does not verify (written by hand, by an older "
               "microtransit, on another machine, or edited), so nothing in it is replaced")
    else:
        why = f"holds files microtransit did not write ({shown})"
    if (out / "config.toml").is_file() and kind == "run":
        how = f"; to rerun it: microtransit run --config {out / 'config.toml'} --out NEW_DIR"
    elif kind == "sweep" and (out / "sweep.json").is_file():
        how = f"; to rerun that grid: microtransit sweep {out / 'sweep.json'} --out NEW_DIR"
    else:
        how = "; give a new directory, or move it away yourself"
    return why + how


def _shown(entries: list[str]) -> str:
    return ", ".join(entries[:3]) + (" ..." if len(entries) > 3 else "")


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
    """Refuse an output file that exists (unless ``force``), is a directory or a link, or
    is unwritable."""
    if str(path).strip() == "":
        raise InputError("an empty path is not a file to write", field=flag)
    out = Path(path)
    if out.is_symlink():
        raise InputError("is a symbolic link; give the real file", file=out, field=flag)
    if out.is_dir():
        raise InputError("is a directory, not a file", file=out, field=flag)
    if out.exists() and not force:
        raise InputError("exists; pass --force to replace it", file=out, field=flag)
    probe_writable(_nearest_existing(out.parent, flag), flag=flag)
    return out


# --- writing: a temporary sibling, swapped into place ------------------------------------------


def _checkpoint(step: str) -> None:
    """A named point of the swap; does nothing (the kill tests stop a writer here)."""


@contextlib.contextmanager
def output_dir(path: str | Path, kind: Kind, *, force: bool = False,
               flag: str = "--out", **marker_fields: Any) -> Iterator[Path]:
    """Yield a temporary sibling to fill; on success it replaces ``path``, marked.

    On any error the sibling is removed and ``path`` is left as it was. Call
    :func:`check_output_dir` first (this checks again: the state may have changed).
    ``marker_fields`` are signed into the marker (e.g. ``status="failed"``).
    """
    out = Path(path)
    check_output_dir(out, kind, force=force, flag=flag)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = make_temp_dir(out)
    _checkpoint("tagged")
    try:
        yield tmp
        _checkpoint("filled")
        write_marker(tmp, kind, **marker_fields)
        _checkpoint("marked")
        _swap_into_place(tmp, out, kind, force=force, flag=flag)
    except BaseException:
        if tmp.is_dir() and _own_tag(tmp) is not None:
            _remove_tree(tmp)
        raise


def make_temp_dir(out: Path, *, role: str = "new") -> Path:
    """A temporary sibling ``.NAME.mt-new-XXXXXXXX`` of ``out`` (usual permissions),
    carrying a signed tag that names this process and where a replaced output will go.

    If the tag cannot be written (a full disk), the directory is removed at once.
    """
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.mt-{role}-", dir=out.parent))
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; an output directory is not
        old = f".{out.name}.mt-old-{secrets.token_hex(4)}"
        tag: dict[str, Any] = {"host": socket.gethostname(), "pid": os.getpid(),
                               "target": out.name, "new": tmp.name, "old": old}
        tag["mac"] = sign(tag)
        _write_new_text(tmp / TAG, json.dumps(tag, sort_keys=True) + "\n")
    except BaseException:
        for p in tmp.iterdir():
            with contextlib.suppress(OSError):
                p.unlink()
        with contextlib.suppress(OSError):
            tmp.rmdir()
        raise
    return tmp


def _own_tag(directory: Path) -> dict[str, Any] | None:
    """The verified tag of an in-flight directory, or None."""
    tag = _read_json(directory / TAG)
    return tag if isinstance(tag, dict) and verifies(tag) else None


def _swap_into_place(tmp: Path, out: Path, kind: Kind, *, force: bool, flag: str) -> None:
    """Put the complete ``tmp`` at ``out``: at every moment the old or the new is there."""
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise InputError(f"changed while the {kind} was written; left as it was", file=out,
                         field=flag)
    if out.is_dir() and any(out.iterdir()):
        marker = read_marker(out)
        if (marker is None or marker["kind"] != kind or not force
                or foreign_entries(out, marker)):
            raise InputError(f"changed while the {kind} was written; left as it was",
                             file=out, field=flag)
    tag = _own_tag(tmp) or {}
    if not out.exists():
        try:
            os.rename(tmp, out)  # onto nothing: atomic
        except OSError:
            if not out.exists():
                raise
            _exchange_or_rename(tmp, out, tag)  # someone made an empty one meanwhile
    else:
        _exchange_or_rename(tmp, out, tag)
    _checkpoint("swapped")
    _finish_swap(out, tag)


def _exchange_or_rename(tmp: Path, out: Path, tag: dict[str, Any]) -> None:
    if _exchange(tmp, out):
        return  # tmp's path now holds the old output
    # no atomic exchange here: the old output goes to the sibling the tag names, then the
    # new one takes its place; a kill between the two is rolled forward by recover()
    os.rename(out, out.parent / str(tag.get("old")))
    _checkpoint("old-moved")
    os.rename(tmp, out)


def _finish_swap(out: Path, tag: dict[str, Any]) -> None:
    """Remove the replaced output (wherever the swap left it), then the tag at ``out``."""
    for name in (tag.get("new"), tag.get("old")):
        p = out.parent / str(name)
        if name and p.is_dir() and not p.is_symlink() and (p / TAG).exists() is False:
            _remove_tree(p)
    _checkpoint("old-removed")
    with contextlib.suppress(FileNotFoundError):
        (out / TAG).unlink()


def _remove_tree(p: Path) -> None:
    """Delete a directory tree the tool proved it owns (links are removed, never followed)."""
    first = True
    for rel, st in reversed(list(_walk(p))):
        q = p / rel
        if stat.S_ISDIR(st.st_mode):
            q.rmdir()
        else:
            q.unlink()
        if first:
            _checkpoint("removing")
            first = False
    for name in (MARKER, TAG):
        with contextlib.suppress(FileNotFoundError):
            (p / name).unlink()
    p.rmdir()


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux ``renameat2``); False where that is unavailable."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


# --- cleaning up after a killed writer ---------------------------------------------------------


def recover(out: Path) -> int:
    """Finish or undo what a killed writer of ``out`` left; return how many entries went.

    Only entries proven to be the tool's are touched: siblings ``.NAME.mt-*`` whose signed
    tag names a process of this host that is gone (with what they hold), a swap's tag at
    ``out`` (the replaced output it names is removed), and in-flight siblings that hold
    nothing but an empty or unreadable tag and are older than :data:`ORPHAN_AGE_S`.
    """
    parent = out.parent if str(out.parent) else Path(".")
    removed = 0
    tag = _dead_tag(out) if out.is_dir() and not out.is_symlink() else None
    if tag is not None:  # a swap done, not finished: out holds the new output
        _finish_swap(out, tag)
        removed += 1
    elif not out.exists() and not out.is_symlink():
        removed += _roll_forward(out, parent)
    for p in sorted(parent.glob(f".{out.name}.mt-*")):
        if p.is_symlink() or not p.is_dir():
            continue
        if _dead_tag(p) is not None or _orphan(p):
            _remove_tree(p)
            removed += 1
    return removed


def _roll_forward(out: Path, parent: Path) -> int:
    """Without an atomic exchange a kill can fall between moving the old output away and
    moving the new one in: put the new one in place (its tag names the old one)."""
    for p in sorted(parent.glob(f".{out.name}.mt-new-*")):
        tag = _dead_tag(p)
        if tag is not None and (parent / str(tag.get("old"))).is_dir():
            os.rename(p, out)
            _finish_swap(out, tag)
            return 1
    return 0


def _dead_tag(directory: Path) -> dict[str, Any] | None:
    """The verified tag in ``directory`` if its writer, on this host, no longer runs."""
    tag = _own_tag(directory)
    if tag is None or tag.get("host") != socket.gethostname():
        return None
    pid = tag.get("pid")
    if not isinstance(pid, int) or _alive(pid):
        return None
    return tag


def _orphan(p: Path) -> bool:
    """An in-flight sibling killed before its tag was whole: nothing but that tag file
    (empty or unreadable, never verifying), and old enough that no writer is on it."""
    try:
        entries = list(os.scandir(p))
        if any(e.name != TAG or not e.is_file(follow_symlinks=False) for e in entries):
            return False
        if entries and _own_tag(p) is not None:
            return False
        return time.time() - p.lstat().st_mtime > ORPHAN_AGE_S
    except OSError:
        return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
