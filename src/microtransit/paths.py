"""Where the package finds shared data and keeps its cache."""

from __future__ import annotations

import os
from pathlib import Path

from platformdirs import user_cache_dir

from microtransit.errors import InputError

DATA_ENV = "MICROTRANSIT_DATA"
CACHE_ENV = "MICROTRANSIT_CACHE"


def data_dir(explicit: str | Path | None = None) -> Path:
    """Resolve the shared data directory.

    Order: ``explicit`` (the CLI's ``--data``), else ``$MICROTRANSIT_DATA``, else
    ``../shared/data`` beside the repository checkout (or beside the working directory).

    Raises
    ------
    InputError
        If the chosen directory does not exist.
    """
    if explicit is not None:
        path = Path(explicit)
    elif os.environ.get(DATA_ENV):
        path = Path(os.environ[DATA_ENV])
    else:
        repo_root = Path(__file__).resolve().parents[2]
        candidates = [repo_root.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]
        path = next((c for c in candidates if c.is_dir()), candidates[0])
    if not path.is_dir():
        raise InputError(
            f"data directory not found (set --data or ${DATA_ENV})", file=path
        )
    return path


def cache_dir(*, create: bool = True) -> Path:
    """The cache directory for built zones: ``$MICROTRANSIT_CACHE`` or the user cache dir.

    ``create`` makes it if missing (an error if that fails); the zone cache itself uses
    ``create=False`` and degrades to no cache instead (:func:`microtransit.zone.load_zone`).
    """
    path = Path(os.environ.get(CACHE_ENV) or user_cache_dir("microtransit"))
    if create:
        path.mkdir(parents=True, exist_ok=True)
    return path
