"""The default transport: Eclipse Zenoh (the ``eclipse-zenoh`` package, the ``deploy`` extra).

:class:`ZenohTransport` opens one Zenoh session and maps the :class:`~gsv.deploy.Transport`
operations onto it:

- ``publish``: a put through a :class:`zenoh.Publisher` declared once per key and cached (twice
  the rate of ``Session.put`` on loopback: about 145 000 instead of 69 000 puts of 200 bytes per
  second), *reliable* and with congestion control *drop*: a put whose link's queue is full
  waits at most Zenoh's ``transport/link/tx/queue/congestion_control/drop/wait_before_drop``
  (1 ms; 50 ms for a message in fragments), then the message is dropped. What a deployment
  publishes (samples, heartbeats, topology) is all recovered after a loss: by the sequence
  numbers, heartbeats and catch-up queries. With *block*, a link that stalls with its TCP
  connection open (a radio fade) held the estimator's ``update`` for 5 s (Zenoh's
  ``block/wait_before_close``), then closed the link. The price: a burst beyond the queue
  loses messages (measured on loopback, a burst of 50 000 puts of 200 bytes: with ``DROP``
  29 % were lost, with ``BLOCK`` none), which proxies then catch up through queries.
  Replies to queries (catch-up answers) keep Zenoh's default (*block*): they run on Zenoh's
  callback thread, never the estimator's, and a dropped chunk would only be asked again.
- ``subscribe``: a subscriber whose callback runs on a Python thread of zenoh-python's, one per
  subscription (its *indirect* callbacks), not on Zenoh's network threads: measured between two
  processes, direct callbacks were 20-40 % faster ping-pong but, holding the network thread
  while they wait for the GIL, cut the throughput 1 -> 1 to a quarter (35 000 instead of
  140 000 messages per second); an exception in the callback is logged (logger
  ``gsv.deploy``) and the subscription goes on. Payloads arrive as ``bytes``
  (``ZBytes.to_bytes()``: one copy, 0.3 us for 200 bytes).
- ``serve``: a queryable (not declared *complete*: queries go to every matching queryable
  anyway, see ``query``); a query's selector parameters (``since=5;limit=100``) reach the
  handler as a ``dict[str, str]``, but those whose names do not start with a letter or digit
  (Zenoh reserves them: ``_anyke``, ``_time``); an exception in the handler is logged and
  answered with an error reply.
- ``query``: a get to *all* matching queryables with consolidation *none* (Zenoh's default
  consolidation keeps only the latest of the replies on one key: a catch-up answer of ten
  replies on one key would arrive as one), accepting replies on any key; the replies come back
  in arrival order once every queryable has finished or the timeout has passed.

Endpoints are Zenoh locators such as ``tcp/127.0.0.1:7447`` or ``tcp/[::]:7447``. The defaults
(listen nowhere, connect nowhere, multicast scouting off) are deliberately safe: a transport
made without arguments reaches no other process and opens no port, so nothing is exposed by
accident (its own subscriptions and queryables still answer it). A real deployment passes
endpoints: one process listens (``listen=["tcp/0.0.0.0:7447"]``), the others connect to it;
in peer mode, peers that learn of each other through the one they connect to (Zenoh's gossip
scouting, enabled here) connect directly, which they can only do when each of them listens
too. Connecting to an endpoint where nothing listens yet is not an error in peer mode: Zenoh
keeps trying in the background.
"""

from __future__ import annotations

import json
import logging
import math
import re
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any
from urllib.parse import quote, unquote

from ._transport import Handler, Reply, Subscription, Transport, TransportError

if TYPE_CHECKING:
    import zenoh

__all__ = ["ZenohTransport"]

_log = logging.getLogger("gsv.deploy")

_MODES = ("peer", "client", "router")
#: publishers kept per transport; beyond, the least recently declared one is undeclared
_MAX_PUBLISHERS = 4096
#: characters left as they are in selector parameter names and values (others percent-encoded,
#: so that ``;``, ``=``, ``%``, ``#``, ``?`` in a value cannot break the selector)
_PARAM_SAFE = "-_.~+,:@!/*$|"


# Transports not closed yet, closed when the interpreter exits: zenoh-python runs each
# subscription's and queryable's callbacks on a non-daemon thread that ends only when its session
# closes, so a process that forgot close() would wait for them forever at exit. Closing them
# must come before the interpreter joins its threads, earlier than atexit: threading's own hook
# (as concurrent.futures uses), atexit where it is missing.
_OPEN: set[ZenohTransport] = set()
_OPEN_LOCK = threading.Lock()
_hooked = False


def _close_open_transports() -> None:
    with _OPEN_LOCK:
        open_ = list(_OPEN)
    for t in open_:
        t.close()


def _track(t: ZenohTransport) -> None:
    global _hooked
    with _OPEN_LOCK:
        _OPEN.add(t)
        if not _hooked:
            register = getattr(threading, "_register_atexit", None)
            if register is None:  # pragma: no cover - CPython >= 3.9 has it
                import atexit

                register = atexit.register
            register(_close_open_transports)
            _hooked = True


def _import_zenoh() -> Any:
    try:
        import zenoh
    except ImportError as e:  # pragma: no cover - the test environment has it
        raise ImportError(
            "gsv.deploy.ZenohTransport needs the eclipse-zenoh package: "
            "pip install 'graph-state-variables[deploy]'"
        ) from e
    return zenoh


def _said(err: BaseException) -> str:
    """What Zenoh said, without the Rust source locations it appends."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(err)).strip().rstrip(".")


def _endpoints(name: str, endpoints: Sequence[str]) -> list[str]:
    if isinstance(endpoints, str | bytes):
        raise TransportError(
            f"{name} must be a list of endpoints such as ['tcp/127.0.0.1:7447'], "
            f"not the string {endpoints!r}"
        )
    out = list(endpoints)
    for e in out:
        if not isinstance(e, str):
            raise TransportError(
                f"{name} endpoint {e!r} is not a string: endpoints are Zenoh locators such as "
                "'tcp/127.0.0.1:7447'"
            )
    return out


class _Declared(Subscription):
    """A Zenoh subscriber or queryable; ``close()`` undeclares it (idempotent)."""

    def __init__(self, transport: ZenohTransport, entity: Any, what: str) -> None:
        self._transport = transport
        self._entity: Any = entity
        self._what = what
        self._lock = threading.Lock()

    def close(self) -> None:
        with self._lock:
            entity, self._entity = self._entity, None
        if entity is None or self._transport.closed:
            return  # closing the session undeclared it already
        try:
            entity.undeclare()
        except Exception as e:  # zenoh.ZError: the session closed meanwhile
            _log.debug("undeclaring %s: %s", self._what, e)

    def __repr__(self) -> str:
        state = "closed" if self._entity is None else "open"
        return f"<{self._what} ({state})>"


class ZenohTransport(Transport):
    """A :class:`~gsv.deploy.Transport` over one Eclipse Zenoh session (module docstring).

    Keyword arguments: ``listen`` and ``connect``, lists of Zenoh endpoints (locators such as
    ``tcp/127.0.0.1:7447``; both empty by default: this transport then reaches no other
    process); ``mode`` (``"peer"``, the default, ``"client"`` through a Zenoh router, or
    ``"router"``); ``multicast``, Zenoh's multicast scouting (off by default: it would find
    and connect to every Zenoh process on the local network); ``config``, further Zenoh
    settings as ``{"path/in/the/config": value}`` (JSON values), applied last.

    A bad endpoint, a setting Zenoh refuses or a port already in use raises
    :class:`~gsv.deploy.TransportError`; so does any operation once ``close()`` has run.
    Close it (or use it in a ``with`` block); transports still open when the interpreter exits
    are closed then (else zenoh-python's callback threads would keep the process alive).

    >>> from gsv.deploy import ZenohTransport
    >>> with ZenohTransport() as t:
    ...     _ = t.serve("demo/*", lambda key, params: [(key, params["x"].encode())])
    ...     t.query("demo/a", {"x": "1"}, timeout=2.0)
    [('demo/a', b'1')]
    """

    def __init__(
        self,
        *,
        listen: Sequence[str] = (),
        connect: Sequence[str] = (),
        mode: str = "peer",
        multicast: bool = False,
        config: Mapping[str, object] | None = None,
    ) -> None:
        z = _import_zenoh()
        self._listen = _endpoints("listen", listen)
        self._connect = _endpoints("connect", connect)
        if mode not in _MODES:
            raise TransportError(f"mode {mode!r} is not one of {', '.join(_MODES)}")
        self._mode = mode
        self._closed = False
        self._lock = threading.Lock()
        self._publishers: dict[str, Any] = {}

        cfg = z.Config()
        for name, endpoints in (("listen", self._listen), ("connect", self._connect)):
            for e in endpoints:  # one at a time, to name the bad one
                try:
                    z.Config().insert_json5(f"{name}/endpoints", json.dumps([e]))
                except z.ZError as err:
                    raise TransportError(
                        f"{name} endpoint {e!r} is not a Zenoh endpoint ({_said(err)}); write "
                        "it as <protocol>/<address>:<port>, e.g. 'tcp/127.0.0.1:7447'"
                    ) from None
        settings: list[tuple[str, object]] = [
            ("mode", mode),
            ("listen/endpoints", self._listen),
            ("connect/endpoints", self._connect),
            ("scouting/multicast/enabled", bool(multicast)),
            ("scouting/gossip/enabled", True),
            # a peer that went away (restarted, a link cut) is tried again after 0.1 s,
            # backing off to 1 s (Zenoh's default backs off to 4 s: a restarted basis would
            # wait that long for its proxies)
            ("connect/retry", {"period_init_ms": 100, "period_max_ms": 1000,
                               "period_increase_factor": 2}),
        ]
        settings += list((config or {}).items())
        for path, value in settings:
            try:
                cfg.insert_json5(path, json.dumps(value))
            except (z.ZError, TypeError, ValueError) as err:
                raise TransportError(
                    f"Zenoh setting {path!r} = {value!r} refused ({_said(err)}); see the Zenoh "
                    "configuration reference (DEFAULT_CONFIG.json5 in eclipse-zenoh)"
                ) from None
        try:
            self._session: Any = z.open(cfg)
        except z.ZError as err:
            raise self._open_error(_said(err)) from None
        self._zenoh = z
        _track(self)

    def _open_error(self, message: str) -> TransportError:
        if "in use" in message:
            used = [e for e in self._listen if e in message] or self._listen
            return TransportError(
                f"cannot listen on {', '.join(used)}: the address is already in use (another "
                "process, perhaps another deployment, listens there); choose another port or "
                f"stop that process. Zenoh said: {message}"
            )
        return TransportError(
            f"cannot open a Zenoh session (mode {self._mode}, listen {self._listen}, connect "
            f"{self._connect}): {message}. Check the endpoints (and, in client mode, that a "
            "Zenoh router listens on one of the connect endpoints)"
        )

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has run."""
        return self._closed

    @property
    def listen(self) -> list[str]:
        """The endpoints this transport listens on (as given)."""
        return list(self._listen)

    @property
    def connect(self) -> list[str]:
        """The endpoints this transport connects to (as given)."""
        return list(self._connect)

    def _check_open(self, what: str) -> None:
        if self._closed:
            raise TransportError(f"cannot {what}: this ZenohTransport is closed")

    def _zerror(self, what: str, err: Exception) -> TransportError:
        if self._closed or self._session.is_closed():
            return TransportError(f"cannot {what}: this ZenohTransport is closed")
        return TransportError(f"cannot {what}: {_said(err)}")

    def publish(self, key: str, payload: bytes) -> None:
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publisher(key)
        try:
            pub.put(payload)
        except Exception as err:  # zenoh.ZError
            raise self._zerror(f"publish on {key!r}", err) from None

    def _publisher(self, key: str) -> Any:
        z = self._zenoh
        with self._lock:
            self._check_open(f"publish on {key!r}")
            pub = self._publishers.get(key)
            if pub is not None:
                return pub
            try:
                pub = self._session.declare_publisher(
                    key,
                    congestion_control=z.CongestionControl.DROP,
                    reliability=z.Reliability.RELIABLE,
                )
            except z.ZError as err:
                raise self._zerror(f"publish on {key!r}", err) from None
            if len(self._publishers) >= _MAX_PUBLISHERS:
                oldest = next(iter(self._publishers))
                self._publishers.pop(oldest).undeclare()
            self._publishers[key] = pub
            return pub

    def subscribe(self, pattern: str, callback: Callable[[str, bytes], None]) -> Subscription:
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                callback(str(sample.key_expr), sample.payload.to_bytes())
            except Exception:
                _log.exception("subscription %r: the callback raised (sample dropped)", pattern)

        with self._lock:
            self._check_open(f"subscribe to {pattern!r}")
            try:
                sub = self._session.declare_subscriber(pattern, on_sample)
            except self._zenoh.ZError as err:
                raise self._zerror(f"subscribe to {pattern!r}", err) from None
        return _Declared(self, sub, f"subscription to {pattern!r}")

    def serve(self, pattern: str, handler: Handler) -> Subscription:
        def on_query(query: zenoh.Query) -> None:
            with query:  # finalizes the query on exit (the querier then knows it is complete)
                key = str(query.key_expr)
                try:
                    pairs: Any = query.parameters  # iterates (name, value); its stub says a list
                    params = {unquote(k): unquote(v) for k, v in pairs if k[:1].isalnum()}
                    for rkey, payload in handler(key, params):
                        query.reply(rkey, payload)
                except Exception as exc:
                    _log.exception("queryable %r: the handler raised on %s", pattern, query)
                    try:
                        query.reply_err(f"{type(exc).__name__}: {exc}".encode())
                    except Exception as e:
                        _log.debug("error reply failed: %s", e)

        with self._lock:
            self._check_open(f"serve {pattern!r}")
            try:
                q = self._session.declare_queryable(pattern, on_query, complete=False)
            except self._zenoh.ZError as err:
                raise self._zerror(f"serve {pattern!r}", err) from None
        return _Declared(self, q, f"queryable on {pattern!r}")

    def query(self, key: str, parameters: Mapping[str, str], timeout: float) -> list[Reply]:
        z = self._zenoh
        self._check_open(f"query {key!r}")
        if not (isinstance(timeout, int | float) and math.isfinite(timeout) and timeout > 0):
            raise TransportError(f"query timeout must be a positive number of seconds: {timeout!r}")
        selector = key
        if parameters:
            selector += "?" + ";".join(
                f"{quote(str(k), safe=_PARAM_SAFE)}={quote(str(v), safe=_PARAM_SAFE)}"
                for k, v in parameters.items()
            )
        try:
            replies = self._session.get(
                selector,
                target=z.QueryTarget.ALL,
                consolidation=z.ConsolidationMode.NONE,
                accept_replies=z.ReplyKeyExpr.ANY,
                timeout=float(timeout),
            )
        except z.ZError as err:
            raise self._zerror(f"query {key!r}", err) from None
        out: list[Reply] = []
        for reply in replies:  # ends when every queryable has finished, or at the timeout
            sample = reply.ok
            if sample is not None:
                out.append((str(sample.key_expr), sample.payload.to_bytes()))
            else:
                error = reply.err
                text = error.payload.to_bytes().decode("utf-8", "replace") if error else "?"
                _log.warning("query %r: error reply skipped: %s", selector, text)
        return out

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._publishers.clear()
        with _OPEN_LOCK:
            _OPEN.discard(self)
        try:
            self._session.close()
        except Exception as e:  # pragma: no cover - zenoh.ZError on a session already closing
            _log.debug("closing the Zenoh session: %s", e)

    def __repr__(self) -> str:
        state = ", closed" if self._closed else ""
        return (
            f"ZenohTransport(mode={self._mode!r}, listen={self._listen!r}, "
            f"connect={self._connect!r}{state})"
        )
