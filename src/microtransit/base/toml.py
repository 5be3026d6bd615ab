"""Reading a TOML file, with one clear error for every way it can fail."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from microtransit.errors import InputError


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, turning a missing, unreadable or malformed file into an InputError."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError("file not found", file=path) from None
    except IsADirectoryError:
        raise InputError("is a directory, not a TOML file", file=path) from None
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror}", file=path) from None
    except UnicodeDecodeError:
        raise InputError("not a text file (TOML must be UTF-8)", file=path) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"invalid TOML: {exc}", file=path) from None
