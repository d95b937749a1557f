"""The Zenoh transport (gsv.deploy.ZenohTransport) on loopback: publish/subscribe without loss
and in order (also 5 MB payloads), key expressions with ``*`` and ``**``, queryables with
selector parameters and every reply kept (no consolidation), queries nobody answers, callbacks
and handlers that raise, close, bad endpoints and ports in use, another OS process.

Every session binds ``tcp/127.0.0.1:<free port>`` with multicast scouting off; every wait is
bounded in time."""

from __future__ import annotations

import contextlib
import logging
import random
import socket
import subprocess
import sys
import textwrap
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

pytest.importorskip("zenoh")

from gsv.deploy import ZenohTransport
from gsv.deploy._transport import Subscription, TransportError, key_matches

WAIT = 10.0  # seconds: the longest any test waits for messages


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _listening(**kw: object) -> tuple[ZenohTransport, str]:
    """A transport listening on a free loopback port (retrying if another process took it)."""
    for _ in range(5):
        ep = _endpoint(_free_port())
        try:
            return ZenohTransport(listen=[ep], **kw), ep  # type: ignore[arg-type]
        except TransportError as e:
            if "in use" not in str(e):
                raise
    raise AssertionError("no free loopback port in 5 tries")


def _wait_until(cond: Callable[[], bool], timeout: float = WAIT) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


PROBE = b"ready?"


class Collector:
    """A thread-safe list of what a subscription received (but the probes of ``_ready``)."""

    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self.probed: set[str] = set()
        self._lock = threading.Lock()

    def __call__(self, key: str, payload: bytes) -> None:
        with self._lock:
            if payload == PROBE:
                self.probed.add(key)
            else:
                self.items.append((key, payload))

    def got_keys(self) -> list[str]:
        with self._lock:
            return [k for k, _ in self.items]

    def wait(self, n: int, timeout: float = WAIT) -> list[tuple[str, bytes]]:
        _wait_until(lambda: len(self.items) >= n, timeout)
        with self._lock:
            return list(self.items)


def _ready(pub: ZenohTransport, key: str, *collectors: Collector) -> None:
    """Publish probes on ``key`` until every collector got one (the subscriptions reached
    ``pub``)."""
    def arrived() -> bool:
        pub.publish(key, PROBE)
        return _wait_until(lambda: all(key in c.probed for c in collectors), 0.05)

    assert _wait_until(arrived, WAIT), f"subscriptions never reached the publisher on {key}"


@pytest.fixture(scope="module")
def pair() -> Iterator[tuple[ZenohTransport, ZenohTransport, str]]:
    """Two transports in this process: ``a`` listens, ``b`` connects to it."""
    a, ep = _listening()
    b = ZenohTransport(connect=[ep])
    try:
        yield a, b, ep
    finally:
        b.close()
        a.close()


def test_pub_sub_delivers_every_message_in_order(pair) -> None:
    a, b, _ = pair
    got = Collector()
    sub = a.subscribe("order/**", got)
    try:
        _ready(b, "order/ready", got)
        for i in range(1000):
            b.publish("order/k", i.to_bytes(4, "little") + b"x" * 196)
        items = got.wait(1000)
        assert len(items) == 1000
        assert [int.from_bytes(p[:4], "little") for _, p in items] == list(range(1000))
        assert all(k == "order/k" and p[4:] == b"x" * 196 for k, p in items)
    finally:
        sub.close()


def test_large_payload_arrives_byte_for_byte(pair) -> None:
    a, b, _ = pair
    got = Collector()
    big = random.Random(12).randbytes(5 * 1024 * 1024)
    with_empty = [big, b"", bytes(range(256))]
    sub = a.subscribe("big/*", got)
    try:
        _ready(b, "big/ready", got)
        for p in with_empty:
            b.publish("big/blob", p)
        items = got.wait(3)
        assert [k for k, _ in items] == ["big/blob"] * 3
        assert [p for _, p in items] == with_empty
        assert type(items[0][1]) is bytes
    finally:
        sub.close()


def test_patterns_match_as_key_matches_says_and_keys_arrive_whole(pair) -> None:
    a, b, _ = pair
    one, many = Collector(), Collector()
    subs = [a.subscribe("pat/*/c", one), a.subscribe("pat/**", many)]
    keys = ["pat/b/c", "pat/b/d", "pat/x/y/c", "pat", "pat/c", "other/b/c"]
    try:
        _ready(b, "pat/ready/c", one, many)
        for k in keys:
            b.publish(k, k.encode())
        b.publish("pat/end/c", b"end")  # both see it, after all the others
        assert _wait_until(lambda: "pat/end/c" in one.got_keys() and "pat/end/c" in many.got_keys())
        assert one.got_keys()[:-1] == [k for k in keys if key_matches("pat/*/c", k)] == ["pat/b/c"]
        assert many.got_keys()[:-1] == [k for k in keys if key_matches("pat/**", k)]
        assert many.got_keys()[:-1] == ["pat/b/c", "pat/b/d", "pat/x/y/c", "pat", "pat/c"]
        assert all(p == k.encode() for k, p in many.items[:-1])  # the full key, not a suffix
    finally:
        for s in subs:
            s.close()


def test_gossip_lets_two_peers_of_a_listener_reach_each_other(pair) -> None:
    _, _, ep = pair
    b, _ = _listening(connect=[ep])
    c, _ = _listening(connect=[ep])
    try:
        got = Collector()
        c.subscribe("gossip/*", got)
        _ready(b, "gossip/ready", got)
        b.publish("gossip/x", b"hello")
        assert got.wait(1) == [("gossip/x", b"hello")]
    finally:
        b.close()
        c.close()


def _query_until_answered(
    t: ZenohTransport, key: str, params: dict[str, str]
) -> list[tuple[str, bytes]]:
    """Query until the queryable has reached ``t`` (bounded)."""
    out: list[tuple[str, bytes]] = []

    def answered() -> bool:
        out[:] = t.query(key, params, timeout=2.0)
        return bool(out)

    assert _wait_until(answered, WAIT), f"no queryable answered on {key}"
    return out


def test_query_gets_parameters_and_every_reply_on_one_key(pair) -> None:
    a, b, _ = pair
    seen: list[tuple[str, dict[str, str]]] = []

    def handler(key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        seen.append((key, params))
        return [(key, str(i).encode()) for i in range(10)]

    q = a.serve("q/**", handler)
    try:
        replies = _query_until_answered(b, "q/one", {"since": "42", "limit": "3"})
        # ten replies on one key: Zenoh's default consolidation would keep only the last
        assert replies == [("q/one", str(i).encode()) for i in range(10)]
        assert seen[-1] == ("q/one", {"since": "42", "limit": "3"})
        # no parameters; characters that would break a selector come through as they were
        assert len(b.query("q/two", {}, timeout=2.0)) == 10 and seen[-1] == ("q/two", {})
        odd = {"a;b": "c=d;e%f", "sp ce": "ü?#&"}
        b.query("q/three", odd, timeout=2.0)
        assert seen[-1] == ("q/three", odd)
    finally:
        q.close()


def test_queryable_may_reply_on_other_keys_and_several_queryables_answer(pair) -> None:
    a, b, _ = pair
    qs = [
        a.serve("multi/*", lambda key, params: [("multi/elsewhere/reply", b"a")]),
        b.serve("multi/**", lambda key, params: [(key, b"b")]),
    ]
    try:
        assert _wait_until(lambda: len(b.query("multi/x", {}, timeout=2.0)) == 2)
        assert sorted(b.query("multi/x", {}, timeout=2.0)) == [
            ("multi/elsewhere/reply", b"a"), ("multi/x", b"b")]
    finally:
        for q in qs:
            q.close()
    assert _wait_until(lambda: b.query("multi/x", {}, timeout=0.5) == [])  # closed: no answers


def test_query_nobody_serves_returns_nothing_within_the_timeout(pair) -> None:
    _, b, _ = pair
    t0 = time.monotonic()
    assert b.query("nobody/serves/this", {"since": "1"}, timeout=0.5) == []
    assert time.monotonic() - t0 < 1.5


def test_query_returns_at_the_timeout_with_the_replies_so_far(pair) -> None:
    a, b, _ = pair
    release = threading.Event()

    def handler(key: str, params: dict[str, str]) -> Iterator[tuple[str, bytes]]:
        yield key, b"first"
        if params.get("slow"):
            release.wait(5.0)  # bounded: the test sets it once the query has returned
            yield key, b"late"

    q = a.serve("slow/*", handler)
    try:
        _query_until_answered(b, "slow/x", {})
        t0 = time.monotonic()
        assert b.query("slow/x", {"slow": "1"}, timeout=0.3) == [("slow/x", b"first")]
        assert time.monotonic() - t0 < 1.5
    finally:
        release.set()
        q.close()


def test_handler_that_raises_is_logged_and_the_queryable_goes_on(pair, caplog) -> None:
    a, b, _ = pair

    def handler(key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        if params.get("fail"):
            raise ValueError("no such sample")
        return [(key, b"ok")]

    q = a.serve("fails/*", handler)
    try:
        _query_until_answered(b, "fails/x", {})
        with caplog.at_level(logging.WARNING, logger="gsv.deploy"):
            assert b.query("fails/x", {"fail": "1"}, timeout=2.0) == []
            assert _wait_until(lambda: "no such sample" in caplog.text, 2.0)
        assert any(r.name == "gsv.deploy" and r.levelno == logging.ERROR for r in caplog.records)
        assert b.query("fails/x", {}, timeout=2.0) == [("fails/x", b"ok")]
    finally:
        q.close()


def test_callback_that_raises_is_logged_and_the_subscription_goes_on(pair, caplog) -> None:
    a, b, _ = pair
    got = Collector()

    def callback(key: str, payload: bytes) -> None:
        if payload == b"boom":
            raise RuntimeError("callback exploded")
        got(key, payload)

    sub = a.subscribe("cb/*", callback)
    try:
        _ready(b, "cb/ready", got)
        with caplog.at_level(logging.ERROR, logger="gsv.deploy"):
            for p in (b"1", b"boom", b"2", b"boom", b"3"):
                b.publish("cb/k", p)
            assert [p for _, p in got.wait(3)] == [b"1", b"2", b"3"]
            assert _wait_until(lambda: caplog.text.count("callback exploded") >= 2, 2.0)
        assert all(r.name == "gsv.deploy" for r in caplog.records if "exploded" in r.getMessage()
                   or r.exc_info)
    finally:
        sub.close()


def test_closed_subscription_receives_nothing(pair) -> None:
    a, b, _ = pair
    got = Collector()
    sub = a.subscribe("gone/*", got)
    _ready(b, "gone/first", got)
    sub.close()
    sub.close()  # idempotent
    late = Collector()
    other = a.subscribe("gone/*", late)
    try:
        _ready(b, "gone/ready", late)  # published after the first one was undeclared
        b.publish("gone/k", b"late")
        assert late.wait(1) == [("gone/k", b"late")]
        assert got.items == [] and "gone/ready" not in got.probed
    finally:
        other.close()


def test_close_is_idempotent_and_a_closed_transport_refuses_work() -> None:
    t = ZenohTransport()
    sub = t.subscribe("c/*", lambda k, p: None)
    q = t.serve("c/*", lambda k, p: [])
    t.publish("c/x", b"1")
    assert isinstance(sub, Subscription) and not t.closed
    t.close()
    t.close()
    assert t.closed and "closed" in repr(t)
    sub.close()  # after the session: nothing to undeclare, no error
    q.close()
    for call in (
        lambda: t.publish("c/x", b"1"),
        lambda: t.publish("c/new", b"1"),
        lambda: t.subscribe("c/*", lambda k, p: None),
        lambda: t.serve("c/*", lambda k, p: []),
        lambda: t.query("c/x", {}, 0.5),
    ):
        with pytest.raises(TransportError, match="closed"):
            call()


def test_close_from_a_callback_or_a_handler_does_not_hang() -> None:
    t, u = ZenohTransport(), ZenohTransport()
    closed = threading.Event()

    def callback(key: str, payload: bytes) -> None:
        t.close()
        closed.set()

    def handler(key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        u.close()
        return []

    t.subscribe("cc/*", callback)
    u.serve("cc/*", handler)

    def published() -> bool:
        with contextlib.suppress(TransportError):  # the callback closed it meanwhile
            t.publish("cc/x", b"1")
        return closed.wait(0.05)

    assert _wait_until(published, 5.0) and t.closed
    assert u.query("cc/x", {}, 2.0) == [] and u.closed


def test_repr_shows_the_endpoints(pair) -> None:
    a, b, ep = pair
    assert repr(a) == f"ZenohTransport(mode='peer', listen=['{ep}'], connect=[])"
    assert repr(b) == f"ZenohTransport(mode='peer', listen=[], connect=['{ep}'])"
    assert a.listen == [ep] and b.connect == [ep]


def test_port_in_use_is_a_transport_error_naming_the_endpoint(pair) -> None:
    _, _, ep = pair
    with pytest.raises(TransportError, match="already in use") as e:
        ZenohTransport(listen=[ep])
    assert ep in str(e.value) and "another port" in str(e.value)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"listen": ["bogus"]}, "listen endpoint 'bogus' is not a Zenoh endpoint"),
        ({"connect": ["tcp/127.0.0.1:1", "nope"]}, "connect endpoint 'nope'"),
        ({"listen": "tcp/127.0.0.1:7447"}, "must be a list of endpoints"),
        ({"connect": [7447]}, "7447 is not a string"),
        ({"mode": "server"}, "mode 'server' is not one of peer, client, router"),
        ({"config": {"no/such/setting": 1}}, "setting 'no/such/setting'"),
        ({"mode": "client", "connect": ["tcp/127.0.0.1:1"]}, "a Zenoh router listens"),
    ],
)
def test_bad_settings_are_transport_errors(kw: dict[str, object], match: str) -> None:
    with pytest.raises(TransportError, match=match):
        ZenohTransport(**kw)  # type: ignore[arg-type]


def test_bad_keys_are_transport_errors() -> None:
    with ZenohTransport() as t:
        for call, key in (
            (lambda: t.publish("a//b", b""), "a//b"),
            (lambda: t.subscribe("a/", lambda k, p: None), "a/"),
            (lambda: t.serve("/a/**", lambda k, p: []), "/a/**"),
            (lambda: t.query("a/b/", {}, 0.5), "a/b/"),
        ):
            with pytest.raises(TransportError, match="Invalid Key Expr") as e:
                call()
            assert repr(key) in str(e.value) and ".rs:" not in str(e.value)


def test_bad_query_timeout_and_config_passes_through() -> None:
    with ZenohTransport(config={"queries_default_timeout": 1000}) as t:
        for bad in (0, -1.0, float("nan"), float("inf")):
            with pytest.raises(TransportError, match="timeout"):
                t.query("x", {}, bad)
        assert t.query("x", {}, 0.2) == []


CHILD = """
import sys, threading, time
from gsv.deploy import ZenohTransport

t = ZenohTransport(connect=[sys.argv[1]])
go = threading.Event()
t.subscribe("proc/go", lambda key, payload: go.set())
end = time.monotonic() + 10
while not go.is_set() and time.monotonic() < end:  # until the parent heard us
    t.publish("proc/hello", b"hello")
    go.wait(0.02)
for i in range(200):
    t.publish("proc/data/%d" % (i % 3), b"%d" % i)
print("done" if go.is_set() else "never heard back")
# no t.close(): the process must exit all the same (zenoh-python's callback threads would keep
# it alive if ZenohTransport did not close its open transports as the interpreter exits)
"""


def test_another_process_publishes_to_this_one_and_exits_without_close(
    pair, tmp_path: Path
) -> None:
    a, _, ep = pair
    script = tmp_path / "child.py"
    script.write_text(textwrap.dedent(CHILD))
    got = Collector()
    sub = a.subscribe("proc/**", got)
    child = subprocess.Popen(
        [sys.executable, str(script), ep], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    try:
        assert _wait_until(lambda: "proc/hello" in got.got_keys()), "the child never reached us"

        def data() -> list[tuple[str, bytes]]:
            return [(k, p) for k, p in got.items if k.startswith("proc/data/")]

        def answered() -> bool:
            a.publish("proc/go", b"go")
            return _wait_until(lambda: bool(data()), 0.05)

        assert _wait_until(answered)
        assert _wait_until(lambda: len(data()) >= 200)
        out, err = child.communicate(timeout=WAIT)
        assert child.returncode == 0, err
        assert out.strip() == "done"
        assert data() == [(f"proc/data/{i % 3}", str(i).encode()) for i in range(200)]
    finally:
        sub.close()
        if child.poll() is None:
            child.kill()
            child.communicate()

