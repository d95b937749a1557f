"""An in-process network with deterministic, seeded faults, for tests and experiments.

``net = MemoryNetwork(seed, loss=0.1, duplicate=0.05, reorder=0.2, delay=5)`` makes transports
(``net.transport("rover")``) that deliver to each other when the test says so:
:meth:`MemoryNetwork.step` advances the network's clock by one tick and delivers what is due.
Each published message, for each matching subscription, is lost with probability ``loss``,
sent twice with probability ``duplicate``, and delayed (so overtaken: reordered) by up to
``delay`` ticks with probability ``reorder``. Queries are answered at once (the queryable's
handler runs in the asking thread), each reply lost with probability ``reply_loss`` (default
``loss``). :meth:`partition` cuts two endpoints apart (publications and queries both) until
:meth:`heal`. A closed transport (a crashed or restarted deployment) loses what was in flight
to it. The same seed and the same calls give the same run.
"""

from __future__ import annotations

import heapq
import itertools
import random
import threading
from collections.abc import Callable
from dataclasses import dataclass

from ._transport import Handler, Reply, Subscription, Transport, TransportError, key_matches

__all__ = ["MemoryNetwork", "MemoryTransport"]


@dataclass
class _Sub(Subscription):
    transport: MemoryTransport
    pattern: str
    callback: Callable[[str, bytes], None]
    open: bool = True

    def close(self) -> None:
        self.open = False


@dataclass
class _Served(Subscription):
    transport: MemoryTransport
    pattern: str
    handler: Handler
    open: bool = True

    def close(self) -> None:
        self.open = False


class MemoryNetwork:
    """Transports in one process, with seeded faults (module docstring)."""

    def __init__(self, seed: int = 0, *, loss: float = 0.0, duplicate: float = 0.0,
                 reorder: float = 0.0, delay: int = 0, reply_loss: float | None = None) -> None:
        for what, p in (("loss", loss), ("duplicate", duplicate), ("reorder", reorder)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{what} is a probability in [0, 1]; got {p!r}")
        self.rng = random.Random(seed)
        self.loss, self.duplicate, self.reorder, self.delay = loss, duplicate, reorder, delay
        self.reply_loss = loss if reply_loss is None else reply_loss
        self.now = 0
        self._lock = threading.RLock()
        self._subs: list[_Sub] = []
        self._served: list[_Served] = []
        self._cut: set[frozenset[str]] = set()
        self._flight: list[tuple[int, int, _Sub, str, bytes]] = []
        self._order = itertools.count()
        #: counters: published, delivered, lost, duplicated, delayed, replies, replies_lost
        self.counts: dict[str, int] = dict.fromkeys(
            ("published", "delivered", "lost", "duplicated", "delayed", "replies",
             "replies_lost", "cut"), 0)

    def transport(self, endpoint: str) -> MemoryTransport:
        """A new transport at ``endpoint`` (a name: what :meth:`partition` cuts)."""
        return MemoryTransport(self, endpoint)

    def faults(self, *, loss: float = 0.0, duplicate: float = 0.0, reorder: float = 0.0,
               reply_loss: float | None = None) -> None:
        """Change the fault rates (e.g. to none, to let a run converge)."""
        self.loss, self.duplicate, self.reorder = loss, duplicate, reorder
        self.reply_loss = loss if reply_loss is None else reply_loss

    def partition(self, a: str, b: str) -> None:
        """Cut endpoints ``a`` and ``b`` apart (both directions)."""
        self._cut.add(frozenset((a, b)))

    def heal(self) -> None:
        """Join every cut."""
        self._cut.clear()

    @property
    def in_flight(self) -> int:
        return len(self._flight)

    def _apart(self, a: str, b: str) -> bool:
        return frozenset((a, b)) in self._cut

    def _send(self, sender: MemoryTransport, key: str, payload: bytes) -> None:
        rng = self.rng
        with self._lock:
            self.counts["published"] += 1
            for sub in self._subs:
                if not sub.open or not key_matches(sub.pattern, key):
                    continue
                if self._apart(sender.endpoint, sub.transport.endpoint):
                    self.counts["cut"] += 1
                    continue
                if rng.random() < self.loss:
                    self.counts["lost"] += 1
                    continue
                copies = 2 if rng.random() < self.duplicate else 1
                self.counts["duplicated"] += copies - 1
                for _ in range(copies):
                    due = self.now
                    if self.delay and rng.random() < self.reorder:
                        due += rng.randint(1, self.delay)
                        self.counts["delayed"] += 1
                    heapq.heappush(self._flight, (due, next(self._order), sub, key, payload))

    def step(self, ticks: int = 1) -> int:
        """Advance the clock by ``ticks`` and deliver what is due (in due order); returns
        how many were delivered. Callbacks run in this thread."""
        delivered = 0
        for _ in range(ticks):
            while True:
                with self._lock:
                    if not self._flight or self._flight[0][0] > self.now:
                        break
                    _, _, sub, key, payload = heapq.heappop(self._flight)
                if sub.open and not sub.transport.closed:
                    sub.callback(key, payload)
                    delivered += 1
                    self.counts["delivered"] += 1
            self.now += 1
        return delivered

    def drain(self, max_ticks: int = 10_000) -> int:
        """Step until nothing is in flight (at most ``max_ticks``)."""
        delivered = 0
        for _ in range(max_ticks):
            if not self._flight:
                break
            delivered += self.step()
        return delivered

    def _ask(self, asker: MemoryTransport, key: str, parameters: dict[str, str]) -> list[Reply]:
        with self._lock:
            targets = [s for s in self._served
                       if s.open and not s.transport.closed and key_matches(s.pattern, key)
                       and not self._apart(asker.endpoint, s.transport.endpoint)]
        out: list[Reply] = []
        for s in targets:
            for reply in s.handler(key, dict(parameters)):
                with self._lock:
                    self.counts["replies"] += 1
                    if self.rng.random() < self.reply_loss:
                        self.counts["replies_lost"] += 1
                        continue
                out.append(reply)
        return out


class MemoryTransport(Transport):
    """One endpoint of a :class:`MemoryNetwork`."""

    def __init__(self, network: MemoryNetwork, endpoint: str) -> None:
        self.network = network
        self.endpoint = endpoint
        self.closed = False

    def _check(self) -> None:
        if self.closed:
            raise TransportError(f"memory transport {self.endpoint!r} is closed")

    def publish(self, key: str, payload: bytes) -> None:
        self._check()
        self.network._send(self, key, bytes(payload))

    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> Subscription:
        self._check()
        sub = _Sub(self, pattern, callback)
        with self.network._lock:
            self.network._subs.append(sub)
        return sub

    def serve(self, pattern: str, handler: Handler) -> Subscription:
        self._check()
        served = _Served(self, pattern, handler)
        with self.network._lock:
            self.network._served.append(served)
        return served

    def query(self, key: str, parameters: dict[str, str], timeout: float) -> list[Reply]:
        self._check()
        return self.network._ask(self, key, parameters)

    def close(self) -> None:
        self.closed = True

    def __repr__(self) -> str:
        return f"MemoryTransport({self.endpoint!r}{', closed' if self.closed else ''})"
