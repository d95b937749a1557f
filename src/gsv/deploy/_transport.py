"""The transport interface a deployment talks through, and key expressions.

A transport carries opaque messages (bytes) on keys, and answers queries, in the shape Eclipse
Zenoh gives them (:class:`~gsv.deploy.ZenohTransport` is the default; an in-process
:class:`~gsv.deploy.MemoryNetwork` with seeded faults is for tests). A deployment asks of it only:

- ``publish(key, payload)``: send ``payload`` to every subscription whose pattern matches
  ``key`` (best effort: it may be lost, duplicated, reordered or delayed);
- ``subscribe(pattern, callback)``: ``callback(key, payload)`` for each message whose key
  matches ``pattern``, on a thread of the transport's choosing (keep it short: a deployment
  only queues what it gets);
- ``serve(pattern, handler)``: answer queries on keys matching ``pattern``:
  ``handler(key, parameters)`` returns the replies, a list of ``(key, payload)``;
- ``query(key, parameters, timeout)``: ask every queryable matching ``key``; returns the
  replies received within ``timeout`` seconds (possibly none, or some lost), each kept (no
  consolidation);
- ``close()``: stop (subscriptions and queryables end; a closed transport refuses work).

Keys are ``/``-separated chunks; patterns may use ``*`` (one chunk) and ``**`` (any number of
chunks, also none), as Zenoh key expressions do. Names of deployments, state variables and graphs
become one chunk each through :func:`key_chunk` (percent-encoding what a key cannot hold).
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Iterable
from urllib.parse import quote, unquote

__all__ = [
    "Handler",
    "Reply",
    "Subscription",
    "Transport",
    "TransportError",
    "key_chunk",
    "key_matches",
    "name_of_chunk",
]

from ..errors import GSVError

#: a query's reply: the replying key and the payload
Reply = tuple[str, bytes]
#: what answers queries: ``handler(key, parameters) -> replies``
Handler = Callable[[str, dict[str, str]], Iterable[Reply]]


class TransportError(GSVError, RuntimeError):
    """A transport that cannot do what was asked: closed, misconfigured, or its endpoint is
    unavailable."""


class Subscription(abc.ABC):
    """A subscription or queryable: ``close()`` ends it (idempotent)."""

    @abc.abstractmethod
    def close(self) -> None: ...


class Transport(abc.ABC):
    """What a :class:`~gsv.deploy.Deployment` sends and receives through (module docstring)."""

    #: the largest payload one message may have (bytes), None: no limit that matters (a
    #: deployment splits what it sends to fit)
    max_message: int | None = None

    @abc.abstractmethod
    def publish(self, key: str, payload: bytes) -> None: ...

    @abc.abstractmethod
    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> Subscription: ...

    @abc.abstractmethod
    def serve(self, pattern: str, handler: Handler) -> Subscription: ...

    @abc.abstractmethod
    def query(self, key: str, parameters: dict[str, str], timeout: float) -> list[Reply]: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_SAFE = "-_.~+=,:@!"


def key_chunk(name: str) -> str:
    """``name`` as one key chunk: characters a key expression cannot hold (``/ * $ ? #``,
    spaces, non-ASCII, ``%`` itself) percent-encoded, so that any name is one chunk and
    :func:`name_of_chunk` gives it back."""
    return quote(name, safe=_SAFE)


def name_of_chunk(chunk: str) -> str:
    """The name :func:`key_chunk` encoded."""
    return unquote(chunk)


def key_matches(pattern: str, key: str) -> bool:
    """True when ``key`` (no wildcards) matches ``pattern`` (``*``: one chunk, ``**``: any
    number of chunks), as Zenoh matches key expressions."""
    return _match(pattern.split("/"), key.split("/"))


def _match(p: list[str], k: list[str]) -> bool:
    # iterative over the chunks; '**' tries every split (patterns here hold at most one or two)
    i = 0
    while i < len(p):
        if p[i] == "**":
            rest = p[i + 1:]
            return any(_match(rest, k[j:]) for j in range(len(k) + 1))
        if not k:
            return False
        if p[i] != "*" and p[i] != k[0]:
            return False
        i += 1
        k = k[1:]
    return not k
