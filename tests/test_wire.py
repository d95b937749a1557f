"""gsv's wire format (gsv.deploy, docs/wire-format.md): round trips through a proxy, a decoder
written with plain msgpack and numpy (no gsv), and fuzzing: no bytes make the decoder raise
anything but WireError, and no decoded garbage changes a proxy."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import gsv
from gsv.deploy import Heartbeat, Samples, WireError, decode, encode_batch, encode_heartbeat

msgpack = pytest.importorskip("msgpack")


def basis(n: int = 20, cov: bool = True, seed: int = 0) -> gsv.StateVariable:
    rng = np.random.default_rng(seed)
    sv = gsv.StateVariable("rover.arm", gsv.Transform)
    c = None
    if cov:
        a = rng.normal(scale=0.01, size=(n, 6, 6))
        c = a @ np.swapaxes(a, -1, -2) + 1e-6 * np.eye(6)
    sv.update_many(np.arange(n) * 0.1, gsv.Transform.from_components(
        rng.normal(size=(n, 3)), Rotation.random(n, random_state=seed), c))
    return sv


def test_round_trip_through_a_proxy() -> None:
    """A basis's batches, encoded and decoded, bring a proxy to the same samples (exactly:
    float64 bytes travel unchanged) and answers; a heartbeat round-trips its numbers."""
    sv = basis()
    proxy = gsv.ProxyStateVariable("rover.arm", gsv.Transform)
    first = sv.replication_batch(0)
    msg = decode(encode_batch(first, "rover", 3))
    assert isinstance(msg, Samples) and msg.deployment == "rover" and msg.epoch == 3
    assert not msg.history
    assert proxy.receive(msg.batch) == 20
    np.testing.assert_array_equal(proxy.timeline.times, sv.timeline.times)
    t = np.linspace(0.0, 1.9, 7)
    np.testing.assert_array_equal(proxy.at(t).as_matrix(), sv.at(t).as_matrix())
    np.testing.assert_array_equal(proxy.at(t).covariance, sv.at(t).covariance)
    hist = decode(encode_batch(first, "rover", 3, history=True))
    assert isinstance(hist, Samples) and hist.history
    hb = decode(encode_heartbeat("rover", 3, {"rover.arm": 20, "rover.rock": 0}))
    assert hb == Heartbeat("rover", 3, {"rover.arm": 20, "rover.rock": 0})


def test_a_client_without_gsv_decodes_it() -> None:
    """The documented layout, read with msgpack and numpy only."""
    sv = basis(5, cov=False)
    raw = msgpack.unpackb(encode_batch(sv.replication_batch(0), "ground", 1), raw=False)
    assert raw["gsv"] == 1 and raw["kind"] == "samples" and raw["from"] == "ground"
    assert raw["sv"] == "rover.arm" and raw["type"] == "Transform" and raw["dof"] == 6
    assert (raw["since"], raw["through"], raw["shape"]) == (0, 5, [4, 4])
    times = np.frombuffer(raw["times"], "<f8")
    params = np.frombuffer(raw["params"], "<f8").reshape(-1, 4, 4)
    np.testing.assert_array_equal(times, sv.timeline.times)
    np.testing.assert_array_equal(params, sv.replication_batch(0).params)
    np.testing.assert_allclose(params, sv.at(times).as_matrix(), rtol=0, atol=1e-15)
    assert raw["cov"] is None and raw["rate"] is None


def _valid() -> bytes:
    return encode_batch(basis(4).replication_batch(0), "rover", 2)


def _fields(**change: Any) -> bytes:
    msg = msgpack.unpackb(_valid(), raw=False)
    msg.update(change)
    for k, v in list(msg.items()):
        if v is _DROP:
            del msg[k]
    out: bytes = msgpack.packb(msg, use_bin_type=True)
    return out


_DROP = object()

BAD = [
    ("not msgpack", b"\xc1\xc1\xc1", "not a msgpack message"),
    ("truncated", _valid()[:-7], "not a msgpack message"),
    ("a list", msgpack.packb([1, 2]), "a msgpack map"),
    ("version 2", _fields(gsv=2), "unsupported format version 2"),
    ("no version", _fields(gsv=_DROP), "unsupported format version None"),
    ("kind", _fields(kind="gossip"), "unknown message kind 'gossip'"),
    ("epoch 0", _fields(epoch=0), "'epoch' must be an integer >= 1"),
    ("epoch bool", _fields(epoch=True), "'epoch' must be an integer"),
    ("no sender", _fields(**{"from": ""}), "'from' must be a non-empty string"),
    ("through < since", _fields(since=5, through=4), "is before 'since'"),
    ("too many samples", _fields(since=2, through=4), "holds at most 2 samples"),
    ("times not binary", _fields(times=[0.0]), "'times' must be binary"),
    ("times odd bytes", _fields(times=b"\x00" * 9), "a multiple of 8"),
    ("NaN time", _fields(times=np.array([0.0, np.nan, 1, 2], "<f8").tobytes()), "finite"),
    ("params short", _fields(params=b"\x00" * 8), "must hold 64 float64 numbers"),
    ("shape", _fields(shape=[4, 0]), "'shape' must list"),
    ("shape huge", _fields(shape=[64, 64, 64, 64, 64]), "'shape' must list"),
    ("cov wrong size", _fields(cov=b"\x00" * 16), "'cov' must hold 144"),
    ("dof", _fields(dof=1000), "'dof' must be at most 64"),
    ("heartbeat last", msgpack.packb({"gsv": 1, "kind": "heartbeat", "from": "a", "epoch": 1,
                                      "last": [1]}), "'last' is a map"),
    ("heartbeat seq", msgpack.packb({"gsv": 1, "kind": "heartbeat", "from": "a", "epoch": 1,
                                     "last": {"x": -1}}), "integer >= 0"),
    ("not bytes", "a string", "a message is bytes"),
]


@pytest.mark.parametrize(("what", "data", "match"), BAD, ids=[b[0] for b in BAD])
def test_bad_messages_are_wire_errors(what: str, data: Any, match: str) -> None:
    with pytest.raises(WireError, match=match) as info:
        decode(data)
    assert isinstance(info.value, ValueError) and isinstance(info.value, gsv.GSVError)


def _apply(proxy: gsv.ProxyStateVariable, data: bytes) -> bool:
    """What a receiver does: decode, then receive; any refusal is a gsv error. True when the
    proxy took the batch (every check passed)."""
    try:
        msg = decode(data)
    except WireError:
        return False
    if not isinstance(msg, Samples):
        return False
    try:
        proxy.receive(msg.batch)
    except gsv.GSVError:
        return False
    return True


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=400))
def test_fuzz_random_bytes(data: bytes) -> None:
    with contextlib.suppress(WireError):
        decode(data)


_PROXY_BASE = basis(6, seed=3)
_GOOD = encode_batch(_PROXY_BASE.replication_batch(0), "rover", 1)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(_GOOD) - 1), st.integers(0, 255)), min_size=1,
                max_size=6), st.integers(0, len(_GOOD)))
def test_fuzz_mutated_messages_never_corrupt_a_proxy(edits: list[tuple[int, int]],
                                                     cut: int) -> None:
    """Bytes of a valid message flipped and truncated: the decoder raises only WireError, and a
    proxy either takes a batch whose every field passed the checks (a flipped sequence number
    can make a well-formed newer batch: authority is the transport's and the deployment's
    business) or stays exactly as it was."""
    data = bytearray(_GOOD)
    for at, byte in edits:
        data[at] = byte
    data = data[:cut] if cut < len(data) else data
    proxy = gsv.ProxyStateVariable("rover.arm", gsv.Transform)
    proxy.receive(_PROXY_BASE.replication_batch(0))
    before = (proxy.received, np.array(proxy.timeline.times), proxy.at(0.25).as_matrix())
    if _apply(proxy, bytes(data)):
        return
    assert proxy.received == before[0]
    np.testing.assert_array_equal(proxy.timeline.times, before[1])
    np.testing.assert_array_equal(proxy.at(0.25).as_matrix(), before[2])
