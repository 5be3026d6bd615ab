"""The package's exception hierarchy."""

from __future__ import annotations

from pathlib import Path


class MicrotransitError(Exception):
    """Base class of every error the package raises on purpose."""


class InputError(MicrotransitError, ValueError):
    """Bad input: names the file, and where known the row and field.

    ``row`` is 1-based and counts data rows (the header is not a row); for a JSON or
    GeoJSON file it is the feature's position.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        row: int | None = None,
        field: str | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.row = row
        self.field = field
        self.reason = message
        where = []
        if self.file is not None:
            where.append(self.file)
        if row is not None:
            where.append(f"row {row}")
        if field is not None:
            where.append(f"field '{field}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class SolverError(MicrotransitError):
    """A solver call failed; callers fall back instead of stopping a simulation."""


class AuditError(MicrotransitError):
    """A run's output tables violate an invariant (see ``microtransit.audit``).

    ``violations`` lists every one found; ``result``, when the error comes from
    ``simulate``, is the failed run itself (its summary says ``"audit": "failed"``), so
    that it can still be written and inspected.
    """

    def __init__(self, message: str, *, violations: list[str] | None = None,
                 result: object = None) -> None:
        super().__init__(message)
        self.violations = list(violations or [])
        self.result = result
