"""Tables keyed by what a sender chooses (its address, its ids, a text's id), kept to a bound.

Anyone who can send a datagram chooses its source address and the ids in its frames, so a table
that gains an entry per new key would grow as long as someone keeps inventing keys. These keep
at most `bound` entries and drop the least recently seen first: a sender still speaking keeps
its entry; one that stopped long ago is forgotten (and, if it comes back, is new again).
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Hashable, Iterator
from typing import Generic, TypeVar

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class RecentKeys(Generic[K]):
    """A set of at most `bound` keys; `dropped` counts the keys forgotten to keep the bound."""

    def __init__(self, bound: int) -> None:
        if bound < 1:
            raise ValueError(f"bound must be at least 1, got {bound}")
        self.bound = bound
        self.dropped = 0
        self._keys: OrderedDict[K, None] = OrderedDict()

    def add(self, key: K) -> bool:
        """Note `key` as seen now; True if it was not in the table (it is new)."""
        if key in self._keys:
            self._keys.move_to_end(key)
            return False
        self._keys[key] = None
        if len(self._keys) > self.bound:
            self._keys.popitem(last=False)
            self.dropped += 1
        return True

    def __contains__(self, key: object) -> bool:
        return key in self._keys

    def __len__(self) -> int:
        return len(self._keys)

    def __iter__(self) -> Iterator[K]:
        return iter(self._keys)


class RecentMap(Generic[K, V]):
    """A mapping of at most `bound` entries; setting or reading an entry makes it the newest."""

    def __init__(self, bound: int) -> None:
        if bound < 1:
            raise ValueError(f"bound must be at least 1, got {bound}")
        self.bound = bound
        self.dropped = 0
        self._items: OrderedDict[K, V] = OrderedDict()

    def get(self, key: K) -> V | None:
        value = self._items.get(key)
        if value is not None:
            self._items.move_to_end(key)
        return value

    def __setitem__(self, key: K, value: V) -> None:
        self._items[key] = value
        self._items.move_to_end(key)
        if len(self._items) > self.bound:
            self._items.popitem(last=False)
            self.dropped += 1

    def pop(self, key: K) -> V | None:
        return self._items.pop(key, None)

    def __contains__(self, key: object) -> bool:
        return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def keys(self) -> list[K]:
        """The keys, oldest first."""
        return list(self._items)
