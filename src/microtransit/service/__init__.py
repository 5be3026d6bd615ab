"""``microtransit serve``: the dispatcher behind an HTTP API, with a durable store
(docs/service.md).

- :mod:`microtransit.service.core`: :class:`Service`, the engine fed by the API;
- :mod:`microtransit.service.store`: the journal (SQLite WAL or PostgreSQL), versioned;
- :mod:`microtransit.service.app`: :func:`create_app`, the FastAPI application;
- :mod:`microtransit.service.api`: the API v1 routes.
"""

from __future__ import annotations

from microtransit.service.app import ROUTERS, create_app
from microtransit.service.core import Service, ServiceError
from microtransit.service.store import Store, sqlite_url

__all__ = ["ROUTERS", "Service", "ServiceError", "Store", "create_app", "sqlite_url"]
