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
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..errors import GSVError
from ..timelines import ReplicationBatch

__all__ = [
    "FORMAT_VERSION",
    "MAX_MESSAGE_BYTES",
    "EdgeSpec",
    "Heartbeat",
    "Samples",
    "StateSpec",
    "Topology",
    "WireError",
    "decode",
    "encode_batch",
    "encode_heartbeat",
    "encode_topology",
]

#: The version every message carries under ``"gsv"``.
FORMAT_VERSION = 1

#: The largest message :func:`decode` accepts (bytes): a bound on what one message can make a
#: receiver allocate.
MAX_MESSAGE_BYTES = 256 * 1024 * 1024

_LE = np.dtype("<f8")
_LEI = np.dtype("<i8")
_KINDS = ("samples", "history", "heartbeat", "topology")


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
    """A decoded ``heartbeat``: the sender, its store epoch, the last sequence number of
    each of its basis state variables, and the topology number of each of its published
    graphs."""

    deployment: str
    epoch: int
    last: dict[str, int]
    graphs: dict[str, int] = field(default_factory=dict)
    #: the sender is closing (its last heartbeat, from ``Deployment.close()``)
    closing: bool = False


@dataclass(frozen=True)
class EdgeSpec:
    """One edge of a published graph: ``frm -> to`` (its ``name``), its source either the
    state variable named ``sv`` or a constant (``params``, ``cov``, ``rate``)."""

    frm: str
    to: str
    name: str | None
    sv: str | None
    params: FloatArray | None = None
    cov: FloatArray | None = None
    rate: FloatArray | None = None


@dataclass(frozen=True)
class StateSpec:
    """How a published state variable is kept, so that its proxies answer as it does."""

    relation: str
    interpolation: str
    extrapolation: str
    on_duplicate: str
    window: float | None


@dataclass(frozen=True)
class Topology:
    """A decoded ``topology``: graph ``graph`` of the sender as of topology number ``tseq``
    (every node, every edge, the constant dependencies between edges by index, and how each
    state variable its edges hold is kept)."""

    deployment: str
    epoch: int
    graph: str
    tseq: int
    relation: str
    shape: tuple[int, ...]
    dof: int
    nodes: tuple[str, ...]
    edges: tuple[EdgeSpec, ...]
    dependencies: tuple[tuple[int, int, FloatArray], ...]
    state_variables: dict[str, StateSpec]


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
        "seqs": _seq_bytes(batch),
    })
    out: bytes = _msgpack().packb(msg, use_bin_type=True)
    return out


def _seq_bytes(batch: ReplicationBatch) -> bytes:
    n = len(batch.times)
    if batch.seqs is not None:
        q = np.asarray(batch.seqs, dtype=_LEI)
    elif n == batch.through - batch.since:
        q = np.arange(batch.since + 1, batch.through + 1, dtype=_LEI)
    else:
        raise WireError(f"a batch of {batch.name!r} after {batch.since} through {batch.through} "
                        f"with {n} samples needs each sample's sequence number (seqs)")
    return q.astype(_LEI).tobytes()


def _dof_of(relation: str, shape: list[int]) -> int:
    """The tangent dimension of a built-in type by name (a batch without covariances or rates
    still says it, for clients that decode without gsv)."""
    from ..relations import Gain, Link, Offset, Transform, Traversability

    for cls in (Transform, Offset, Gain, Link, Traversability):
        if cls.__name__ == relation:
            return int(cls.dof)
    return int(math.prod(shape)) if shape else 1


def encode_heartbeat(deployment: str, epoch: int, last: dict[str, int],
                     graphs: dict[str, int] | None = None, *, closing: bool = False) -> bytes:
    """A ``heartbeat``: the last sequence number of each basis state variable, and the
    topology number of each published graph; ``closing``: the sender's last one (a clean
    close, told apart from a crash)."""
    msg = _header("heartbeat", deployment, epoch)
    for key, table in (("last", last), ("graphs", graphs or {})):
        clean: dict[str, int] = {}
        for name, seq in table.items():
            if not isinstance(name, str) or isinstance(seq, bool) or not isinstance(
                    seq, int | np.integer) or seq < 0:
                raise WireError(f"a heartbeat maps names to sequence numbers (integers >= 0); "
                                f"got {name!r}: {seq!r}")
            clean[name] = int(seq)
        msg[key] = clean
    if closing:
        msg["closing"] = True
    out: bytes = _msgpack().packb(msg, use_bin_type=True)
    return out


def encode_topology(top: Topology) -> bytes:
    """A ``topology`` message (see the module docstring)."""
    msg = _header("topology", top.deployment, top.epoch)
    msg.update({
        "graph": top.graph, "tseq": int(top.tseq), "type": top.relation,
        "shape": list(top.shape), "dof": int(top.dof), "nodes": list(top.nodes),
        "edges": [
            {"from": e.frm, "to": e.to, "name": e.name, "sv": e.sv,
             "value": None if e.sv is not None else {
                 "params": _le_bytes(np.asarray(e.params)),
                 "cov": None if e.cov is None else _le_bytes(e.cov),
                 "rate": None if e.rate is None else _le_bytes(e.rate)}}
            for e in top.edges],
        "deps": [[int(i), int(j), _le_bytes(c)] for i, j, c in top.dependencies],
        "svs": {name: {"type": sp.relation, "interpolation": sp.interpolation,
                       "extrapolation": sp.extrapolation, "on_duplicate": sp.on_duplicate,
                       "window": None if sp.window is None else float(sp.window)}
                for name, sp in top.state_variables.items()},
    })
    out: bytes = _msgpack().packb(msg, use_bin_type=True)
    return out


def decode(data: Any) -> Samples | Heartbeat | Topology:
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
        closing = msg.get("closing", False)
        if not isinstance(closing, bool):
            raise WireError(f"a heartbeat's 'closing' is true or false; got {closing!r}")
        return Heartbeat(deployment, epoch, _seq_map(msg, "last", False),
                         _seq_map(msg, "graphs", True), closing)
    if kind == "topology":
        return _topology(msg, deployment, epoch)
    return Samples(deployment, epoch, _batch(msg), kind == "history")


def _seq_map(msg: dict[str, Any], key: str, optional: bool) -> dict[str, int]:
    table = msg.get(key)
    if table is None and optional:
        return {}
    if not isinstance(table, dict):
        raise WireError(f"a heartbeat's '{key}' is a map of names to sequence numbers; got "
                        f"{type(table).__name__}")
    seqs: dict[str, int] = {}
    for name, seq in table.items():
        if not isinstance(name, str) or not name:
            raise WireError(f"a heartbeat's '{key}' names things by strings; got {name!r}")
        if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
            raise WireError(f"a heartbeat's sequence number for {name!r} is an integer >= 0; "
                            f"got {seq!r}")
        seqs[name] = seq
    return seqs


_MAX_ITEMS = 1_000_000


def _list(msg: dict[str, Any], key: str) -> list[Any]:
    v = msg.get(key)
    if not isinstance(v, list) or len(v) > _MAX_ITEMS:
        raise WireError(f"'{key}' must be a list (of at most {_MAX_ITEMS}); got "
                        f"{type(v).__name__}")
    return v


def _shape_dof(msg: dict[str, Any]) -> tuple[list[int], int]:
    shape = msg.get("shape")
    if (not isinstance(shape, list) or len(shape) > 4 or not all(
            isinstance(d, int) and not isinstance(d, bool) and 1 <= d <= 64 for d in shape)):
        raise WireError(f"'shape' must list a sample's parameter dimensions (1 to 64 each, at "
                        f"most 4); got {shape!r}")
    dof = _integer(msg, "dof", 1)
    if dof > 64:
        raise WireError(f"'dof' must be at most 64; got {dof}")
    return shape, dof


def _topology(msg: dict[str, Any], deployment: str, epoch: int) -> Topology:
    graph = _text(msg, "graph")
    tseq = _integer(msg, "tseq", 1)
    relation = _text(msg, "type")
    shape, dof = _shape_dof(msg)
    size = math.prod(shape)
    nodes = _list(msg, "nodes")
    if not all(isinstance(n, str) and n for n in nodes) or len(set(nodes)) != len(nodes):
        raise WireError("'nodes' must list distinct non-empty node names")
    known = set(nodes)
    edges = []
    for k, e in enumerate(_list(msg, "edges")):
        if not isinstance(e, dict):
            raise WireError(f"edge {k} must be a map; got {type(e).__name__}")
        frm, to = _text(e, "from"), _text(e, "to")
        if frm not in known or to not in known or frm == to:
            raise WireError(f"edge {k} {frm!r} -> {to!r} must join two different listed nodes")
        name, sv = e.get("name"), e.get("sv")
        if name is not None and not isinstance(name, str):
            raise WireError(f"edge {k}'s 'name' must be a string or nil; got {name!r}")
        if sv is not None:
            if not isinstance(sv, str) or not sv:
                raise WireError(f"edge {k}'s 'sv' must name a state variable; got {sv!r}")
            edges.append(EdgeSpec(frm, to, name, sv))
            continue
        value = e.get("value")
        if not isinstance(value, dict):
            raise WireError(f"edge {k} holds neither a state variable ('sv') nor a constant "
                            "('value')")
        params = _floats(value, "params", size, False)
        assert params is not None
        cov = _floats(value, "cov", dof * dof, True)
        rate = _floats(value, "rate", dof, True)
        edges.append(EdgeSpec(frm, to, name, None, params.reshape(shape),
                              None if cov is None else cov.reshape(dof, dof), rate))
    deps = []
    for d in _list(msg, "deps"):
        if not (isinstance(d, list) and len(d) == 3 and all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x < len(edges)
                for x in d[:2]) and d[0] != d[1]):
            raise WireError(f"a dependency is [edge index, other edge index, cross-covariance]; "
                            f"got {d!r}")
        c = _floats({"c": d[2]}, "c", dof * dof, False)
        assert c is not None
        deps.append((d[0], d[1], c.reshape(dof, dof)))
    svs_raw = msg.get("svs")
    if not isinstance(svs_raw, dict):
        raise WireError("'svs' must map state variable names to how they are kept")
    svs = {}
    for name, sp in svs_raw.items():
        if not isinstance(name, str) or not isinstance(sp, dict):
            raise WireError(f"'svs' entry {name!r} must be a map")
        window = sp.get("window")
        if window is not None and (isinstance(window, bool) or not isinstance(
                window, int | float) or not window > 0):
            raise WireError(f"state variable {name!r}: 'window' must be nil or seconds > 0")
        svs[name] = StateSpec(_text(sp, "type"), _text(sp, "interpolation"),
                              _text(sp, "extrapolation"), _text(sp, "on_duplicate"),
                              None if window is None else float(window))
    missing = sorted({e.sv for e in edges if e.sv is not None} - set(svs))
    if missing:
        raise WireError(f"edges hold state variables {missing} that 'svs' does not describe")
    return Topology(deployment, epoch, graph, tseq, relation, tuple(shape), dof, tuple(nodes),
                    tuple(edges), tuple(deps), svs)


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
    out.setflags(write=False)  # (so that the ReplicationBatch made of it need not copy it)
    return out


def _batch(msg: dict[str, Any]) -> ReplicationBatch:
    name = _text(msg, "sv")
    relation = _text(msg, "type")
    since = _integer(msg, "since", 0)
    through = _integer(msg, "through", 0)
    if through < since:
        raise WireError(f"'through' ({through}) is before 'since' ({since})")
    shape, dof = _shape_dof(msg)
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
    if not np.isfinite(times).all():
        raise WireError("'times' must be finite numbers of seconds")
    size = math.prod(shape)
    params = _floats(msg, "params", n * size, False)
    assert params is not None
    cov = _floats(msg, "cov", n * dof * dof, True)
    rate = _floats(msg, "rate", n * dof, True)
    raw = msg.get("seqs")
    if not isinstance(raw, bytes) or len(raw) != 8 * n:
        raise WireError(f"'seqs' must be binary holding {n} little-endian int64 sequence "
                        f"numbers ({8 * n} bytes)")
    seqs = np.frombuffer(raw, dtype=_LEI).astype(np.int64)
    seqs.setflags(write=False)
    if n and (seqs[0] <= since or seqs[-1] != through or (seqs[1:] <= seqs[:-1]).any()):
        raise WireError(f"'seqs' must increase strictly within ({since}, {through}], the last "
                        "being 'through'")
    if not n and through != since:
        raise WireError(f"a batch without samples has 'through' equal to 'since'; got since "
                        f"{since}, through {through}")
    return ReplicationBatch(
        name, relation, since, through, times, params.reshape((n, *shape)),
        None if cov is None else cov.reshape(n, dof, dof),
        None if rate is None else rate.reshape(n, dof), seqs,
    )
