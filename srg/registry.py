"""The one registry idiom of srg.

Tasks, simulators, depth providers, grasp detectors, augmentations and variants are each a
`Registry`: `names()` lists what is registered, `get(name)` returns it, and an unknown name is an
error that lists the valid ones. Entries may be registered lazily (a factory that imports a heavy
module only when the entry is used), so `names()` never imports a physics engine.
"""

from __future__ import annotations

from typing import Callable, Generic, TypeVar

T = TypeVar("T")


class UnknownNameError(KeyError):
    """An unknown registry name; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would wrap the message in quotes
        return str(self.args[0])


def check_choice(value: str, choices, option: str, error: type[Exception] = ValueError) -> str:
    """`value` if it is one of `choices` (a fixed set, not a registry), else `error` naming the
    option and the valid values."""
    if value not in choices:
        raise error(f"{option} must be one of {', '.join(choices)}, got {value!r}")
    return value


class Registry(Generic[T]):
    def __init__(self, kind: str):
        self.kind = kind
        self._factories: dict[str, Callable[[], T]] = {}
        self._cache: dict[str, T] = {}

    def register(self, name: str, obj: T | None = None):
        """Register `obj` under `name`; used bare as a decorator when `obj` is omitted."""
        if obj is None:
            def decorator(o: T) -> T:
                self.register(name, o)
                return o
            return decorator
        self._check_new(name)
        self._factories[name] = lambda: obj
        return obj

    def register_lazy(self, name: str, factory: Callable[[], T]) -> None:
        """Register an entry whose value is built by `factory` on first `get`."""
        self._check_new(name)
        self._factories[name] = factory

    def names(self) -> list[str]:
        return list(self._factories)

    def get(self, name: str) -> T:
        if name not in self._factories:
            valid = ", ".join(self.names()) or "(none registered)"
            raise UnknownNameError(f"unknown {self.kind} {name!r}; valid {self.kind}s: {valid}")
        if name not in self._cache:
            self._cache[name] = self._factories[name]()
        return self._cache[name]

    def __contains__(self, name: object) -> bool:
        return name in self._factories

    def _check_new(self, name: str) -> None:
        if name in self._factories:
            raise ValueError(f"{self.kind} {name!r} is already registered")
