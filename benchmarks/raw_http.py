"""A lean HTTP/1.1 client for the load benchmarks: keep-alive connections over asyncio
streams, one request at a time on each, every answer read whole and returned for the
caller to check. httpx costs about 4 ms of CPU a call (docs/service.md "Load"): at 220
calls a second that is a core of its own; this costs a small fraction of it.

It speaks only what ``microtransit serve`` (uvicorn) answers: a status line, headers and a
``Content-Length`` body (or a chunked one), on 127.0.0.1.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any


class HTTPError(Exception):
    """A call that got no complete answer (refused, reset, timed out, malformed)."""


class Response:
    """A status code and the body; :meth:`json` parses it."""

    __slots__ = ("body", "status_code")

    def __init__(self, status_code: int, body: bytes) -> None:
        self.status_code = status_code
        self.body = body

    def json(self) -> Any:
        """The body as JSON."""
        return json.loads(self.body)


class RawClient:
    """At most ``connections`` keep-alive connections to ``host:port``; ``timeout`` bounds
    each call (connecting, sending and reading the whole answer)."""

    def __init__(self, host: str, port: int, *, connections: int = 64,
                 timeout: float = 60.0) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self._idle: list[tuple[asyncio.StreamReader, asyncio.StreamWriter]] = []
        self._slots = asyncio.Semaphore(connections)
        self._open: set[asyncio.StreamWriter] = set()
        self._prefix = f"Host: {host}:{port}\r\nConnection: keep-alive\r\n".encode()

    async def post(self, path: str, *, json_body: Any, headers: dict[str, str]) -> Response:
        """``POST path`` with a JSON body."""
        return await self.request("POST", path, json.dumps(json_body).encode(), headers)

    async def get(self, path: str, headers: dict[str, str] | None = None) -> Response:
        """``GET path``."""
        return await self.request("GET", path, None, headers or {})

    def slot(self) -> asyncio.Semaphore:
        """Held while a call has a connection: ``async with client.slot(): await
        client.send(...)`` (the time waiting for it is the client's own queue)."""
        return self._slots

    async def request(self, method: str, path: str, body: bytes | None,
                      headers: dict[str, str]) -> Response:
        """One call (waiting for a free connection first)."""
        async with self._slots:
            return await self.send(method, path, body, headers)

    async def send(self, method: str, path: str, body: bytes | None,
                   headers: dict[str, str]) -> Response:
        """One call, by a caller holding :meth:`slot`, on an idle connection or a new one;
        raises :class:`HTTPError` when it gets no whole answer within the timeout."""
        try:
            return await asyncio.wait_for(self._call(method, path, body, headers),
                                          self.timeout)
        except (TimeoutError, OSError, asyncio.IncompleteReadError, ValueError) as exc:
            raise HTTPError(f"{type(exc).__name__}: {exc}") from exc

    async def _call(self, method: str, path: str, body: bytes | None,
                    headers: dict[str, str]) -> Response:
        while self._idle:  # uvicorn closes a connection idle for 5 s: skip those
            reader, writer = self._idle.pop()
            if not reader.at_eof():
                try:
                    return await self._exchange(reader, writer, method, path, body, headers)
                except asyncio.IncompleteReadError as exc:
                    if exc.partial:
                        raise
                    # closed as it went idle, before reading this request: a new one
            self._open.discard(writer)
            writer.close()
        reader, writer = await asyncio.open_connection(self.host, self.port)
        self._open.add(writer)
        return await self._exchange(reader, writer, method, path, body, headers)

    async def _exchange(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                        method: str, path: str, body: bytes | None,
                        headers: dict[str, str]) -> Response:
        ok = False
        try:
            head = [f"{method} {path} HTTP/1.1\r\n".encode(), self._prefix]
            head += [f"{k}: {v}\r\n".encode() for k, v in headers.items()]
            if body is not None:
                head.append(b"Content-Type: application/json\r\n")
                head.append(f"Content-Length: {len(body)}\r\n".encode())
            head.append(b"\r\n")
            writer.write(b"".join(head) + (body or b""))
            raw = await reader.readuntil(b"\r\n\r\n")
            lines = raw.decode("latin-1").split("\r\n")
            parts = lines[0].split(" ", 2)
            if len(parts) < 2 or not parts[0].startswith("HTTP/1."):
                raise ValueError(f"not an HTTP answer: {lines[0]!r}")
            status = int(parts[1])
            length, chunked, close = None, False, False
            for line in lines[1:]:
                name, _, value = line.partition(":")
                name = name.strip().lower()
                if name == "content-length":
                    length = int(value)
                elif name == "transfer-encoding":
                    chunked = "chunked" in value.lower()
                elif name == "connection":
                    close = value.strip().lower() == "close"
            if chunked:
                data = bytearray()
                while True:
                    size = int((await reader.readuntil(b"\r\n")).split(b";")[0], 16)
                    chunk = await reader.readexactly(size + 2)
                    if size == 0:
                        break
                    data += chunk[:-2]
                content = bytes(data)
            elif length is not None:
                content = await reader.readexactly(length)
            else:
                raise ValueError("an answer without Content-Length")
            ok = not close
            return Response(status, content)
        finally:
            if ok:
                self._idle.append((reader, writer))
            else:
                self._open.discard(writer)
                writer.close()

    async def aclose(self) -> None:
        """Close every connection."""
        for writer in list(self._open):
            writer.close()
        self._open.clear()
        self._idle.clear()
