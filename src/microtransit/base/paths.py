"""Where the package finds shared data and keeps its cache."""

from __future__ import annotations

import logging
import os
from pathlib import Path

from platformdirs import user_cache_dir

from microtransit.errors import InputError

log = logging.getLogger("microtransit")

DATA_ENV = "MICROTRANSIT_DATA"
CACHE_ENV = "MICROTRANSIT_CACHE"
# Compact inputs derived from the raw data for the built-in zones, shipped in the package
# (docs/zones.md, "Shipped inputs"); the manifest marks a directory of them.
_PACKAGE = Path(__file__).resolve().parents[1]  # src/microtransit
SHIPPED_DATA = _PACKAGE / "data"
SHIPPED_MANIFEST = "shipped.json"


def is_shipped(path: str | Path) -> bool:
    """Whether ``path`` is a directory of shipped inputs (it holds the manifest)."""
    return (Path(path) / SHIPPED_MANIFEST).is_file()


def raw_data_candidates() -> list[Path]:
    """Where the raw data is looked for by default: ``../shared/data`` beside the checkout,
    then beside the working directory."""
    repo_root = _PACKAGE.parents[1]
    return [repo_root.parent / "shared" / "data", Path.cwd().parent / "shared" / "data"]


def data_dir(explicit: str | Path | None = None) -> Path:
    """Resolve the shared data directory.

    Order: ``explicit`` (the CLI's ``--data``), else ``$MICROTRANSIT_DATA``, else
    ``../shared/data`` beside the repository checkout (or beside the working directory),
    else the package's shipped inputs (:data:`SHIPPED_DATA`), which hold the built-in zones
    and their demand but no raw data (docs/zones.md, "Shipped inputs").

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
        candidates = raw_data_candidates()
        found = next((c for c in candidates if c.is_dir()), None)
        if found is None and is_shipped(SHIPPED_DATA):
            log.debug("no raw data beside the checkout; using the shipped inputs %s",
                      SHIPPED_DATA)
            found = SHIPPED_DATA
        path = found or candidates[0]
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
