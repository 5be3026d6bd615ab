"""The ASGI application (FastAPI): :func:`create_app` over a :class:`Service`.

Routes live in routers; :data:`ROUTERS` lists the ones every app gets (the API v1 of
:mod:`microtransit.service.api`). Another part of the package adds its own routes by
putting its router in ``ROUTERS`` or passing ``routers=`` to :func:`create_app`; a
route reaches the service through the :func:`microtransit.service.api.service`
dependency. Errors are JSON: ``{"error": {"status", "message", "field"}}``
(docs/service.md "Errors").
"""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable, MutableMapping, Sequence
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from microtransit._version import VERSION
from microtransit.errors import InputError
from microtransit.service import api, console, gofs_routes
from microtransit.service.auth import Guard, RateLimiter, Tokens
from microtransit.service.core import Service, ServiceError
from microtransit.service.journal import CommitError

#: Bodies above this many bytes are refused with 413 before they are read whole.
MAX_BODY_BYTES = 64 * 1024

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def error_body(status: int, message: str, field: str | None = None) -> dict[str, Any]:
    """The JSON of every error reply."""
    return {"error": {"status": status, "message": message, "field": field}}


class BodyLimit:
    """ASGI middleware: 413 for a body over ``limit`` bytes, by its Content-Length or as
    it streams in, before the route sees it."""

    def __init__(self, app: ASGIApp, limit: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, cutting it off past the limit."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            await self._refuse(send)
            return
        seen = 0
        refused = False

        async def limited() -> Message:
            nonlocal seen, refused
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.limit:
                    refused = True
                    raise _TooLargeError
            return message

        try:
            await self.app(scope, limited, send)
        except _TooLargeError:
            if refused:
                await self._refuse(send)

    async def _refuse(self, send: Send) -> None:
        body = json.dumps(error_body(413, f"body larger than {self.limit} bytes",
                                     "body")).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})


class _TooLargeError(Exception):
    pass


def _field_of(loc: Sequence[Any]) -> str:
    parts = [str(p) for p in loc if p not in ("body", "query", "path", "header")]
    return ".".join(parts) or "body"


def create_app(svc: Service, *, routers: Sequence[APIRouter] | None = None,
               limiter: RateLimiter | None = None) -> FastAPI:
    """The ASGI app serving ``svc``: :data:`ROUTERS` (or ``routers``), JSON errors, the
    body limit, the token guard (:mod:`microtransit.service.auth`; ``limiter``: the rate
    limits, by default :class:`RateLimiter()`) and the OpenAPI page at ``/docs``."""
    app = FastAPI(title="microtransit", version=VERSION,
                  description="On-demand shuttle dispatch (docs/service.md)")
    app.state.service = svc
    app.state.tokens = Tokens(svc.store)
    app.state.tokens.preload()
    app.state.limiter = limiter or RateLimiter()
    for router in ROUTERS if routers is None else routers:
        app.include_router(router)

    @app.exception_handler(InputError)
    async def _input_error(_request: Request, exc: InputError) -> JSONResponse:
        return JSONResponse(error_body(422, exc.reason, exc.field), status_code=422)

    @app.exception_handler(ServiceError)
    async def _service_error(_request: Request, exc: ServiceError) -> JSONResponse:
        # 503: refused for now (rebuilding from the store, stopping), the client may retry
        headers = {"Retry-After": "1"} if exc.status == 503 else None
        return JSONResponse(error_body(exc.status, str(exc), exc.field), status_code=exc.status,
                            headers=headers)

    @app.exception_handler(CommitError)
    async def _not_stored(_request: Request, exc: CommitError) -> JSONResponse:
        # nothing of the input was kept: the client may send it again
        return JSONResponse(error_body(503, str(exc)), status_code=503,
                            headers={"Retry-After": "1"})

    @app.exception_handler(RequestValidationError)
    async def _invalid(_request: Request, exc: RequestValidationError) -> JSONResponse:
        first = exc.errors()[0] if exc.errors() else {"loc": (), "msg": "invalid body"}
        if first.get("type") == "json_invalid":
            return JSONResponse(error_body(400, "malformed JSON: " + str(first.get("msg")),
                                           "body"), status_code=400)
        return JSONResponse(error_body(422, str(first.get("msg")),
                                       _field_of(first.get("loc", ()))), status_code=422)

    app.add_middleware(BodyLimit)
    # added last, so outermost: a request without a valid token is refused unread
    app.add_middleware(Guard, tokens=lambda: app.state.tokens,
                       rider_of=lambda: app.state.service.rider_of,
                       limiter=lambda: app.state.limiter,
                       login_pages={"/console": console.LOGIN_PAGE})
    return app


#: The routers of every app (the API v1); others append theirs.
ROUTERS: list[APIRouter] = [api.router, gofs_routes.router, console.router]
