"""gsv's wire format, version 1: what deployments send each other (docs/wire-format.md).

Every message is one msgpack map (msgpack's own types only: maps, arrays, strings, integers,
floats, binary, nil), so a client written without gsv (plain ``msgpack``) can decode it. Keys
common to every kind:

- ``"gsv"``: the format version, the integer 1;
- ``"kind"``: ``"samples"`` (new samples of a basis state variable, published live),
  ``"history"`` (the same, answering a catch-up request) or ``"heartbeat"``;
- ``"from"``: the sending deployment's name;
- ``"epoch"``: the sending deployment's store epoch, an integer >= 1 (a basis restarted from its
  store keeps its epoch: sequence numbers continue; a basis that lost its store starts a new one).

``samples`` and ``history`` also carry a :class:`~gsv.timelines.ReplicationBatch`:

- ``"sv"`` the state variable's name, ``"type"`` its relationship type's name;
- ``"since"``, ``"through"``: the batch holds the samples recorded after sequence number
  ``since``, through ``through`` (integers, ``0 <= since <= through``);
- ``"shape"``: the parameter shape of one sample (``[4, 4]`` for a Transform), ``"dof"`` the
  tangent dimension (6 for a Transform);
- ``"times"``: N float64 seconds, little-endian binary (8 N bytes);
- ``"params"``: N samples' parameters, little-endian float64, row-major (8 N prod(shape) bytes);
- ``"cov"``: N covariances (dof x dof each) or nil; ``"rate"``: N rates (dof each) or nil.

``heartbeat`` carries ``"last"``: a map from each basis state variable's name to the last
sequence number it recorded (committed to the sender's store before it was published).

:func:`decode` accepts any bytes: whatever is not a well-formed message of this version raises
:class:`WireError` (a :class:`~gsv.GSVError` and ``ValueError``) saying what is wrong, and
nothing else escapes. It checks the format (versions, types, lengths, finite times); the values
themselves (unit quaternions, covariances) are checked by the proxy that receives them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import GSVError
from ..timelines import ReplicationBatch

__all__ = [
    "FORMAT_VERSION",
    "MAX_MESSAGE_BYTES",
    "Heartbeat",
    "Samples",
    "WireError",
    "decode",
    "encode_batch",
    "encode_heartbeat",
]

#: The version every message carries under ``"gsv"``.
FORMAT_VERSION = 1

#: The largest message :func:`decode` accepts (bytes): a bound on what one message can make a
#: receiver allocate.
MAX_MESSAGE_BYTES = 256 * 1024 * 1024

_LE = np.dtype("<f8")
_KINDS = ("samples", "history", "heartbeat")


class WireError(GSVError, ValueError):
    """Bytes that are not a well-formed gsv message of this format version."""


@dataclass(frozen=True)
class Samples:
    """A decoded ``samples`` or ``history`` message: who sent it, from which store epoch, and
    the batch (``history`` is True for a catch-up answer)."""

    deployment: str
    epoch: int
    batch: ReplicationBatch
    history: bool = False


@dataclass(frozen=True)
class Heartbeat:
    """A decoded ``heartbeat``: the sender, its store epoch, and the last sequence number of
    each of its basis state variables."""

    deployment: str
    epoch: int
    last: dict[str, int]


def _msgpack() -> Any:
    try:
        import msgpack
    except ImportError as exc:  # pragma: no cover - the deploy extra installs it
        raise ImportError(
            "gsv's wire format needs msgpack: pip install 'graph-state-variables[deploy]'"
        ) from exc
    return msgpack


def _le_bytes(a: FloatArray) -> bytes:
    return np.ascontiguousarray(a, dtype=_LE).tobytes()


def _header(kind: str, deployment: str, epoch: int) -> dict[str, Any]:
    if not isinstance(deployment, str) or not deployment:
        raise WireError(f"a message needs its deployment's name (a non-empty string); got "
                        f"{deployment!r}")
    if isinstance(epoch, bool) or not isinstance(epoch, int | np.integer) or epoch < 1:
        raise WireError(f"a message's epoch is an integer >= 1; got {epoch!r}")
    return {"gsv": FORMAT_VERSION, "kind": kind, "from": deployment, "epoch": int(epoch)}


def encode_batch(
    batch: ReplicationBatch, deployment: str, epoch: int, *, history: bool = False
) -> bytes:
    """``batch`` as a ``samples`` message (``history=True``: a catch-up answer)."""
    msg = _header("history" if history else "samples", deployment, epoch)
    params = np.asarray(batch.params, dtype=np.float64)
    n = len(batch.times)
    shape = list(params.shape[1:])
    cov, rate = batch.covariances, batch.derivatives
    dof = (int(np.shape(cov)[-1]) if cov is not None
           else int(np.shape(rate)[-1]) if rate is not None else _dof_of(batch.relation, shape))
    msg.update({
        "sv": batch.name, "type": batch.relation, "since": int(batch.since),
        "through": int(batch.through), "shape": shape, "dof": dof,
        "times": _le_bytes(np.asarray(batch.times, dtype=np.float64).reshape(n)),
        "params": _le_bytes(params),
        "cov": None if cov is None else _le_bytes(cov),
        "rate": None if rate is None else _le_bytes(rate),
    })
    out: bytes = _msgpack().packb(msg, use_bin_type=True)
    return out


def _dof_of(relation: str, shape: list[int]) -> int:
    """The tangent dimension of a built-in type by name (a batch without covariances or rates
    still says it, for clients that decode without gsv)."""
    from ..relations import Gain, Link, Offset, Transform, Traversability

    for cls in (Transform, Offset, Gain, Link, Traversability):
        if cls.__name__ == relation:
            return int(cls.dof)
    return int(math.prod(shape)) if shape else 1


def encode_heartbeat(deployment: str, epoch: int, last: dict[str, int]) -> bytes:
    """A ``heartbeat``: the last sequence number of each basis state variable."""
    msg = _header("heartbeat", deployment, epoch)
    clean: dict[str, int] = {}
    for name, seq in last.items():
        if not isinstance(name, str) or isinstance(seq, bool) or not isinstance(
                seq, int | np.integer) or seq < 0:
            raise WireError(f"a heartbeat maps state variable names to sequence numbers "
                            f"(integers >= 0); got {name!r}: {seq!r}")
        clean[name] = int(seq)
    msg["last"] = clean
    out: bytes = _msgpack().packb(msg, use_bin_type=True)
    return out


def decode(data: Any) -> Samples | Heartbeat:
    """The message in ``data`` (bytes); :class:`WireError` for anything else."""
    if isinstance(data, bytearray | memoryview):
        data = bytes(data)
    if not isinstance(data, bytes):
        raise WireError(f"a message is bytes; got {type(data).__name__}")
    if len(data) > MAX_MESSAGE_BYTES:
        raise WireError(f"a message of {len(data)} bytes is over the {MAX_MESSAGE_BYTES} limit")
    msgpack = _msgpack()
    try:
        msg = msgpack.unpackb(data, raw=False, strict_map_key=True, use_list=True)
    except Exception as exc:  # msgpack raises several unrelated kinds for bad bytes
        raise WireError(f"not a msgpack message ({type(exc).__name__}: {exc})") from None
    if not isinstance(msg, dict):
        raise WireError(f"a message is a msgpack map; got {type(msg).__name__}")
    version = msg.get("gsv")
    if version != FORMAT_VERSION or isinstance(version, bool):
        raise WireError(f"unsupported format version {version!r} (this gsv reads version "
                        f"{FORMAT_VERSION})")
    kind = msg.get("kind")
    if kind not in _KINDS:
        raise WireError(f"unknown message kind {kind!r}; expected one of {', '.join(_KINDS)}")
    deployment = _text(msg, "from")
    epoch = _integer(msg, "epoch", 1)
    if kind == "heartbeat":
        last = msg.get("last")
        if not isinstance(last, dict):
            raise WireError("a heartbeat's 'last' is a map of state variable names to sequence "
                            f"numbers; got {type(last).__name__}")
        seqs: dict[str, int] = {}
        for name, seq in last.items():
            if not isinstance(name, str) or not name:
                raise WireError(f"a heartbeat names state variables by strings; got {name!r}")
            if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
                raise WireError(f"a heartbeat's sequence number for {name!r} is an integer "
                                f">= 0; got {seq!r}")
            seqs[name] = seq
        return Heartbeat(deployment, epoch, seqs)
    return Samples(deployment, epoch, _batch(msg), kind == "history")


def _text(msg: dict[str, Any], key: str) -> str:
    v = msg.get(key)
    if not isinstance(v, str) or not v:
        raise WireError(f"'{key}' must be a non-empty string; got {v!r}")
    return v


def _integer(msg: dict[str, Any], key: str, low: int) -> int:
    v = msg.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise WireError(f"'{key}' must be an integer >= {low}; got {v!r}")
    return v


def _floats(msg: dict[str, Any], key: str, count: int, optional: bool) -> FloatArray | None:
    v = msg.get(key)
    if v is None and optional:
        return None
    if not isinstance(v, bytes):
        raise WireError(f"'{key}' must be binary (little-endian float64){' or nil' * optional}; "
                        f"got {type(v).__name__}")
    if len(v) != 8 * count:
        raise WireError(f"'{key}' must hold {count} float64 numbers ({8 * count} bytes); got "
                        f"{len(v)} bytes")
    out: FloatArray = np.frombuffer(v, dtype=_LE).astype(np.float64)
    return out


def _batch(msg: dict[str, Any]) -> ReplicationBatch:
    name = _text(msg, "sv")
    relation = _text(msg, "type")
    since = _integer(msg, "since", 0)
    through = _integer(msg, "through", 0)
    if through < since:
        raise WireError(f"'through' ({through}) is before 'since' ({since})")
    shape = msg.get("shape")
    if (not isinstance(shape, list) or len(shape) > 4 or not all(
            isinstance(d, int) and not isinstance(d, bool) and 1 <= d <= 64 for d in shape)):
        raise WireError(f"'shape' must list a sample's parameter dimensions (1 to 64 each, at "
                        f"most 4); got {shape!r}")
    dof = _integer(msg, "dof", 1)
    if dof > 64:
        raise WireError(f"'dof' must be at most 64; got {dof}")
    times_raw = msg.get("times")
    if not isinstance(times_raw, bytes) or len(times_raw) % 8:
        raise WireError("'times' must be binary holding float64 numbers (a multiple of 8 "
                        "bytes)")
    n = len(times_raw) // 8
    if n > through - since:
        raise WireError(f"a batch after sequence {since} through {through} holds at most "
                        f"{through - since} samples; 'times' holds {n}")
    times = _floats(msg, "times", n, False)
    assert times is not None
    if not np.all(np.isfinite(times)):
        raise WireError("'times' must be finite numbers of seconds")
    size = math.prod(shape)
    params = _floats(msg, "params", n * size, False)
    assert params is not None
    cov = _floats(msg, "cov", n * dof * dof, True)
    rate = _floats(msg, "rate", n * dof, True)
    return ReplicationBatch(
        name, relation, since, through, times, params.reshape((n, *shape)),
        None if cov is None else cov.reshape(n, dof, dof),
        None if rate is None else rate.reshape(n, dof),
    )
