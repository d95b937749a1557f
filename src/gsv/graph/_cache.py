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

    Every operation holds the cache's own lock, so concurrent queries may share it (an
    ``OrderedDict`` reordered by two threads at once is not safe). This is the one cache class of
    gsv: path lists, constant results and joint-covariance checks all use it."""

    __slots__ = ("_data", "_lock", "maxsize")

    def __init__(self, maxsize: int = CACHE_SIZE) -> None:
        self.maxsize = maxsize
        self._data: OrderedDict[K, V] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: K, default: V | None = None) -> V | None:
        with self._lock:
            try:
                value = self._data[key]
            except KeyError:
                return default
            self._data.move_to_end(key)
            return value

    def __setitem__(self, key: K, value: V) -> None:
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)

    def __contains__(self, key: object) -> bool:
        with self._lock:
            return key in self._data

    def __len__(self) -> int:
        return len(self._data)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()


