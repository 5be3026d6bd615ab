"""The service's durable store (docs/service.md "Store"): SQLAlchemy Core over SQLite or
PostgreSQL, versioned schema, and the journal the service state is rebuilt from.

The store keeps what came in and what was decided, in order:

- ``inputs``: every accepted request, cancellation, vehicle event and clock advance, with
  its idempotency key, the hash of its body and the reply that was sent;
- ``decisions``: every dispatch and rebalancing decision, keyed by its epoch start, with
  the plans it set (one row, so a decision and its plan changes commit together);
- ``meta``: the schema version and the scenario the service runs;
- ``tokens`` (version 2): the hashes of the access tokens, their roles and vehicles.

A restart replays ``inputs`` in order through the engine, taking each decision from
``decisions`` instead of solving again, which gives back the state bit for bit.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Engine

from microtransit.errors import InputError, MicrotransitError

#: The schema version this code writes; a store at a newer version is refused.
SCHEMA_VERSION = 2

metadata = sa.MetaData()

meta_table = sa.Table(
    "meta", metadata,
    sa.Column("key", sa.String(64), primary_key=True),
    sa.Column("value", sa.Text, nullable=False),
)

inputs_table = sa.Table(
    "inputs", metadata,
    sa.Column("seq", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("kind", sa.String(16), nullable=False),  # request | cancel | event | advance
    sa.Column("idem_key", sa.String(200), unique=True, nullable=True),
    sa.Column("body_hash", sa.String(64), nullable=False),
    sa.Column("body", sa.Text, nullable=False),  # JSON: what the engine was given
    sa.Column("status_code", sa.Integer, nullable=False),
    sa.Column("response", sa.Text, nullable=False),  # JSON: the reply sent
)

decisions_table = sa.Table(
    "decisions", metadata,
    sa.Column("kind", sa.String(16), primary_key=True),  # dispatch | rebalance
    sa.Column("t_epoch", sa.Float, primary_key=True),
    sa.Column("payload", sa.Text, nullable=False),  # JSON
)


#: Access tokens (version 2; :mod:`microtransit.service.auth`): only a token's SHA-256 is
#: kept, with its role, its vehicle (vehicle tokens) and when it expires (POSIX seconds).
tokens_table = sa.Table(
    "tokens", metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("token_hash", sa.String(64), unique=True, nullable=False),
    sa.Column("role", sa.String(16), nullable=False),  # rider | vehicle | operator
    sa.Column("vehicle", sa.Integer, nullable=True),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("expires_at", sa.Float, nullable=True),  # None: never
    sa.Column("label", sa.String(200), nullable=True),
)


def _create_v1(conn: Connection) -> None:
    metadata.create_all(conn, tables=[inputs_table, decisions_table])


def _create_v2(conn: Connection) -> None:
    metadata.create_all(conn, tables=[tokens_table])


#: ``(version, upgrade)``: ``upgrade`` takes a store at ``version - 1`` to ``version``,
#: inside the transaction that records the new version. Append, never edit.
MIGRATIONS: list[tuple[int, Callable[[Connection], None]]] = [(1, _create_v1),
                                                                (2, _create_v2)]


@dataclass(frozen=True)
class Input:
    """One journal row, in the order it was accepted."""

    seq: int
    kind: str
    body: dict[str, Any]
    status_code: int
    response: dict[str, Any]


def body_hash(body: dict[str, Any]) -> str:
    """The SHA-256 of ``body`` as canonical JSON: an idempotency key's reuse with another
    body is told apart by it."""
    text = json.dumps(body, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def input_row(kind: str, body: dict[str, Any], *, status_code: int,
              response: dict[str, Any], idem_key: str | None = None,
              request_hash: str | None = None) -> dict[str, Any]:
    """One ``inputs`` row (:meth:`Store.append`)."""
    return {"kind": kind, "idem_key": idem_key,
            "body_hash": request_hash or body_hash(body),
            "body": json.dumps(body, sort_keys=True), "status_code": status_code,
            "response": json.dumps(response, sort_keys=True)}


def sqlite_url(directory: str | Path) -> str:
    """The default store: ``service.sqlite`` in the service directory."""
    return f"sqlite:///{Path(directory).expanduser().resolve() / 'service.sqlite'}"


#: ``PRAGMA synchronous`` of a SQLite store (``serve --sqlite-synchronous``): ``full``
#: (the default) syncs the journal to the disk at every commit, so an acknowledged input
#: survives a crash of the machine; ``normal`` (in WAL mode) syncs only at checkpoints, so
#: it survives a crash of the process (``kill -9``, what tests/service/test_kill.py
#: checks) but the last commits before a power loss or an OS crash may be lost.
SQLITE_SYNCHRONOUS = ("full", "normal")


def _sqlite_pragmas(synchronous: str) -> Callable[[Any, Any], None]:
    def set_pragmas(dbapi_conn: Any, _record: Any) -> None:
        # WAL: readers do not block the writer; synchronous: when a commit is on disk (the
        # reply is sent only after the commit returns)
        cur = dbapi_conn.cursor()
        cur.execute("PRAGMA journal_mode=WAL")
        cur.execute(f"PRAGMA synchronous={synchronous.upper()}")
        cur.close()

    return set_pragmas


class Store:
    """The journal and decisions of one service, at ``url`` (``sqlite:///PATH`` or
    ``postgresql://...``); opening it creates or migrates the schema. ``synchronous``:
    a SQLite store's :data:`SQLITE_SYNCHRONOUS` (PostgreSQL commits durably as it is
    configured)."""

    def __init__(self, url: str, *, synchronous: str = "full") -> None:
        self.url = url
        if synchronous not in SQLITE_SYNCHRONOUS:
            raise InputError(f"unknown synchronous {synchronous!r}: "
                             f"{' or '.join(SQLITE_SYNCHRONOUS)}", field="--sqlite-synchronous")
        try:
            if url.startswith("sqlite"):
                path = url.split("///", 1)[-1]
                if path and path != ":memory:":
                    Path(path).parent.mkdir(parents=True, exist_ok=True)
                self.engine: Engine = sa.create_engine(url)
                sa.event.listen(self.engine, "connect", _sqlite_pragmas(synchronous))
            elif url.startswith("postgresql"):
                if url.startswith("postgresql://"):  # psycopg 3, the maintained driver
                    url = "postgresql+psycopg://" + url[len("postgresql://"):]
                try:
                    self.engine = sa.create_engine(url, pool_pre_ping=True)
                except ModuleNotFoundError as exc:
                    raise InputError(f"a PostgreSQL store needs its driver ({exc.name}): pip "
                                     "install 'microtransit[postgres]'", field="--db") from None
            else:
                raise InputError(f"unsupported store URL {url!r}: use sqlite:///PATH or "
                                 "postgresql://...", field="--db")
            self.version = self.migrate()
        except sa.exc.SQLAlchemyError as exc:
            raise MicrotransitError(f"cannot open the store {url}: {exc}") from exc

    # ----- schema -----------------------------------------------------------------------
    def migrate(self) -> int:
        """Bring the schema to :data:`SCHEMA_VERSION`, one migration per transaction;
        returns the version. A store written by a newer release is refused."""
        with self.engine.begin() as conn:
            metadata.create_all(conn, tables=[meta_table])
        version = self.schema_version()
        if version > SCHEMA_VERSION:
            raise MicrotransitError(
                f"the store {self.url} has schema version {version}, newer than this "
                f"release's {SCHEMA_VERSION}: upgrade microtransit")
        for target, upgrade in MIGRATIONS:
            if target <= version:
                continue
            with self.engine.begin() as conn:
                upgrade(conn)
                self._set_meta(conn, "schema_version", str(target))
            version = target
        return version

    def schema_version(self) -> int:
        """The version recorded in the store (0: a new store)."""
        value = self.get_meta("schema_version")
        return 0 if value is None else int(value)

    def get_meta(self, key: str) -> str | None:
        """A ``meta`` value, or None."""
        with self.engine.connect() as conn:
            row = conn.execute(sa.select(meta_table.c.value)
                               .where(meta_table.c.key == key)).first()
        return None if row is None else str(row[0])

    def set_meta(self, key: str, value: str) -> None:
        """Set a ``meta`` value (its own transaction)."""
        with self.engine.begin() as conn:
            self._set_meta(conn, key, value)

    @staticmethod
    def _set_meta(conn: Connection, key: str, value: str) -> None:
        conn.execute(sa.delete(meta_table).where(meta_table.c.key == key))
        conn.execute(sa.insert(meta_table).values(key=key, value=value))

    # ----- the journal ------------------------------------------------------------------
    @contextmanager
    def transaction(self) -> Iterator[Connection]:
        """One transaction: committed when the block ends, rolled back if it raises."""
        with self.engine.begin() as conn:
            yield conn

    def append(self, kind: str, body: dict[str, Any], *, status_code: int,
               response: dict[str, Any], idem_key: str | None = None,
               request_hash: str | None = None, conn: Connection | None = None) -> int:
        """Journal an accepted input and the reply to it; returns its sequence number.
        ``request_hash``: the hash of the body as the client sent it (the one an
        idempotency key is checked against), by default that of ``body``."""
        values = input_row(kind, body, status_code=status_code, response=response,
                           idem_key=idem_key, request_hash=request_hash)
        if conn is None:
            with self.engine.begin() as own:
                return self._insert(own, values)
        return self._insert(conn, values)

    def append_many(self, rows: list[dict[str, Any]]) -> None:
        """Journal several inputs (:func:`input_row`) in one transaction, in this order:
        all of them, or none if it fails."""
        with self.engine.begin() as conn:
            if len(rows) == 1:
                self._insert(conn, rows[0])
            else:  # one statement run for each row, in order (the sequence numbers too)
                conn.execute(sa.insert(inputs_table), rows)

    @staticmethod
    def _insert(conn: Connection, values: dict[str, Any]) -> int:
        key = conn.execute(sa.insert(inputs_table).values(**values)).inserted_primary_key
        assert key is not None
        return int(key[0])

    def by_key(self, idem_key: str) -> tuple[str, int, dict[str, Any]] | None:
        """``(body_hash, status_code, response)`` of the input with this key, or None."""
        with self.engine.connect() as conn:
            row = conn.execute(
                sa.select(inputs_table.c.body_hash, inputs_table.c.status_code,
                          inputs_table.c.response)
                .where(inputs_table.c.idem_key == idem_key)).first()
        if row is None:
            return None
        return str(row[0]), int(row[1]), json.loads(row[2])

    def inputs(self) -> list[Input]:
        """Every journalled input, in the order it was accepted."""
        with self.engine.connect() as conn:
            rows = conn.execute(sa.select(inputs_table).order_by(inputs_table.c.seq)).all()
        return [Input(int(r.seq), str(r.kind), json.loads(r.body), int(r.status_code),
                      json.loads(r.response)) for r in rows]

    # ----- decisions --------------------------------------------------------------------
    def record_decision(self, kind: str, t_epoch: float, payload: dict[str, Any]) -> None:
        """Commit one decision (before the engine applies it)."""
        with self.engine.begin() as conn:
            conn.execute(sa.delete(decisions_table).where(
                (decisions_table.c.kind == kind) & (decisions_table.c.t_epoch == t_epoch)))
            conn.execute(sa.insert(decisions_table).values(
                kind=kind, t_epoch=t_epoch, payload=json.dumps(payload, sort_keys=True)))

    def decisions(self, kind: str) -> dict[float, dict[str, Any]]:
        """Every recorded decision of ``kind``, by epoch start."""
        with self.engine.connect() as conn:
            rows = conn.execute(sa.select(decisions_table.c.t_epoch, decisions_table.c.payload)
                                .where(decisions_table.c.kind == kind)).all()
        return {float(t): json.loads(p) for t, p in rows}

    def close(self) -> None:
        """Release the connections."""
        self.engine.dispose()
