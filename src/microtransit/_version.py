"""The installed package's version, from its metadata (one source: pyproject.toml).

Base modules read it here rather than from the package's front door, which would make
them depend on everything it exports.
"""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    VERSION = version("microtransit")
except PackageNotFoundError:  # run from a source tree that was never installed
    VERSION = "0+unknown"
