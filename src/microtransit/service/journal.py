"""The service's journal writes, one input at a time or in groups (``serve --commit``,
docs/service.md "Store").

Every input is applied to the service's state under its lock, then journalled, and
answered only once the store has committed it. With ``commit = "each"`` (the default)
the commit is made under the lock, so calls are serialized through the store's commit
(a PostgreSQL round trip and WAL flush, an fsync on SQLite). With ``commit = "group"``
the call leaves the lock first and waits: the first waiter finding no commit under way
becomes the leader and commits every input queued so far in one transaction, in the
order the service applied them (the queue is filled under the service's locks), while
the next calls queue behind it; each call is answered once the commit holding its input
has returned. So the journal's order is the order of application, and a restart, which
re-applies the journal in order, rebuilds the same state.

A failed commit fails its whole group and every input applied after it (their replies
were computed on a state holding the failed ones): each of those calls gets a
:class:`CommitError` (503), and the service's state is rebuilt from the store before
any other input is applied, so it holds nothing the store does not.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

from microtransit.errors import MicrotransitError
from microtransit.service.store import Store

logger = logging.getLogger("microtransit")

#: ``commit``: ``each`` (each input committed alone, under the service's lock) or
#: ``group`` (the inputs of concurrent calls committed together, outside it).
COMMITS = ("each", "group")


class CommitError(MicrotransitError):
    """The store did not take an input: its commit failed, or one before it did. Nothing
    of it was kept (HTTP 503: the client may retry)."""


@dataclass(eq=False)
class Pending:
    """One applied input waiting for its commit: the journal row, its idempotency key,
    the reply to send once it is committed, and how its commit went."""

    values: dict[str, Any]
    key: str | None
    reply: tuple[int, dict[str, Any]]
    done: bool = False
    error: BaseException | None = None


class Journal:
    """The queue of applied inputs and their commits.

    Parameters
    ----------
    store
        Where the inputs are committed (:meth:`Store.append_many`).
    exclusive
        The service's locks (a context manager): every :meth:`add` is called under one
        of them; a failed commit takes them all to fail what was applied after and to
        ``rebuild``.
    rebuild
        Rebuilds the service's state from the store (called under ``lock``).
    """

    def __init__(self, store: Store, exclusive: Callable[[], AbstractContextManager[Any]],
                 rebuild: Callable[[], None]) -> None:
        self.store = store
        self.exclusive = exclusive
        self.rebuild = rebuild
        self._cv = threading.Condition(threading.Lock())
        self._queue: list[Pending] = []
        self._keys: dict[str, Pending] = {}  # idempotency keys queued, not yet committed
        self._committing = False
        #: how many commits were made, and how many inputs they held (for measurements)
        self.commits = 0
        self.committed = 0

    def add(self, values: dict[str, Any], key: str | None,
            reply: tuple[int, dict[str, Any]]) -> Pending:
        """Queue an input just applied (under the service's lock); :meth:`wait` for it."""
        pending = Pending(values, key, reply)
        with self._cv:
            self._queue.append(pending)
            if key is not None:
                self._keys[key] = pending
        return pending

    def queued(self, key: str) -> Pending | None:
        """The input queued with this idempotency key and not yet committed, or None."""
        return self._keys.get(key)

    def wait(self, pending: Pending) -> None:
        """Return once ``pending`` is committed; raise :class:`CommitError` if its commit
        (or an earlier one) failed. Never call it holding the service's lock with
        ``commit = "group"``: a failed commit needs that lock."""
        with self._cv:
            while not pending.done:
                if not self._committing:  # lead: commit everything queued so far
                    batch, self._queue = self._queue, []
                    self._committing = True
                    break
                self._cv.wait()
            else:
                if pending.error is not None:
                    raise CommitError(f"the store did not take this input: {pending.error}"
                                      ) from pending.error
                return
        try:
            self.store.append_many([p.values for p in batch])
        except Exception as exc:
            self._fail(batch, exc)
            raise CommitError(f"the store did not take this input: {exc}") from exc
        with self._cv:
            for p in batch:
                p.done = True
                if p.key is not None:
                    self._keys.pop(p.key, None)
            self.commits += 1
            self.committed += len(batch)
            self._committing = False
            self._cv.notify_all()

    def drain(self) -> None:
        """Commit every input queued and wait for a commit under way (the service is
        stopping: nothing new is applied)."""
        while True:
            with self._cv:
                while self._committing:
                    self._cv.wait()
                if not self._queue:
                    return
                last = self._queue[-1]
            try:
                self.wait(last)  # leads the commit of everything queued, in order
            except CommitError:
                return  # failed and rebuilt: nothing is queued any more

    def _fail(self, batch: list[Pending], exc: BaseException) -> None:
        """Fail ``batch`` and everything queued after it, then rebuild the state."""
        logger.exception("store: journal write failed; rebuilding the state from it")
        with self.exclusive():  # nothing is applied meanwhile
            with self._cv:
                failed = batch + self._queue
                self._queue = []
                for p in failed:
                    p.done, p.error = True, exc
                    if p.key is not None:
                        self._keys.pop(p.key, None)
                self._committing = False
                self._cv.notify_all()
            self.rebuild()
