"""The one cache class of gsv's graphs: a bounded, thread-safe LRU mapping."""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Hashable
from typing import Generic, TypeVar

__all__ = ["CACHE_SIZE", "LRUCache"]

#: Entries each per-GSV cache keeps (path lists, constant results, checked joint covariances),
#: least recently used forgotten first. A cache entry is a few hundred bytes plus its paths.
CACHE_SIZE = 4096


K = TypeVar("K", bound=Hashable)


V = TypeVar("V")


class LRUCache(Generic[K, V]):
    """A bounded mapping that forgets its least recently used entry beyond ``maxsize``.

    Concurrent queries may share it. Writes hold the cache's own lock (an insertion and the
    evictions it causes are one step for every other writer). A read takes no lock: it is two
    operations of the C-implemented ``OrderedDict`` (a lookup, then moving the entry to the
    recent end), each atomic under the GIL; an entry another thread evicts between the two is
    still a right answer. This is the one cache class of gsv: path lists, constant results and
    joint-covariance checks all use it."""

    __slots__ = ("_data", "_lock", "maxsize")

    def __init__(self, maxsize: int = CACHE_SIZE) -> None:
        self.maxsize = maxsize
        self._data: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K, default: V | None = None) -> V | None:
        data = self._data
        try:
            value = data[key]
        except KeyError:
            return default
        try:  # noqa: SIM105 (contextlib.suppress costs a context manager on every hit)
            data.move_to_end(key)
        except KeyError:  # evicted by another thread in between: the value is still right
            pass
        return value

    def __setitem__(self, key: K, value: V) -> None:
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()


