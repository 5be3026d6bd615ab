"""Shared assertions of the control tests."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from microtransit.errors import MicrotransitError


@contextmanager
def bad_argument(match: str | None = None) -> Iterator[None]:
    """A bad argument to a control function is a programming error: a plain ``ValueError``,
    never the user-input ``InputError`` (exit 2 from the CLI) nor any package error."""
    with pytest.raises(ValueError, match=match) as info:
        yield
    assert not isinstance(info.value, MicrotransitError), type(info.value)
