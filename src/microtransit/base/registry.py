"""Components chosen by name: the dispatchers and rebalancers a scenario can name.

A :class:`Registry` maps a name to a factory ``factory(scenario) -> component``. The
built-in entries are written as ``"module:function"`` and imported on first use, so the
settings (which check a scenario's ``dispatcher`` and ``rebalancer`` against these
registries) load no dispatcher, solver or rebalancer. A new component is one decorated
function (``microtransit.dispatch.registry.register_dispatcher``,
``microtransit.control.registry.register_rebalancer``); nothing else is edited
(docs/dispatch.md "Writing your own dispatcher").
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from typing import Any, Generic, TypeVar

from microtransit.errors import InputError

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])


class Registry(Generic[T]):
    """Names -> factories of one kind of component, in registration order.

    Parameters
    ----------
    kind
        What is registered (``"dispatcher"``): the setting that names one, in errors.
    builtin
        The shipped entries, ``name -> "module:function"`` (imported on first use).
    """

    def __init__(self, kind: str, builtin: Mapping[str, str]) -> None:
        self.kind = kind
        self._entries: dict[str, str | Callable[[Any], T]] = dict(builtin)

    def register(self, name: str) -> Callable[[F], F]:
        """Decorator: register ``factory(scenario) -> component`` under ``name``.

        Raises
        ------
        ValueError
            If ``name`` is empty or already registered.
        """
        if not isinstance(name, str) or not name:
            raise ValueError(f"a {self.kind} name must be a non-empty string, got {name!r}")
        if name in self._entries:
            raise ValueError(f"{self.kind} {name!r} is already registered")

        def add(factory: F) -> F:
            self._entries[name] = factory
            return factory

        return add

    def unregister(self, name: str) -> None:
        """Remove ``name`` (a test's own component, say); unknown names are an error."""
        self.factory(name)  # raises for an unknown name
        del self._entries[name]

    def __contains__(self, name: object) -> bool:
        return name in self._entries

    def __iter__(self) -> Iterator[str]:
        return iter(tuple(self._entries))

    def __len__(self) -> int:
        return len(self._entries)

    def factory(self, name: str) -> Callable[[Any], T]:
        """The factory registered under ``name``.

        Raises
        ------
        InputError
            If no component of this kind has that name (the message lists the known ones).
        """
        entry = self._entries.get(name)
        if entry is None:
            known = ", ".join(f'"{n}"' for n in self._entries)
            raise InputError(f"unknown {self.kind} {name!r}: expected one of {known}",
                             field=self.kind)
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            entry = getattr(importlib.import_module(module), attr)
            self._entries[name] = entry
        return entry

    def make(self, name: str, scenario: Any) -> T:
        """The component ``name`` built for ``scenario``."""
        return self.factory(name)(scenario)


#: The dispatchers a scenario's ``dispatcher`` can name (docs/dispatch.md).
DISPATCHERS: Registry[Any] = Registry("dispatcher", {
    "cg": "microtransit.dispatch.registry:column_generation",
    "insertion": "microtransit.dispatch.registry:insertion",
})

#: The rebalancers a scenario's ``rebalancer`` can name (docs/rebalancing.md).
REBALANCERS: Registry[Any] = Registry("rebalancer", {
    "mpc": "microtransit.control.registry:mpc",
})
