"""What a process derives from one law object and uses again: the rendered package, the closed
loop of a case. Keyed by the law's identity (a law is immutable, and deriving it again is what
these spare), with the law kept beside its value so that its ``id`` is not reused while the entry
lives; the least recently used entries go past ``keep``."""

from __future__ import annotations

import collections
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class PerLaw(Generic[V]):
    """A small per-process memo of values made from a law object and a key."""

    def __init__(self, keep: int) -> None:
        self.keep = keep
        self._entries: collections.OrderedDict[tuple[int, Hashable], tuple[object, V]] = collections.OrderedDict()

    def get(self, law: object, key: Hashable, make: Callable[[], V]) -> V:
        """The value for ``(law, key)``, made by ``make()`` the first time."""
        k = (id(law), key)
        hit = self._entries.get(k)
        if hit is not None and hit[0] is law:
            self._entries.move_to_end(k)
            return hit[1]
        value = make()
        self._entries[k] = (law, value)
        while len(self._entries) > self.keep:
            self._entries.popitem(last=False)
        return value

    def clear(self) -> None:
        self._entries.clear()
