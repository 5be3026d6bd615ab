"""Roles and tokens (docs/service.md "Tokens and roles"): who may call what.

A token is a random secret (``mt_`` and 43 URL-safe characters, 256 bits) issued by
``microtransit serve token add --role R [--vehicle ID]``; the store keeps only its
SHA-256 (a secret of 256 random bits needs no slow password hash: nothing can be guessed
from the hash), its role, its vehicle and its expiry. Requests carry it as
``Authorization: Bearer TOKEN``; the console's page may also send it as the ``mt_token``
cookie, for reading only (GET), which ``POST /console/login`` sets.

- ``rider``: books rides (``POST /v1/requests``, as its own user: the token's subject is
  the request's ``user_id``), and reads and cancels only its own requests: another's is
  404, so ids cannot be probed;
- ``vehicle``: reads the plan and posts events of its own vehicle only (another: 403);
- ``operator``: everything, and alone the state, the log, every plan, the clock, the
  console and the OpenAPI page.

``/v1/health`` and the GOFS feed (``/gofs/``) are open. Until the store holds a first
token nothing is checked (a service on a developer's machine); from then on everything
else needs a token: missing, malformed, unknown (tampered) or expired is 401, a role or
object it does not cover is 403 (or 404, above). Every refusal is logged (logger
``microtransit.service.auth``, with the method, path, status, reason and token id) and
counted (:attr:`Guard.refusals`). Each rider or vehicle token, and each client address
without a token, may make :data:`RATE_PER_S` requests a second with bursts of
:data:`BURST` (``serve --rate --burst``): past that, 429 with a ``Retry-After``. Operator
tokens are not limited (the replay and the epoch loop's driver are operators).
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
import secrets
import threading
import time
from collections import Counter
from collections.abc import Awaitable, Callable, MutableMapping
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa

from microtransit.errors import InputError
from microtransit.service.store import Store, tokens_table

logger = logging.getLogger("microtransit.service.auth")

ROLES = ("rider", "vehicle", "operator")
TOKEN_PREFIX = "mt_"
COOKIE = "mt_token"
#: Requests a second each principal may make, and the burst above that rate.
RATE_PER_S = 50.0
BURST = 100

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

def token_hash(token: str) -> str:
    """The SHA-256 (hex) the store keeps of a token."""
    return hashlib.sha256(token.encode()).hexdigest()


@dataclass(frozen=True)
class Principal:
    """Who a valid token says the caller is."""

    token_id: int
    role: str
    vehicle: int | None = None

    @property
    def subject(self) -> str:
        """The rider's user id: the requests a rider token books are booked as it."""
        return f"rider-{self.token_id}"


class Tokens:
    """The tokens of a store (its ``tokens`` table, schema version 2 of
    :mod:`microtransit.service.store`), with a cache of those seen valid."""

    def __init__(self, store: Store, clock: Callable[[], float] = time.time) -> None:
        self.engine = store.engine
        self.table = tokens_table
        self.clock = clock
        self._cache: dict[str, tuple[Principal, float | None]] = {}
        self._any = False
        self._lock = threading.Lock()

    def add(self, role: str, *, vehicle: int | None = None, expires_at: float | None = None,
            label: str | None = None, fleet: int | None = None) -> tuple[int, str]:
        """Issue a token; returns ``(id, token)``. The token itself is not stored."""
        if role not in ROLES:
            raise InputError(f"role must be one of {', '.join(ROLES)}", field="--role")
        if role == "vehicle":
            if vehicle is None:
                raise InputError("a vehicle token names its vehicle", field="--vehicle")
            if vehicle < 0 or (fleet is not None and vehicle >= fleet):
                raise InputError(f"vehicle {vehicle} is not in the fleet"
                                 + (f" (0 to {fleet - 1})" if fleet else ""),
                                 field="--vehicle")
        elif vehicle is not None:
            raise InputError(f"a {role} token has no vehicle", field="--vehicle")
        token = TOKEN_PREFIX + secrets.token_urlsafe(32)
        with self.engine.begin() as conn:
            key = conn.execute(sa.insert(self.table).values(
                token_hash=token_hash(token), role=role, vehicle=vehicle,
                created_at=self.clock(), expires_at=expires_at, label=label),
            ).inserted_primary_key
        assert key is not None
        with self._lock:
            self._any = True
        return int(key[0]), token

    def preload(self) -> None:
        """Cache every token the store holds now, so that a token's first call is not a
        query: the guard runs on the server's event loop, where a query blocks every
        connection (1,000 vehicle tokens first seen within 5 s on PostgreSQL stalled the
        first seconds of a load test). Tokens issued later are looked up when first seen."""
        with self.engine.connect() as conn:
            rows = conn.execute(sa.select(self.table)).all()
        with self._lock:
            for row in rows:
                self._cache[str(row.token_hash)] = (
                    Principal(int(row.id), str(row.role),
                              None if row.vehicle is None else int(row.vehicle)),
                    None if row.expires_at is None else float(row.expires_at))
            self._any = self._any or bool(rows)

    def any(self) -> bool:
        """Whether the store holds a token (then every guarded route needs one)."""
        if self._any:
            return True
        with self.engine.connect() as conn:
            found = conn.execute(sa.select(self.table.c.id).limit(1)).first() is not None
        with self._lock:
            self._any = self._any or found
        return found

    def lookup(self, token: str) -> tuple[Principal | None, str]:
        """The principal of ``token``, or None and why not."""
        if not token.startswith(TOKEN_PREFIX) or not re.fullmatch(r"[A-Za-z0-9_-]{20,200}",
                                                                  token):
            return None, "malformed token"
        digest = token_hash(token)
        hit = self._cache.get(digest)
        if hit is None:
            with self.engine.connect() as conn:
                row = conn.execute(sa.select(self.table).where(
                    self.table.c.token_hash == digest)).first()
            if row is None:
                return None, "unknown token"
            principal = Principal(int(row.id), str(row.role),
                                  None if row.vehicle is None else int(row.vehicle))
            hit = (principal, None if row.expires_at is None else float(row.expires_at))
            with self._lock:
                self._cache[digest] = hit
        principal, expires = hit
        if expires is not None and self.clock() >= expires:
            return None, "expired token"
        return principal, ""


# ----- the policy ------------------------------------------------------------------------------
_REQUEST = re.compile(r"^/v1/requests/([^/]+)$")
_VEHICLE = re.compile(r"^/v1/vehicles/([^/]+)/(plan|events)$")
#: Paths anyone may read, token or not.
OPEN_PREFIXES = ("/gofs/",)
OPEN_PATHS = ("/v1/health", "/console/login")


def is_open(path: str) -> bool:
    """Whether ``path`` needs no token (the health check and the GOFS feed)."""
    return path in OPEN_PATHS or path.startswith(OPEN_PREFIXES)


RiderOf = Callable[[int], str | None]


def decide(method: str, path: str, who: Principal, rider_of: RiderOf,
           ) -> tuple[int, str] | None:
    """None if ``who`` may call ``method path``, else ``(status, reason)``.

    ``rider_of(n)``: the user id of request ``n`` (None: no such request).
    """
    if who.role == "operator":
        return None
    if path == "/v1/requests" and method == "POST":
        return None if who.role == "rider" else (403, f"a {who.role} token cannot book")
    m = _REQUEST.match(path)
    if m is not None:
        if who.role != "rider":
            return 403, f"a {who.role} token cannot read or cancel requests"
        try:
            n = int(m.group(1))
        except ValueError:
            return 404, "no such request"
        # another rider's request, or none: the same 404, so that ids are not probed
        return None if rider_of(n) == who.subject else (404, "not this rider's request")
    m = _VEHICLE.match(path)
    if m is not None:
        if who.role != "vehicle":
            return 403, f"a {who.role} token cannot act for a vehicle"
        if m.group(1) != str(who.vehicle):
            return 403, f"the token is vehicle {who.vehicle}'s"
        return None
    return 403, f"{method} {path} is for operators"


class RateLimiter:
    """A token bucket per principal: ``rate`` a second, bursts of ``burst``."""

    def __init__(self, rate: float = RATE_PER_S, burst: int = BURST,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.rate = float(rate)
        self.burst = float(burst)
        self.clock = clock
        self._buckets: dict[str, tuple[float, float]] = {}
        self._lock = threading.Lock()

    def take(self, key: str) -> float:
        """0 if ``key`` may go on now (one unit taken), else the seconds to wait."""
        now = self.clock()
        with self._lock:
            level, seen = self._buckets.get(key, (self.burst, now))
            level = min(self.burst, level + (now - seen) * self.rate)
            if level >= 1.0:
                self._buckets[key] = (level - 1.0, now)
                return 0.0
            self._buckets[key] = (level, now)
            return (1.0 - level) / self.rate


def _header(scope: Scope, name: bytes) -> str | None:
    for key, value in scope.get("headers") or []:
        if key.lower() == name:
            return bytes(value).decode("latin-1")
    return None


def bearer(scope: Scope) -> str | None:
    """The token of the ``Authorization: Bearer`` header, or of the console's cookie on a
    GET, or None."""
    auth = _header(scope, b"authorization")
    if auth is not None:
        scheme, _, value = auth.partition(" ")
        return value.strip() if scheme.lower() == "bearer" else ""
    if scope.get("method") == "GET":
        cookies = _header(scope, b"cookie") or ""
        for part in cookies.split(";"):
            name, _, value = part.strip().partition("=")
            if name == COOKIE:
                return value
    return None


async def _reply(send: Send, status: int, message: str, field: str | None = None,
                 headers: list[tuple[bytes, bytes]] | None = None) -> None:
    body = json.dumps({"error": {"status": status, "message": message,
                                 "field": field}}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()), *(headers or [])]})
    await send({"type": "http.response.body", "body": body})


class Guard:
    """ASGI middleware: the token, role, object and rate checks in front of the app.

    ``tokens``, ``rider_of`` and ``limiter`` are called for each request (they read the
    app's state); ``login_pages``: the HTML a browser gets with a 401 on such a path.
    """

    def __init__(self, app: ASGIApp, *, tokens: Callable[[], Tokens],
                 rider_of: Callable[[], RiderOf], limiter: Callable[[], RateLimiter],
                 login_pages: dict[str, str] | None = None) -> None:
        self.app = app
        self._tokens = tokens
        self._rider_of = rider_of
        self._limiter = limiter
        self.login_pages = login_pages or {}
        self.refusals: Counter[tuple[str, int]] = Counter()

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check the request, then pass it on or refuse it."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        method, path = str(scope.get("method", "GET")), str(scope.get("path", ""))
        tokens = self._tokens()
        if not tokens.any():  # no token issued yet: nothing is checked
            await self.app(scope, receive, send)
            return
        token = bearer(scope)
        who, why = (None, "a token is needed") if token is None else tokens.lookup(token)
        if who is None and not is_open(path):
            await self._refuse(send, scope, 401, f"{why}: use Authorization: Bearer TOKEN",
                               None)
            return
        if (who is None or who.role != "operator") and not await self._within_rate(
                send, scope, who):
            return
        if who is not None and not is_open(path):
            verdict = decide(method, path, who, self._rider_of())
            if verdict is not None:
                await self._refuse(send, scope, verdict[0], verdict[1], who)
                return
            scope.setdefault("state", {})["principal"] = who
            if who.role == "rider" and method == "POST" and path == "/v1/requests":
                await self._as_rider(scope, receive, send, who)
                return
        await self.app(scope, receive, send)

    async def _within_rate(self, send: Send, scope: Scope, who: Principal | None) -> bool:
        """Take one request from the caller's bucket (a token's, else the client
        address's); False, with the 429 sent, when it is empty."""
        client = scope.get("client") or ("?", 0)
        key = f"token:{who.token_id}" if who is not None else f"ip:{client[0]}"
        limiter = self._limiter()
        wait = limiter.take(key)
        if wait <= 0:
            return True
        await self._refuse(send, scope, 429, f"more than {limiter.rate:g} requests a second",
                           who, [(b"retry-after", str(max(1, math.ceil(wait))).encode())])
        return False

    async def _as_rider(self, scope: Scope, receive: Receive, send: Send,
                        who: Principal) -> None:
        """Book as the token's rider: its subject is the request's ``user_id`` (another
        user id in the body is refused)."""
        chunks = []
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunks.append(message.get("body", b""))
            if not message.get("more_body"):
                break
        raw = b"".join(chunks)
        try:
            body = json.loads(raw) if raw else None
        except ValueError:
            body = None
        if isinstance(body, dict):
            given = body.get("user_id")
            if given is not None and given != who.subject:
                await self._refuse(send, scope, 403, "a rider books as itself: user_id is "
                                   "the token's", who, field="user_id")
                return
            body["user_id"] = who.subject
            raw = json.dumps(body).encode()
        headers = [(k, v) for k, v in scope.get("headers") or [] if k.lower() != b"content-length"]
        scope = dict(scope, headers=[*headers, (b"content-length", str(len(raw)).encode())])
        sent = False

        async def replay() -> Message:
            nonlocal sent
            if sent:
                return await receive()
            sent = True
            return {"type": "http.request", "body": raw, "more_body": False}

        await self.app(scope, replay, send)

    async def _refuse(self, send: Send, scope: Scope, status: int, reason: str,
                      who: Principal | None, headers: list[tuple[bytes, bytes]] | None = None,
                      field: str | None = "Authorization") -> None:
        method, path = scope.get("method"), scope.get("path")
        client = (scope.get("client") or ("?", 0))[0]
        logger.warning("refused %s %s: %d %s (token %s, client %s)", method, path, status,
                       reason, "none" if who is None else who.token_id, client)
        self.refusals[(str(path), status)] += 1
        page = self.login_pages.get(str(path)) if status == 401 and method == "GET" else None
        if page is not None:  # a person at a browser: the form that takes a token
            body = page.encode()
            await send({"type": "http.response.start", "status": 401,
                        "headers": [(b"content-type", b"text/html; charset=utf-8"),
                                    (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
            return
        await _reply(send, status, reason, field if status in (401, 403) else None, headers)
