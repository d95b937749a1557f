"""Deployments: one process's basis state variables, published graphs and proxies.

A :class:`Deployment` is the paper's deployment (a rover, the ground): it estimates some states
(its *basis* state variables, written only through it) and mirrors others estimated elsewhere
(*proxies*). Correctness does not rely on the transport, which may lose, duplicate, reorder or
delay anything:

- every basis sample is recorded in the deployment's SQLite store and **committed before it is
  published**, under its sequence number; the store's epoch and the sequence number travel with
  it, so a restarted deployment continues its numbers and never repeats one;
- every ``heartbeat`` seconds the deployment publishes the last committed sequence number of
  each basis state variable and the topology number of each published graph;
- a proxy applies samples idempotently and only as an unbroken prefix (a batch after a gap is
  held back); it asks the basis deployment's queryable for everything after what it holds on
  start, on a gap, when a heartbeat shows it is behind, and when the basis reappears;
- what a proxy received is committed to the proxy deployment's own store, so that a restarted
  proxy deployment answers at once and then catches up from the basis;
- a message that is malformed, of another format version, from a deployment that is not the
  state's basis, with invalid values, going back in time, or from an older store epoch is
  rejected, counted (:attr:`Deployment.stats`) and logged (logger ``gsv.deploy``), and changes
  nothing.

Keys (each name one chunk, see :func:`~gsv.deploy.key_chunk`): samples on
``gsv/<deployment>/sv/<name>``, heartbeats on ``gsv/<deployment>/hb``, topology on
``gsv/<deployment>/graph/<graph>``; queryables ``gsv/<deployment>/hist/<name>?since=<seq>``
(the committed samples after ``since``, in ``history`` messages of at most ``chunk`` samples)
and ``gsv/<deployment>/topo/<graph>`` (the latest topology). docs/deployments.md tells the
whole story, docs/wire-format.md the bytes.
"""

from __future__ import annotations

import collections
import contextlib
import difflib
import logging
import os
import queue
import sqlite3
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, Generic, TypeVar

import numpy as np

from ..api import BasisGSV
from ..errors import GSVError
from ..io import TransformIngest
from ..relations import Gain, Link, Offset, Relationship, Transform, Traversability
from ..timelines import ProxyStateVariable, ReplicationBatch, SampledTimeline, StateVariable
from ._proxy_graph import _MIRROR, ProxyGSV
from ._store import Store, StoredSamples, StoreError
from ._transport import Subscription, Transport, key_chunk, name_of_chunk
from ._wire import (
    EdgeSpec,
    Heartbeat,
    Samples,
    StateSpec,
    Topology,
    WireError,
    decode,
    encode_batch,
    encode_heartbeat,
    encode_topology,
)

__all__ = ["DeployError", "Deployment", "DeploymentWriter", "SourceStatus"]

log = logging.getLogger("gsv.deploy")

R = TypeVar("R", bound=Relationship)

_BUILTIN = {c.__name__: c for c in (Transform, Offset, Gain, Link, Traversability)}


class DeployError(GSVError, ValueError):
    """A deployment asked to do what it cannot: a state variable or graph it cannot publish,
    a name registered twice, a proxy of a state it estimates itself."""


@dataclass(frozen=True)
class SourceStatus:
    """What a deployment knows of a deployment it follows (``Deployment.sources``).

    ``last_heard``: seconds since the last message from it was accepted (any kind: samples,
    heartbeat, topology, an answer to a query); None: never heard. ``silent``: nothing heard
    for ``silence`` seconds (or never, that long after following it began): its proxies may
    be behind, and the deployment asks it for catch-up every ``silence`` seconds until it
    hears it again. ``silences``: how often it fell silent. ``closed``: its last heartbeat
    said it was closing (a clean close, not a crash: it is not counted silent nor asked
    again until it is heard from anew)."""

    name: str
    last_heard: float | None
    silent: bool
    silences: int
    closed: bool = False


@dataclass
class _Basis:
    sv: StateVariable[Any]
    writer: Any
    recorded: int  # sequence number recorded in the store (committed or not)
    committed: int  # sequence number committed (published)
    pending: list[ReplicationBatch] = field(default_factory=list)
    noted: int = 0  # sequence number the deployment knows the state variable reached


@dataclass
class _Published:
    graph: BasisGSV[Any]
    tseq: int
    content: bytes
    version: Any
    message: bytes


@dataclass
class _Follow:
    source: str
    sv: ProxyStateVariable[Any]
    spec: StateSpec | None
    epoch: int | None
    pending: dict[int, ReplicationBatch] = field(default_factory=dict)
    want: bool = True  # a catch-up is due
    asked: float = -np.inf  # when it was last asked (time.monotonic)
    inflight: bool = False  # a question is out (on the asker thread)
    #: what proxy() asked for explicitly (interpolation, window, extrapolation; None: not set)
    requested: tuple[str | None, float | None, str | None] = (None, None, None)
    #: whether a request the basis's spec overrides was warned about
    overridden: bool = False
    #: whether the source's heartbeat was seen not listing this state variable (warned once)
    unlisted: bool = False
    #: the source's samples hold another relationship type (warned once; heartbeats then
    #: ask for no catch-up: its answer would be refused too)
    mistyped: bool = False


@dataclass
class _FollowGraph:
    graph: ProxyGSV
    want: bool = True
    asked: float = -np.inf
    inflight: bool = False
    #: whether the source's heartbeat was seen not listing this GSV (warned once)
    unlisted: bool = False


class DeploymentWriter(Generic[R]):
    """The one handle through which a deployment's estimator updates a basis state variable:
    each update is recorded in the store, committed (per the deployment's ``commit_every``)
    and then published."""

    __slots__ = ("_basis", "_dep")

    def __init__(self, dep: Deployment, basis: _Basis) -> None:
        self._dep = dep
        self._basis = basis

    @property
    def state_variable(self) -> StateVariable[R]:
        sv: StateVariable[R] = self._basis.sv
        return sv

    def update(self, t: float, value: R) -> None:
        """Record the estimate ``value`` at ``t``; when this returns (``commit_every=1``), it
        is committed to the store and published."""
        dep = self._dep
        with dep._out:
            dep._check_open("update")
            self._basis.writer.update(t, value)
            dep._record(self._basis)

    def update_many(self, times: Any, values: R) -> None:
        """Record N estimates at once (one store transaction, one message)."""
        dep = self._dep
        with dep._out:
            dep._check_open("update_many")
            self._basis.writer.update_many(times, values)
            dep._record(self._basis)

    def __repr__(self) -> str:
        return f"DeploymentWriter({self._basis.sv.name!r} of {self._dep.name!r})"


class Deployment:
    """One process's state variables and graphs, replicated with other deployments.

    ``Deployment(name, transport, store=path)``: ``transport`` a :class:`~gsv.deploy.Transport`
    (:class:`~gsv.deploy.ZenohTransport`, or a :class:`~gsv.deploy.MemoryNetwork`'s for
    tests); ``store`` the SQLite file (created if missing; a restarted deployment resumes from
    it). Options:

    - ``durability``: the store's (``"normal"``: a commit survives the process being killed;
      ``"full"``: also power loss; ``"off"``: tests only);
    - ``commit_every``: commit (and publish) after this many samples (1: each update returns
      committed and published); ``max_delay`` seconds bound how long a sample waits;
    - ``heartbeat``: seconds between heartbeats (None: none; proxies then notice a lost last
      message only when the next one arrives);
    - ``catch_up``: False never asks for missed samples (to show what it is for);
    - ``silence``: seconds without a message from a followed deployment after which it counts
      as silent (:attr:`sources`, a warning on the ``gsv.deploy`` logger) and is asked for
      catch-up every ``silence`` seconds until it answers (default: four ``heartbeat``
      periods; None when ``heartbeat`` is None, or given as None: never);
    - ``types``: user relationship types that proxies may hold (built-in ones are known);
    - ``threaded``: True (default) runs a worker thread that applies what arrives and sends
      heartbeats; False leaves it to :meth:`pump` and :meth:`tick` (deterministic tests).
    """

    def __init__(
        self,
        name: str,
        transport: Transport,
        *,
        store: str | os.PathLike[str],
        durability: str = "normal",
        commit_every: int = 1,
        max_delay: float = 0.05,
        heartbeat: float | None = 0.5,
        catch_up: bool = True,
        chunk: int = 20_000,
        query_timeout: float = 2.0,
        types: tuple[type[Relationship], ...] = (),
        threaded: bool = True,
        silence: float | str | None = "auto",
    ) -> None:
        if not isinstance(name, str) or not name:
            raise DeployError(f"a deployment's name is a non-empty string; got {name!r}")
        if not isinstance(transport, Transport):
            raise DeployError(f"transport must be a gsv.deploy.Transport; got "
                              f"{type(transport).__name__}")
        if isinstance(commit_every, bool) or not isinstance(commit_every, int) or \
                commit_every < 1:
            raise DeployError(f"commit_every is an integer >= 1; got {commit_every!r}")
        if heartbeat is not None and not heartbeat > 0:
            raise DeployError(f"heartbeat is seconds > 0 or None; got {heartbeat!r}")
        if not isinstance(chunk, int) or chunk < 1:
            raise DeployError(f"chunk is an integer >= 1; got {chunk!r}")
        if silence == "auto":
            silence = None if heartbeat is None else 4 * float(heartbeat)
        if silence is not None and (isinstance(silence, bool | str)
                                    or not isinstance(silence, int | float) or not silence > 0):
            raise DeployError(f"silence is seconds > 0 or None; got {silence!r}")
        self.name = name
        self.transport = transport
        self.store = Store(store, durability=durability)
        self.epoch = self.store.epoch
        self.commit_every = commit_every
        self.max_delay = float(max_delay)
        self.heartbeat = heartbeat
        self.catch_up = catch_up
        self.chunk = chunk
        self.query_timeout = float(query_timeout)
        self.silence = None if silence is None else float(silence)
        self._types: dict[str, type[Relationship]] = dict(_BUILTIN)
        for t in types:
            self._types[t.__name__] = t
        #: counters: published, received, applied, duplicates, gaps, catch_ups, rejected_*,
        #: and what docs/deployments.md ("What a deployment tells you") lists
        self.stats: collections.Counter[str] = collections.Counter()
        self._out = threading.RLock()  # basis writes: record, commit, publish in order
        self._in = threading.RLock()  # proxies: applied by one thread at a time
        self._basis: dict[str, _Basis] = {}
        self._graphs: dict[str, _Published] = {}
        self._follows: dict[tuple[str, str], _Follow] = {}
        self._follow_graphs: dict[tuple[str, str], _FollowGraph] = {}
        self._sources: dict[str, Subscription] = {}
        self._seen: dict[str, float] = {}  # when each source's last heartbeat came
        self._heard: dict[str, float] = {}  # when each source's last accepted message came
        self._followed: dict[str, float] = {}  # when following each source began
        self._silent: set[str] = set()
        self._silences: collections.Counter[str] = collections.Counter()
        self._probed: dict[str, float] = {}  # when a silent source was last asked
        self._gone: set[str] = set()  # sources whose last heartbeat said they were closing
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._uncommitted = 0
        self._holding = 0  # open transactions: their updates wait for the outermost's end
        self._oldest = 0.0
        self._last_beat = -np.inf
        self._closed = False
        me = key_chunk(name)
        self._prefix = f"gsv/{me}"
        self._served = [
            transport.serve(f"gsv/{me}/hist/*", self._serve_history),
            transport.serve(f"gsv/{me}/topo/*", self._serve_topology),
            # every deployment's heartbeats: those of the sources followed (which
            # _listen's subscriptions leave out), and the others', which reveal a misspelt
            # source or name and a state claimed by two deployments; under this name from
            # another store epoch, a second deployment of the same name is running
            transport.subscribe("gsv/*/hb", self._any_heartbeat),
        ]
        self._beats: collections.Counter[str] = collections.Counter()  # heartbeats heard
        #: heartbeats heard from each source when following each source began
        self._beats_then: dict[str, dict[str, int]] = {}
        #: what was reported once: ("unheard", source), ("claim", sender, name), ...
        self._told: set[tuple[str, ...]] = set()
        self._twins: set[int] = set()
        self._retry = 0.2 if threaded else 0.0
        self._received_commit = 0.0
        self._worker: threading.Thread | None = None
        # catch-up questions wait (up to query_timeout for a source away) on their own thread,
        # so that the worker's heartbeats, max_delay commits and arrivals never wait for them
        self._asks: queue.Queue[tuple[_Follow | _FollowGraph, str] | None] = queue.Queue()
        self._asker: threading.Thread | None = None
        if threaded:
            self._worker = threading.Thread(target=self._run, name=f"gsv-deploy-{name}",
                                            daemon=True)
            self._asker = threading.Thread(target=self._run_asks,
                                           name=f"gsv-deploy-{name}-catch-up", daemon=True)
            self._worker.start()
            self._asker.start()

    # ================================================================== basis side
    def basis(self, sv: StateVariable[R], estimator: str | None = None) -> DeploymentWriter[R]:
        """Estimate ``sv`` here: its history comes back from the store (after a restart), the
        deployment claims its writer (for ``estimator``, default the deployment's name) and
        returns the handle that records, commits and publishes each update."""
        if type(sv) is not StateVariable or not isinstance(sv.timeline, SampledTimeline):
            raise DeployError(
                f"a deployment publishes sampled basis state variables (gsv.StateVariable); "
                f"got {type(sv).__name__} {getattr(sv, 'name', sv)!r}")
        self._check_open("basis")
        with self._out:
            if sv.name in self._basis:
                b = self._basis[sv.name]
                if b.sv is not sv:
                    raise DeployError(f"deployment {self.name!r} already estimates a state "
                                      f"variable named {sv.name!r}")
                return DeploymentWriter(self, b)
            if any(name == sv.name for _, name in self._follows):
                raise DeployError(f"deployment {self.name!r} holds a proxy of {sv.name!r}; a "
                                  "state is estimated in exactly one deployment")
            if sv.writer is not None:
                raise DeployError(
                    f"state variable {sv.name!r} already has a writer ({sv.writer!r}); give "
                    "it to the deployment before claiming one: the deployment's writer is its "
                    "only writer")
            cls = sv.relation_type
            self.store.declare(sv.name, cls.__name__, cls.param_shape, cls.dof, "basis")
            through = self.store.committed_seq(sv.name)
            if through:
                if len(sv) or sv.timeline.sequence:
                    raise DeployError(
                        f"state variable {sv.name!r} holds {len(sv)} samples, and the store "
                        f"{self.store.path} holds its history through sequence {through}: "
                        "give the deployment a new state variable to restore into")
                tl = sv.timeline
                assert isinstance(tl, SampledTimeline)
                if tl.window is not None and tl.on_duplicate == "error":
                    # only what the window keeps (times increase with sequence numbers); the
                    # store keeps the rest, for catch-up answers
                    got = self.store.recent(sv.name, tl.window)
                else:
                    got = self.store.samples(sv.name, committed=True)
                sv.restore(got.seqs, got.times, got.params, got.covariances, got.derivatives,
                           through=through)
                log.info("%s: %s restored from the store (%d samples, sequence %d)", self.name,
                         sv.name, len(got.seqs), through)
            writer = sv.claim_writer(estimator or self.name)
            b = _Basis(sv, writer, through, through, noted=through)
            self._basis[sv.name] = b
            if sv.timeline.sequence > through:  # samples recorded before it was given here
                self._record(b)
                self.flush()
            return DeploymentWriter(self, b)

    @contextlib.contextmanager
    def transaction(self) -> Iterator[None]:
        """Updates made inside are committed and published together at the end (one store
        transaction, one message per state variable): a TFMessage of many frames, a
        filter's whole state. A process killed inside commits none of them (frames never out
        of step). Nested ones end with the outermost; the worker's timed commits wait."""
        self._check_open("transaction")
        with self._out:
            self._holding += 1
            try:
                yield
            finally:
                self._holding -= 1
                if not self._holding and self._uncommitted and not self._closed:
                    self.flush()

    def ingest(self, name: str = "tf", **kwargs: Any) -> TransformIngest:
        """A :class:`~gsv.io.TransformIngest` whose graph this deployment publishes (other
        deployments mirror it with ``proxy_graph(this name, name, gsv.Transform)``): every
        state variable it makes is a basis of this deployment, each ``add`` is one
        :meth:`transaction`, and after a restart on the same store its frames resume from
        their histories (static frames come again from ``/tf_static``). ``kwargs`` are
        TransformIngest's (``window``, ``epoch_ns``, ``invalid``)."""
        self._check_open("ingest")
        for bad in ("gsv", "writer"):
            if bad in kwargs:
                raise DeployError(f"Deployment.ingest makes the graph and its writers; it takes "
                                  f"no {bad}=")
        ingest = _DeployedIngest(self, name=name, writer=self.basis, **kwargs)
        restored = []
        for sv_name, (relation, _, _) in sorted(self.store.state_variables().items()):
            if (relation != "Transform" or self.store.role(sv_name) != "basis"
                    or not sv_name.startswith("tf:") or sv_name in self._basis):
                continue
            sv: StateVariable[Transform] = StateVariable(
                sv_name, Transform, on_duplicate="replace", window=ingest.window)
            self.basis(sv)  # its history from the store
            if len(sv):
                restored.append(sv)
        ingest.resume(restored)
        self.publish_graph(ingest.gsv)
        return ingest

    def writer(self, name: str) -> DeploymentWriter[Any]:
        """The handle of basis state variable ``name`` (e.g. one a published graph holds)."""
        b = self._basis.get(name)
        if b is None and self._graphs:  # on an edge added since the worker's last look
            with self._out:
                for pub in list(self._graphs.values()):
                    self._check_graph(pub)
            b = self._basis.get(name)
        if b is None:
            raise DeployError(f"deployment {self.name!r} estimates no state variable {name!r}; "
                              f"it estimates {sorted(self._basis)}")
        return DeploymentWriter(self, b)

    def publish_graph(self, graph: BasisGSV[Any]) -> None:
        """Publish ``graph``'s topology and dependencies (and keep publishing their changes):
        other deployments mirror it with :meth:`proxy_graph`. Its edges hold constants or
        sampled state variables; those not yet given to :meth:`basis` are given now."""
        if type(graph) is not BasisGSV:
            raise DeployError(f"a deployment publishes basis GSVs (gsv.BasisGSV); got "
                              f"{type(graph).__name__}")
        self._check_open("publish_graph")
        with self._out:
            have = self._graphs.get(graph.name)
            if have is not None and have.graph is not graph:
                raise DeployError(f"deployment {self.name!r} already publishes a GSV named "
                                  f"{graph.name!r}")
            top = self._snapshot(graph, raise_=True)
            assert top is not None
            stored = self.store.graph(self.name, graph.name)
            tseq = 0 if stored is None else stored[0]
            pub = _Published(graph, tseq, b"", None, b"")
            self._graphs[graph.name] = pub
            if stored is not None:
                pub.content = self._content(top)
                pub.message = stored[2]
                if self._content(decode_topology(stored[2])) != pub.content:
                    pub.content = b""
            self._check_graph(pub, top)

    def _snapshot(self, graph: BasisGSV[Any], raise_: bool) -> Topology | None:
        """``graph`` as a topology message's content (tseq 0), or None (logged) when it cannot
        be published and ``raise_`` is False."""
        try:
            return self._describe(graph)
        except DeployError as exc:
            if raise_:
                raise
            self.stats["unpublishable_graph"] += 1
            log.error("%s: GSV %r not published: %s", self.name, graph.name, exc)
            return None

    def _describe(self, graph: BasisGSV[Any]) -> Topology:
        cls = graph.relation_type
        ids: dict[int, int] = {}
        edges: list[EdgeSpec] = []
        svs: dict[str, StateSpec] = {}
        for k, e in enumerate(graph.edges):
            ids[e.id] = k
            src = e.source
            if isinstance(src, Relationship):
                edges.append(EdgeSpec(e.frm, e.to, e.name, None, np.array(src.params),
                                      np.array(src.covariance) if src.has_covariance else None,
                                      None if src.derivative is None else
                                      np.array(src.derivative)))
                continue
            if not isinstance(src, StateVariable):
                raise DeployError(
                    f"edge {e.frm}->{e.to} of GSV {graph.name!r} holds a "
                    f"{type(src).__name__}; a deployment replicates constants and sampled "
                    "state variables (make the timeline's values a StateVariable's samples, "
                    "or publish the data source itself)")
            if src.name not in self._basis:
                self.basis(src)
            edges.append(EdgeSpec(e.frm, e.to, e.name, src.name))
            tl = src.timeline
            assert isinstance(tl, SampledTimeline)
            svs[src.name] = StateSpec(cls.__name__, str(tl.interpolation), str(tl.extrapolation),
                                      str(tl.on_duplicate), tl.window)
        deps = []
        for (a, b), c in graph._dependency_table().items():
            if not isinstance(c, np.ndarray):
                raise DeployError(
                    f"GSV {graph.name!r}: a time-varying dependency ({type(c).__name__}) "
                    "cannot be replicated yet; set constant cross-covariances")
            deps.append((ids[a], ids[b], np.array(c, dtype=np.float64)))
        return Topology(self.name, self.epoch, graph.name, 0, cls.__name__, cls.param_shape,
                        cls.dof, tuple(graph.nodes), tuple(edges), tuple(deps), svs)

    @staticmethod
    def _content(top: Topology) -> bytes:
        return encode_topology(Topology(
            "-", 1, top.graph, 0, top.relation, top.shape, top.dof, top.nodes, top.edges,
            top.dependencies, top.state_variables))

    def _check_graph(self, pub: _Published, top: Topology | None = None) -> None:
        """Publish ``pub``'s graph again if its content changed (under ``_out``)."""
        version = pub.graph._version_key()
        if top is None:
            if version == pub.version:
                return
            top = self._snapshot(pub.graph, raise_=False)
            if top is None:
                return
        pub.version = version
        content = self._content(top)
        if content == pub.content:
            return
        pub.tseq += 1
        pub.content = content
        msg = encode_topology(Topology(
            self.name, self.epoch, top.graph, pub.tseq, top.relation, top.shape, top.dof,
            top.nodes, top.edges, top.dependencies, top.state_variables))
        pub.message = msg
        self.store.put_graph(self.name, top.graph, pub.tseq, self.epoch, msg)
        self.flush()  # the topology's state variables' samples go first, then the topology
        self._publish(f"{self._prefix}/graph/{key_chunk(top.graph)}", msg)

    def _record(self, b: _Basis) -> None:
        """Note what ``b`` holds beyond what was noted (under ``_out``), then commit and
        publish if enough waits. With ``commit_every`` above 1 the new samples are taken into
        the store at the commit, as one chunk (a state variable with a ``window`` gives them
        at once: the window might drop them before)."""
        tl = b.sv.timeline
        seq = tl.sequence  # type: ignore[attr-defined]
        if seq == b.noted:
            return
        if not self._uncommitted:
            self._oldest = time.monotonic()
        self._uncommitted += seq - b.noted
        b.noted = seq
        if self.commit_every == 1 or tl.window is not None:  # type: ignore[attr-defined]
            self._capture(b)
        if self._uncommitted >= self.commit_every and not self._holding:
            self.flush()

    def _capture(self, b: _Basis) -> None:
        """Record in the store (not yet committed) what ``b`` holds beyond ``b.recorded``."""
        if b.noted == b.recorded:
            return
        batch = b.sv.replication_batch(b.recorded)
        self.store.record(b.sv.name, batch.seqs, batch.times, batch.params, batch.covariances,
                          batch.derivatives, through=batch.through)
        b.recorded = batch.through
        b.pending.append(batch)

    def flush(self) -> None:
        """Commit what is recorded, then publish it."""
        with self._out:
            for b in self._basis.values():
                self._capture(b)
            self.store.commit()
            self._uncommitted = 0
            for b in self._basis.values():
                if not b.pending:
                    continue
                pending, b.pending = b.pending, []
                b.committed = b.recorded
                for joined in _joined(pending):
                    for batch in _split(joined, self._fit(joined)):
                        msg = encode_batch(batch, self.name, self.epoch)
                        self._publish(f"{self._prefix}/sv/{key_chunk(batch.name)}", msg)
                        self.stats["published"] += len(batch)

    def _fit(self, batch: ReplicationBatch) -> int:
        """How many of ``batch``'s samples one message may hold."""
        if not len(batch):
            return self.chunk
        per = 16 + int(batch.params[0].nbytes)
        for extra in (batch.covariances, batch.derivatives):
            per += 0 if extra is None else int(extra[0].nbytes)
        return self._per_message(per)

    def _per_message(self, sample_bytes: int) -> int:
        """How many samples of ``sample_bytes`` (with time and sequence number) one message
        may hold: ``chunk``, fewer when the transport limits a message's size."""
        limit = self.transport.max_message
        if limit is None:
            return self.chunk
        return max(1, min(self.chunk, (limit - 4096) // sample_bytes))

    def _publish(self, key: str, payload: bytes) -> None:
        try:
            self.transport.publish(key, payload)
        except Exception as exc:  # a transport down: the store has it, catch-up will send it
            self.stats["publish_failed"] += 1
            log.warning("%s: publishing on %s failed (%s); proxies will catch up", self.name,
                        key, exc)

    def send_heartbeat(self, *, closing: bool = False) -> None:
        """Publish a heartbeat now (the worker does every ``heartbeat`` seconds); ``closing``:
        the last one, which :meth:`close` sends."""
        with self._out:
            last = {name: b.committed for name, b in self._basis.items()}
            graphs = {name: p.tseq for name, p in self._graphs.items()}
        self._publish(f"{self._prefix}/hb", encode_heartbeat(self.name, self.epoch, last, graphs,
                                                             closing=closing))
        self._last_beat = time.monotonic()

    # ------------------------------------------------------------------ queryables
    def _serve_history(self, key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        if self._closed:
            return []
        try:
            return self._history(key, params)
        except sqlite3.ProgrammingError:
            if self.closed:  # a query that raced with close(): no answer
                return []
            raise

    def _history(self, key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        name = name_of_chunk(key.rsplit("/", 1)[-1])
        try:
            since = int(params.get("since", "0"))
            if since < 0:
                raise ValueError(since)
        except ValueError:
            self.stats["rejected_query"] += 1
            log.warning("%s: history query %s with since=%r refused", self.name, key,
                        params.get("since"))
            return []
        b = self._basis.get(name)
        if b is None:
            return []
        through = self.store.committed_seq(name)
        if since > through:  # the asker holds numbers of another epoch of ours: all of it
            since = 0
        out = []
        cls = b.sv.relation_type
        chunk = self._per_message(  # at most: with covariance and rate
            16 + 8 * (int(np.prod(cls.param_shape)) + cls.dof * cls.dof + cls.dof))
        # samples the basis replaced (on_duplicate="replace") by a later one in the answer
        # stay out: the replacement goes instead, and a batch holds one sample per time
        drop = self.store.superseded(name, since, through, committed=True)
        start = pos = since  # the next batch's since; where the next read starts
        while True:  # at least one answer, empty when nothing is after since
            got = self.store.samples(name, pos, committed=True, limit=chunk)
            # committed after ``through`` was read (the basis is writing): those go out live,
            # or in the next answer; this one ends at ``through``
            inside = got.seqs <= through
            full = len(got.seqs) == chunk and bool(inside.all())
            if full:
                pos = int(got.seqs[-1])
                full = pos < through
            keep = inside & ~np.isin(got.seqs, drop) if len(drop) else inside
            kept = got.seqs[keep]
            if full and not len(kept):
                continue  # a whole chunk replaced later on: nothing to send for it
            end = int(kept[-1]) if full else through
            if not bool(keep.all()):
                got = StoredSamples(got.name, got.relation, kept, got.times[keep],
                                    got.params[keep],
                                    None if got.covariances is None else got.covariances[keep],
                                    None if got.derivatives is None else got.derivatives[keep])
            batch = ReplicationBatch(name, cls.__name__, start, end, got.times, got.params,
                                     got.covariances, got.derivatives, got.seqs)
            out.append((f"{self._prefix}/hist/{key_chunk(name)}",
                        encode_batch(batch, self.name, self.epoch, history=True)))
            start = end
            if not full:
                break
        self.stats["served"] += 1
        return out

    def _serve_topology(self, key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        if self._closed:
            return []
        name = name_of_chunk(key.rsplit("/", 1)[-1])
        pub = self._graphs.get(name)
        if pub is None or not pub.message:
            return []
        return [(f"{self._prefix}/topo/{key_chunk(name)}", pub.message)]

    # ================================================================== proxy side
    def proxy(self, source: str, name: str, relation_type: type[R], *,
              interpolation: str | None = None, window: float | None = None,
              extrapolation: str = "raise") -> ProxyStateVariable[R]:
        """A proxy of state variable ``name`` estimated in deployment ``source``, kept current
        (restored from this deployment's store first, then caught up from the source)."""
        self._check_open("proxy")
        spec = StateSpec(relation_type.__name__, interpolation or "", extrapolation, "replace",
                         window)
        with self._in:
            f = self._follow(source, name, relation_type, spec, user=True)
            requested = (interpolation, window, None if extrapolation == "raise" else
                         extrapolation)
            if requested != (None, None, None):
                f.requested = requested
                self._check_requested(f)
            return f.sv

    def proxy_graph(self, source: str, name: str, relation_type: type[Relationship]
                    ) -> ProxyGSV:
        """A :class:`ProxyGSV` mirroring GSV ``name`` that deployment ``source`` publishes:
        its topology, dependencies and (through proxies) values; restored from this
        deployment's store first, then kept current."""
        self._check_open("proxy_graph")
        with self._in:
            got = self._follow_graphs.get((source, name))
            if got is not None:
                if got.graph.relation_type is not relation_type:
                    raise DeployError(
                        f"deployment {self.name!r} already mirrors GSV {name!r} of {source!r} "
                        f"holding {got.graph.relation_type.__name__}, not "
                        f"{getattr(relation_type, '__name__', relation_type)}")
                return got.graph
            if source == self.name:
                raise DeployError(f"deployment {self.name!r} cannot mirror its own GSV {name!r}")
            pg = ProxyGSV(name, relation_type, source, _key=_MIRROR)
            self._follow_graphs[(source, name)] = _FollowGraph(pg)
            self._listen(source)
            stored = self.store.graph(source, name)
            if stored is not None:
                try:
                    self._apply_topology(decode_topology(stored[2]), restoring=True)
                except (GSVError, WireError) as exc:
                    log.warning("%s: stored topology of %s/%s not restored: %s", self.name,
                                source, name, exc)
            return pg

    def _follow(self, source: str, name: str, cls: type[Relationship], spec: StateSpec,
                user: bool) -> _Follow:
        with self._in:
            f = self._follows.get((source, name))
            if f is not None:
                if f.sv.relation_type is not cls:
                    raise DeployError(f"{source}/{name} is followed holding "
                                      f"{f.sv.relation_type.__name__}, not {cls.__name__}")
                if not user:
                    f.spec = spec  # as its basis keeps it (the topology says)
                    self._follow_spec(f, spec)
                return f
            if source == self.name or name in self._basis:
                raise DeployError(f"deployment {self.name!r} estimates {name!r} itself; a "
                                  "proxy mirrors a state estimated in another deployment")
            if any(n == name for _, n in self._follows):
                raise DeployError(f"deployment {self.name!r} already follows a state variable "
                                  f"named {name!r} from another deployment")
            sv: ProxyStateVariable[Any] = ProxyStateVariable(
                name, cls, source=source, interpolation=spec.interpolation or None,  # type: ignore[arg-type]
                window=spec.window, extrapolation=spec.extrapolation)  # type: ignore[arg-type]
            self.store.declare(name, cls.__name__, cls.param_shape, cls.dof, "proxy")
            stored_source, stored_epoch = self.store.source(name)
            epoch = None
            if stored_source == source:
                through = self.store.last_seq(name)
                ordered = spec.on_duplicate == "error"  # its basis's times increase
                got = (self.store.recent(name, spec.window) if ordered and spec.window
                       is not None else self.store.samples(name))
                if through:
                    sv.restore(got.seqs, got.times, got.params, got.covariances,
                               got.derivatives, through=through)
                epoch = stored_epoch
            elif stored_source is not None:
                self.store.forget(name)
            f = _Follow(source, sv, spec if not user else None, epoch)
            self._follows[(source, name)] = f
            self._listen(source)
            return f

    def _follow_spec(self, f: _Follow, spec: StateSpec) -> bool:
        """Make ``f``'s proxy interpolate, keep and extrapolate as its basis does (``spec``,
        from a topology); returns whether that changed anything."""
        sv = f.sv
        was = _policy(sv)
        grew = was[1] is not None and (spec.window is None or spec.window > was[1])
        if not sv._follow_spec(spec.interpolation or None,  # type: ignore[arg-type]
                               spec.window, spec.extrapolation):  # type: ignore[arg-type]
            return False
        self.stats["spec_changes"] += 1
        log.info("%s: proxy %s/%s now %s as its basis does (was %s)", self.name, f.source,
                 sv.name, _show_policy(_policy(sv)), _show_policy(was))
        if grew and self.store.last_seq(sv.name):  # the window keeps more: from the store
            got = self.store.samples(sv.name)
            sv.restore(got.seqs, got.times, got.params, got.covariances, got.derivatives,
                       through=max(sv.received, self.store.last_seq(sv.name)))
        self._check_requested(f)
        return True

    def _check_requested(self, f: _Follow) -> None:
        """Warn (once per proxy) when what ``proxy()`` asked for differs from what the basis
        publishes, which the proxy follows."""
        if f.spec is None or f.overridden:
            return
        have = _policy(f.sv)
        asked = tuple(a if a is not None else h for a, h in zip(f.requested, have, strict=True))
        if asked != have:
            f.overridden = True
            self.stats["spec_overridden"] += 1
            log.warning("%s: proxy(%r, %r) asked for %s, but deployment %r keeps %r %s (its "
                        "published GSVs say so): the proxy follows its basis, so that it "
                        "answers as the basis does", self.name, f.source, f.sv.name,
                        _show_policy(asked), f.source, f.sv.name, _show_policy(have))

    def _listen(self, source: str) -> None:
        if source not in self._sources:
            self._followed[source] = time.monotonic()
            self._beats_then[source] = dict(self._beats)
            # samples and topologies (gsv/<source>/sv/<name>, .../graph/<graph>); its
            # heartbeats come with everyone's (gsv/*/hb)
            self._sources[source] = self.transport.subscribe(
                f"gsv/{key_chunk(source)}/*/*", self._arrived)

    def _arrived(self, key: str, payload: bytes) -> None:
        """The transport's callback: only queue (the worker, or :meth:`pump`, applies)."""
        self._inbox.put((key, payload))

    def _any_heartbeat(self, key: str, payload: bytes) -> None:
        """The transport's callback for every deployment's heartbeat: one under this
        deployment's own name is checked for a twin at once, the others are queued."""
        chunks = key.split("/")
        if len(chunks) == 3 and name_of_chunk(chunks[1]) == self.name:
            self._own_name_heartbeat(key, payload)
        else:
            self._inbox.put((key, payload))

    def pump(self, limit: int | None = None) -> int:
        """Apply what arrived (at most ``limit`` messages), then catch up where due; returns
        how many messages were handled. The worker thread calls it; call it yourself with
        ``threaded=False``."""
        n = 0
        with self._in:
            arrived: list[Samples | Heartbeat | Topology] = []
            while limit is None or n < limit:
                try:
                    key, payload = self._inbox.get_nowait()
                except queue.Empty:
                    break
                msg = self._decoded(key, payload)
                if msg is not None:
                    arrived.append(msg)
                n += 1
            for msg, parts in _coalesced(arrived):
                self._dispatch(msg, parts)
        self._catch_up_due()
        with self._in:
            if not self._closed:
                self._commit_received(force=self._worker is None)
        return n

    def _commit_received(self, force: bool) -> None:
        """Commit what proxies received: at once when ``force``, else at most every
        ``max_delay`` seconds (a proxy's store is for its restart; the basis has it all)."""
        now = time.monotonic()
        if force or now - self._received_commit >= self.max_delay:
            self.store.commit()  # (also commits basis samples recorded meanwhile: harmless)
            self._received_commit = now

    def tick(self) -> None:
        """Time-driven work: commit and publish samples waiting longer than ``max_delay``,
        publish changed graphs, send the heartbeat when due. The worker thread calls it."""
        with self._out:
            if self._uncommitted and time.monotonic() - self._oldest >= self.max_delay:
                self.flush()
        with self._in:
            self._commit_received(force=False)
        with self._out:
            for pub in list(self._graphs.values()):
                self._check_graph(pub)
        if self.heartbeat is not None and time.monotonic() - self._last_beat >= self.heartbeat:
            self.send_heartbeat()

    def _run(self) -> None:
        step = 0.01 if self.heartbeat is None else min(0.01, self.heartbeat / 4)
        while not self._closed:
            try:
                item: tuple[str, bytes] | None = self._inbox.get(timeout=step)
            except queue.Empty:
                item = None
            try:
                if item is not None:
                    with self._in:
                        self._handle(*item)
                self.pump()
                self.tick()
            except Exception:  # the worker never dies of one bad turn
                self.stats["worker_errors"] += 1
                log.exception("%s: worker", self.name)

    # ------------------------------------------------------------------ applying
    def _reject(self, why: str, msg: str, *args: Any, once: tuple[str, ...] | None = None
                ) -> None:
        """Count a rejected message in ``stats["rejected_<why>"]`` and log it; with ``once``,
        only the first message of that kind is logged (the rest are counted)."""
        self.stats[f"rejected_{why}"] += 1
        if once is not None:
            if once in self._told:
                return
            self._told.add(once)
        log.warning("%s: rejected (%s): " + msg, self.name, why, *args)

    def _rival(self, sender: str, name: str, what: str) -> tuple[str, tuple[Any, ...]]:
        """The warning (format and arguments) for ``sender`` claiming state variable
        ``name`` (by its ``what``: samples, heartbeat), which this deployment estimates
        itself or follows from another deployment."""
        if name in self._basis:
            return ("deployment %r claims to estimate %r (in its %s), which this deployment, "
                    "%r, estimates: a state is estimated in exactly one deployment; proxies "
                    "of %r follow whichever of %r and %r they name (make it a proxy in one "
                    "of them)", (sender, name, what, self.name, name, self.name, sender))
        src = next(s for s, n in self._follows if n == name)
        heard = "" if src in self._seen or src in self._heard else ", never heard so far"
        return ("deployment %r claims to estimate %r (in its %s), but this deployment "
                "follows %r from deployment %r (proxy(%r, %r)%s) and ignores %r for it: "
                "either the proxy names the wrong source (make it proxy(%r, %r)) or two "
                "deployments estimate %r", (sender, name, what, name, src, src, name, heard,
                                             sender, sender, name, name))

    def _handle(self, key: str, payload: bytes, confirmed: bool = False) -> None:
        """Decode and apply one message (``confirmed``: it answers a query of ours to its
        sender, so a new store epoch it carries is believed)."""
        msg = self._decoded(key, payload)
        if msg is not None:
            self._dispatch(msg, None, confirmed)

    def _decoded(self, key: str, payload: bytes) -> Samples | Heartbeat | Topology | None:
        """The message, or None (counted and logged) when it is malformed or its key names
        another sender."""
        self.stats["received"] += 1
        try:
            msg = decode(payload)
        except WireError as exc:
            self._reject("malformed", "%s: %s", key, exc)
            return None
        chunks = key.split("/")
        if len(chunks) < 3 or name_of_chunk(chunks[1]) != msg.deployment:
            self._reject("authority", "message on %s says it is from %r", key, msg.deployment)
            return None
        return msg

    def _dispatch(self, msg: Samples | Heartbeat | Topology,
                  parts: list[ReplicationBatch] | None, confirmed: bool = False) -> None:
        self._hear(msg.deployment)
        if isinstance(msg, Samples):
            self._on_samples(msg, parts, confirmed)
        elif isinstance(msg, Heartbeat):
            self._on_heartbeat(msg)
        else:
            self._on_topology(msg, confirmed)

    def _epoch_ok(self, f: _Follow, epoch: int, confirmed: bool = False) -> bool:
        """Whether a message of store epoch ``epoch`` may be applied to ``f``. A newer epoch
        (the basis lost its store: its numbers start again) is believed only from an answer
        to our own query (``confirmed``): a message on the wire claiming one makes the proxy
        ask, and is not applied, so that no single message can wipe a proxy."""
        if f.epoch == epoch:
            return True
        if f.epoch is not None and epoch < f.epoch:
            self._reject("stale_epoch", "%s/%s from store epoch %d, older than %d", f.source,
                         f.sv.name, epoch, f.epoch)
            return False
        if f.epoch is not None and not confirmed:
            self.stats["unconfirmed_epoch"] += 1
            f.want = True  # ask the basis: its answer says which epoch is current
            return False
        if f.epoch is not None:  # the basis started another store: its numbers start again
            log.warning("%s: %s/%s: the basis store changed epoch (%d -> %d); the proxy's "
                        "history is replaced by the new one", self.name, f.source, f.sv.name,
                        f.epoch, epoch)
            self.stats["epoch_changes"] += 1
            cls = f.sv.relation_type
            f.sv.restore(np.zeros(0, np.int64), np.zeros(0), np.zeros((0, *cls.param_shape)),
                         through=0)
            self.store.forget(f.sv.name)
            f.pending.clear()
        f.epoch = epoch
        self.store.set_source(f.sv.name, f.source, epoch)
        f.want = True
        return True

    def _on_samples(self, msg: Samples, parts: list[ReplicationBatch] | None = None,
                    confirmed: bool = False) -> None:
        batch = msg.batch
        f = self._follows.get((msg.deployment, batch.name))
        if f is None:
            if batch.name in self._basis:
                text, args = self._rival(msg.deployment, batch.name, "samples")
                self._reject("conflict", text, *args,
                             once=("claim", msg.deployment, batch.name))
            elif any(n == batch.name for _, n in self._follows):
                text, args = self._rival(msg.deployment, batch.name, "samples")
                self._reject("authority", text, *args,
                             once=("claim", msg.deployment, batch.name))
            else:
                self.stats["unfollowed"] += 1
            return
        if batch.relation != f.sv.relation_type.__name__:
            self._mistyped(f, batch.relation)
            return
        f.mistyped = False
        if self._epoch_ok(f, msg.epoch, confirmed):
            self._offer(f, batch, parts)

    def _mistyped(self, f: _Follow, relation: str) -> None:
        """``f``'s source sends samples of another relationship type than its proxy holds:
        refused (``stats["rejected_type"]``), warned once per proxy."""
        self.stats["rejected_type"] += 1
        f.mistyped = True
        if ("type", f.source, f.sv.name) in self._told:
            return
        self._told.add(("type", f.source, f.sv.name))
        held = f.sv.relation_type.__name__
        fix = (f"gsv.{relation}" if relation in _BUILTIN else
               f"{relation} (and give its class to Deployment(types=...))")
        log.warning("%s: proxy(%r, %r, %s) holds %s, but deployment %r estimates %r as a %s: "
                    "its samples are refused (counted in stats['rejected_type']); make the "
                    "proxy with %s", self.name, f.source, f.sv.name,
                    f"gsv.{held}" if held in _BUILTIN else held, held, f.source, f.sv.name,
                    relation, fix)

    def _offer(self, f: _Follow, batch: ReplicationBatch,
               parts: list[ReplicationBatch] | None = None) -> None:
        """Apply ``batch`` if it continues what ``f`` holds (else keep it for later); a
        coalesced batch (``parts``) that is refused is offered part by part, so that exactly
        the bad messages are refused."""
        sv = f.sv
        if batch.through <= sv.received:
            self.stats["duplicates"] += 1
            return
        if batch.since > sv.received:
            self.stats["gaps"] += 1
            if len(f.pending) < 10_000:
                f.pending[batch.since] = batch
            f.want = True
            return
        if not self._apply(f, batch, parts is None):
            for part in parts or ():
                self._offer(f, part)
        while f.pending:
            ready = [s for s in f.pending if s <= sv.received]
            if not ready:
                break
            for s in sorted(ready):
                b = f.pending.pop(s)
                if b.through > sv.received:
                    self._apply(f, b)

    def _apply(self, f: _Follow, batch: ReplicationBatch, count: bool = True) -> bool:
        """Apply ``batch`` to ``f``'s proxy and store; False when it is refused (counted and
        logged only if ``count``)."""
        sv = f.sv
        spec = f.spec
        if spec is not None and spec.on_duplicate == "error" and len(batch):
            assert batch.seqs is not None
            new = batch.seqs > sv.received
            tt = batch.times[new]
            last = sv.latest_time() if len(sv) else -np.inf
            if len(tt) and (tt[0] <= last or np.any(np.diff(tt) <= 0)):
                if count:
                    self._reject("back_in_time", "%s/%s: samples at or before t=%r",
                                 f.source, sv.name, last)
                return False
        try:
            added = sv.receive(batch)
        except GSVError as exc:
            if count:
                self._reject("invalid", "%s/%s: %s", f.source, sv.name, exc)
            return False
        try:
            self.store.record(sv.name, batch.seqs, batch.times, batch.params, batch.covariances,
                              batch.derivatives, through=batch.through)
        except StoreError as exc:
            self.stats["store_errors"] += 1
            log.error("%s: %s", self.name, exc)
        self.stats["applied"] += added
        return True

    def _own_name_heartbeat(self, key: str, payload: bytes) -> None:
        """The transport's callback for heartbeats published under this deployment's name:
        one of another store epoch comes from a twin (counted ``name_conflicts``, logged as
        an error once per twin)."""
        try:
            hb = decode(payload)
        except WireError:
            return
        if (not isinstance(hb, Heartbeat) or hb.deployment != self.name
                or hb.epoch == self.epoch or self._closed):
            return
        self.stats["name_conflicts"] += 1
        if hb.epoch not in self._twins:
            self._twins.add(hb.epoch)
            log.error("%s: another deployment named %r is running (store epoch %d; this one's "
                      "is %d): proxies follow only the one that began last; give each "
                      "deployment its own name", self.name, self.name, hb.epoch, self.epoch)

    def _hear(self, src: str) -> None:
        """A message from ``src`` was accepted: it is not silent (any more)."""
        now = time.monotonic()
        self._heard[src] = now
        self._gone.discard(src)
        if src in self._silent:
            self._silent.discard(src)
            log.warning("%s: deployment %r heard again; catching up", self.name, src)
            self._want_all(src)

    def _want_all(self, src: str) -> None:
        for (s, _), f in self._follows.items():
            if s == src:
                f.want = True
        for (s, _), fg in self._follow_graphs.items():
            if s == src:
                fg.want = True

    def _check_silence(self, now: float) -> None:
        """Mark the sources silent that said nothing for ``silence`` seconds (warned once per
        silence), and ask each of them again every ``silence`` seconds: one question per
        source (a catch-up of one of its proxies or mirrored GSVs; when it answers, it is
        heard again and every other one is asked), so that an unreachable source costs one
        query timeout per period, and a link that recovers is caught up without waiting for
        a new live message."""
        if self.silence is None:
            return
        for src, began in list(self._followed.items()):
            if src in self._gone:
                continue  # closed cleanly: not silent, not asked (until heard from anew)
            last = self._heard.get(src, began)
            if now - last < self.silence:
                continue
            if src not in self._silent:
                self._silent.add(src)
                self._silences[src] += 1
                self.stats["silences"] += 1
                heard = ("never heard" if src not in self._heard else
                         f"nothing heard for {now - last:.1f} s")
                log.warning("%s: deployment %r is silent (%s; silence=%s s): its proxies may "
                            "be behind; asking it again every %s s", self.name, src, heard,
                            self.silence, self.silence)
                self._probed[src] = now  # (a question is due now: below)
            elif now - self._probed.get(src, -np.inf) < self.silence:
                continue
            self._probed[src] = now
            if not self.catch_up:
                continue
            probe = next((f for (s, _), f in self._follows.items() if s == src), None)
            if probe is not None:
                probe.want, probe.asked = True, -np.inf
                continue
            graph = next((fg for (s, _), fg in self._follow_graphs.items() if s == src), None)
            if graph is not None:
                graph.want, graph.asked = True, -np.inf

    @property
    def sources(self) -> dict[str, SourceStatus]:
        """What this deployment knows of each deployment it follows (a proxy or a mirrored
        GSV of it): when it was last heard, and whether it is silent (see ``silence``)."""
        with self._in:
            now = time.monotonic()  # (read under the lock: the worker notes arrivals under it)
            return {src: SourceStatus(
                src, None if src not in self._heard else now - self._heard[src],
                src in self._silent, self._silences[src], src in self._gone)
                for src in self._followed}

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        src = hb.deployment
        if hb.closing and src in self._followed:
            self._gone.add(src)  # (after its _hear: a clean close, not silent)
            self._silent.discard(src)
            log.info("%s: deployment %r closed", self.name, src)
        now = time.monotonic()
        was = self._seen.get(src)
        self._seen[src] = now
        back = was is None or (self.heartbeat is not None and now - was > 3 * self.heartbeat)
        self._beats[src] += 1
        followed = {n: s for s, n in self._follows}
        for name in hb.last:
            if name in self._basis:
                text, args = self._rival(src, name, "heartbeat")
                self._reject("conflict", text, *args, once=("claim", src, name))
            elif followed.get(name, src) != src:
                self.stats["rival_claims"] += 1
                if ("claim", src, name) not in self._told:
                    self._told.add(("claim", src, name))
                    text, args = self._rival(src, name, "heartbeat")
                    log.warning("%s: " + text, self.name, *args)
        for (s, name), f in self._follows.items():
            if s != src:
                continue
            last = hb.last.get(name)
            if last is None and not f.unlisted and f.sv.received == 0:
                # a misspelt name would receive nothing, silently
                f.unlisted = True
                self.stats["unestimated"] += 1
                log.warning("%s: deployment %r estimates no state variable %r (it estimates "
                            "%s)%s; proxy(%r, %r) receives nothing until it does", self.name,
                            src, name, ", ".join(map(repr, sorted(hb.last))) or "none",
                            _did_you_mean(name, hb.last), src, name)
            if not self._epoch_ok(f, hb.epoch):
                continue
            if f.mistyped:
                continue  # (its answer would be refused again; live samples still come)
            if (last is not None and last > f.sv.received) or (back and last is not None):
                f.want = True
        for (s, name), fg in self._follow_graphs.items():
            if s != src:
                continue
            tseq = hb.graphs.get(name)
            if tseq is None and not fg.unlisted and fg.graph.tseq == 0:
                # a misspelt name would mirror nothing, silently
                fg.unlisted = True
                self.stats["unpublished"] += 1
                log.warning("%s: deployment %r does not publish a GSV %r (it publishes %s)%s; "
                            "proxy_graph(%r, %r) mirrors nothing until it does", self.name, src,
                            name, ", ".join(map(repr, sorted(hb.graphs))) or "none",
                            _did_you_mean(name, hb.graphs), src, name)
            if tseq is not None and (tseq > fg.graph.tseq or fg.graph.epoch != hb.epoch):
                fg.want = True
        self._check_unheard()

    def _check_unheard(self) -> None:
        """Warn (once per source) about a followed deployment never heard while another
        deployment was heard sending ``_UNHEARD_BEATS`` heartbeats since following began:
        its name is likely misspelt (or it is not running)."""
        for src, then in self._beats_then.items():
            if (("unheard", src) in self._told or src in self._seen or src in self._heard
                    or not any(n - then.get(o, 0) >= _UNHEARD_BEATS
                               for o, n in self._beats.items())):
                continue
            self._told.add(("unheard", src))
            self.stats["unheard_sources"] += 1
            heard = sorted(o for o in self._beats if o != self.name)
            what = [f"proxy({src!r}, {n!r})" for s, n in self._follows if s == src]
            what += [f"proxy_graph({src!r}, {n!r})" for s, n in self._follow_graphs if s == src]
            log.warning("%s: no deployment named %r is heard (misspelt, or not running "
                        "yet?), while these are: %s%s; "
                        "nothing reaches %s until a deployment %r is heard", self.name, src,
                        ", ".join(map(repr, heard)), _did_you_mean(src, heard),
                        ", ".join(what), src)

    def _on_topology(self, top: Topology, confirmed: bool = False) -> None:
        fg = self._follow_graphs.get((top.deployment, top.graph))
        if fg is None:
            self.stats["unfollowed"] += 1
            return
        pg = fg.graph
        if pg.epoch == top.epoch and top.tseq <= pg.tseq:
            self.stats["duplicates"] += 1
            return
        if pg.epoch is not None and top.epoch < pg.epoch:
            self._reject("stale_epoch", "topology of %s/%s from an older store epoch",
                         top.deployment, top.graph)
            return
        if pg.epoch is not None and top.epoch > pg.epoch and not confirmed:
            self.stats["unconfirmed_epoch"] += 1
            fg.want = True
            return
        self._apply_topology(top, restoring=False)

    def _apply_topology(self, top: Topology, restoring: bool) -> None:
        fg = self._follow_graphs[(top.deployment, top.graph)]
        pg = fg.graph
        for name, sp in top.state_variables.items():
            cls = self._types.get(sp.relation)
            if cls is None or cls is not pg.relation_type:
                # told once per mirror (then counted): the fix is the mirror's type
                self._reject(
                    "invalid", "topology of %s/%s: state variable %r holds %s, but this "
                    "deployment mirrors the GSV as %s: mirror it as proxy_graph(%r, %r, "
                    "gsv.%s)",
                    top.deployment, top.graph, name, sp.relation, pg.relation_type.__name__,
                    top.deployment, top.graph, sp.relation,
                    once=("mirror type", top.deployment, top.graph))
                return
        proxies: dict[str, ProxyStateVariable[Any]] = {}
        renew = set()
        try:
            for name, sp in top.state_variables.items():
                f = self._follows.get((top.deployment, name))
                was = None if f is None else _policy(f.sv)
                proxies[name] = self._follow(top.deployment, name, pg.relation_type, sp,
                                             user=False).sv
                if was is not None and _policy(proxies[name]) != was:
                    renew.add(name)
            pg.check_topology(top, proxies)
        except GSVError as exc:
            self._reject("invalid", "topology of %s/%s: %s", top.deployment, top.graph, exc)
            return
        pg.mirror(top, proxies, key=_MIRROR, renew=frozenset(renew))
        if not restoring:
            fg.want = False
            self.store.put_graph(top.deployment, top.graph, top.tseq, top.epoch,
                                 encode_topology(top))
            self.stats["topologies"] += 1

    def _catch_up_due(self) -> None:
        """Ask where a catch-up is due; an unanswered question is asked again (after
        ``retry`` seconds when threaded: a basis away does not make the worker spin). The
        questions wait for their answers without holding the proxies' lock."""
        with self._in:
            now = time.monotonic()
            self._check_silence(now)
            if not self.catch_up:
                return
            asks: list[tuple[_Follow | _FollowGraph, str]] = []
            for (src, name), fg in list(self._follow_graphs.items()):
                if src in self._gone:  # closed: asked when heard from anew
                    continue
                if fg.want and not fg.inflight and now - fg.asked >= self._retry:
                    fg.want = False
                    fg.asked = now
                    asks.append((fg, f"gsv/{key_chunk(src)}/topo/{key_chunk(name)}"))
            for f in list(self._follows.values()):
                if f.source in self._gone:
                    continue
                if f.want and not f.inflight and now - f.asked >= self._retry:
                    f.want = False
                    f.asked = now
                    self.stats["catch_ups"] += 1
                    asks.append((f, f"gsv/{key_chunk(f.source)}/hist/{key_chunk(f.sv.name)}"))
            if self._asker is not None:
                for ask in asks:
                    ask[0].inflight = True
                    self._asks.put(ask)
                return
        for what, key in asks:
            if self._closed:
                return
            self._ask(what, key)

    def _ask(self, what: _Follow | _FollowGraph, key: str) -> None:
        """Ask one catch-up question and apply its answers (the question waits without
        holding the proxies' lock)."""
        try:
            params: dict[str, str] = {}
            if isinstance(what, _Follow):  # ask for what it holds by now
                with self._in:
                    params = {"since": str(what.sv.received)}
            replies = self._query(key, params)
            with self._in:
                if self.closed:  # (closed while it waited)
                    return
                for rkey, payload in replies:
                    self._handle(rkey, payload, confirmed=True)
                src = what.source if isinstance(what, _Follow) else what.graph.source
                if not replies and src not in self._silent:
                    what.want = True  # (a silent source is asked every ``silence`` seconds)
        finally:
            what.inflight = False

    def _run_asks(self) -> None:
        """The asker thread: catch-up questions, one at a time, until close()."""
        while not self._closed:
            item = self._asks.get()
            if item is None or self._closed:
                return
            try:
                self._ask(*item)
            except Exception:  # the asker never dies of one bad answer
                self.stats["worker_errors"] += 1
                log.exception("%s: catch-up", self.name)

    def _query(self, key: str, params: dict[str, str]) -> list[tuple[str, bytes]]:
        try:
            return self.transport.query(key, params, self.query_timeout)
        except Exception as exc:
            self.stats["query_failed"] += 1
            log.warning("%s: query %s failed: %s", self.name, key, exc)
            return []

    # ================================================================== lifetime
    def wait_for(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Wait until ``condition()`` holds (checked every 5 ms), at most ``timeout`` s."""
        end = time.monotonic() + timeout
        while True:
            with self._in:
                if condition():
                    return True
            if time.monotonic() >= end:
                return False
            time.sleep(0.005)

    def _check_open(self, what: str) -> None:
        """Refuse ``what`` on a closed deployment (before anything changes)."""
        if self._closed:
            raise DeployError(f"deployment {self.name!r} is closed: {what} needs an open one "
                              "(a new Deployment on the same store resumes from it)")

    @property
    def closed(self) -> bool:
        """True once :meth:`close` or :meth:`kill` began."""
        return self._closed

    @property
    def proxies(self) -> dict[str, ProxyStateVariable[Any]]:
        """Every proxy state variable, by name."""
        return {name: f.sv for (_, name), f in self._follows.items()}

    @property
    def state_variables(self) -> dict[str, StateVariable[Any]]:
        """Every basis state variable, by name."""
        return {name: b.sv for name, b in self._basis.items()}

    def close(self) -> None:
        """Commit and publish what waits, stop the worker, close subscriptions, the store and
        the transport."""
        if self._closed:
            return
        self.flush()
        if self._basis or self._graphs:  # followers tell a clean close from a crash
            self.send_heartbeat(closing=True)
        self._closed = True
        self._stop_threads()
        for s in (*self._served, *self._sources.values()):
            s.close()
        with self._in:
            self.store.close()
        self.transport.close()

    def kill(self) -> None:
        """Stop at once, as if the process were killed (for tests and fault drills): nothing
        more is committed or published (what was not committed is lost), the worker stops,
        the transport is closed. A new Deployment on the same store resumes from it."""
        self._closed = True
        self._stop_threads(close_first=True)
        with self._in, self._out:
            self.store.abandon()

    def _stop_threads(self, close_first: bool = False) -> None:
        """Join the worker and the asker (once ``_closed`` is set); a question still waiting
        for its answer ends at its timeout (``query_timeout``), the asker then stops;
        ``close_first`` (kill) closes the transport before waiting for the asker, which ends
        a question at once where the transport can."""
        self._asks.put(None)
        if self._worker is not None:
            self._worker.join(timeout=5)
        if close_first:
            self.transport.close()
        if self._asker is not None:
            self._asker.join(timeout=self.query_timeout + 5)

    def __enter__(self) -> Deployment:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Deployment({self.name!r}, epoch={self.epoch}, {len(self._basis)} basis, "
                f"{len(self._follows)} proxies, {len(self._graphs)} graphs published, "
                f"{len(self._follow_graphs)} mirrored)")


#: heartbeats of another deployment heard, a followed source never, before that is warned
_UNHEARD_BEATS = 3


def _did_you_mean(name: str, names: Any) -> str:
    """``"; did you mean 'x'?"`` for the closest of ``names`` to ``name``, or ``""``."""
    close = difflib.get_close_matches(name, list(names), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _policy(sv: ProxyStateVariable[Any]) -> tuple[str, float | None, str]:
    """How a proxy answers: its interpolation, window and extrapolation."""
    tl = sv.timeline
    assert isinstance(tl, SampledTimeline)
    return (str(tl.interpolation), tl.window, str(tl.extrapolation))


def _show_policy(p: tuple[Any, ...]) -> str:
    window = "all history" if p[1] is None else f"a window of {p[1]} s"
    return f"interpolation {p[0]!r}, {window}, extrapolation {p[2]!r}"


def decode_topology(data: bytes) -> Topology:
    msg = decode(data)
    if not isinstance(msg, Topology):
        raise WireError(f"expected a topology message; got {type(msg).__name__}")
    return msg


def _coalesced(msgs: list[Samples | Heartbeat | Topology]
               ) -> list[tuple[Samples | Heartbeat | Topology, list[ReplicationBatch] | None]]:
    """Runs of consecutive ``samples`` messages of one state variable (same sender and epoch,
    each starting where the previous ends) as one message: validated and applied in one
    vectorized step instead of one per message (at high rates messages queue up)."""
    out: list[tuple[Samples | Heartbeat | Topology, list[ReplicationBatch] | None]] = []
    run: list[Samples] = []

    def close() -> None:
        if len(run) == 1:
            out.append((run[0], None))
        elif run:
            batches = [m.batch for m in run]
            joined = _joined(batches)
            if len(joined) == 1:
                out.append((Samples(run[0].deployment, run[0].epoch, joined[0]), batches))
            else:
                out.extend((m, None) for m in run)
        run.clear()

    for m in msgs:
        if isinstance(m, Samples) and run and (
                m.deployment == run[-1].deployment and m.epoch == run[-1].epoch
                and m.batch.name == run[-1].batch.name
                and m.batch.since == run[-1].batch.through):
            run.append(m)
            continue
        close()
        if isinstance(m, Samples):
            run.append(m)
        else:
            out.append((m, None))
    close()
    return out


def _split(batch: ReplicationBatch, most: int) -> list[ReplicationBatch]:
    """``batch`` as consecutive batches of at most ``most`` samples (sequence ranges kept)."""
    n = len(batch)
    if n <= most:
        return [batch]
    assert batch.seqs is not None
    out = []
    since = batch.since
    for lo in range(0, n, most):
        hi = min(n, lo + most)
        through = batch.through if hi == n else int(batch.seqs[hi - 1])

        def part(a: Any, lo: int = lo, hi: int = hi) -> Any:
            return None if a is None else a[lo:hi]

        out.append(ReplicationBatch(batch.name, batch.relation, since, through,
                                    part(batch.times), part(batch.params),
                                    part(batch.covariances), part(batch.derivatives),
                                    part(batch.seqs)))
        since = through
    return out


def _joined(batches: list[ReplicationBatch]) -> list[ReplicationBatch]:
    """Consecutive batches of one state variable as one (same covariance and rate columns)."""
    if len(batches) == 1:
        return batches
    first = batches[0]
    same = all((b.covariances is None) == (first.covariances is None)
               and (b.derivatives is None) == (first.derivatives is None) for b in batches)
    if not same:
        return batches

    def cat(f: str) -> Any:
        parts = [getattr(b, f) for b in batches]
        return None if parts[0] is None else np.concatenate(parts)

    return [ReplicationBatch(first.name, first.relation, first.since, batches[-1].through,
                             cat("times"), cat("params"), cat("covariances"),
                             cat("derivatives"), cat("seqs"))]


class _DeployedIngest(TransformIngest):
    """The ingest :meth:`Deployment.ingest` makes: each ``add`` one transaction."""

    def __init__(self, deployment: Deployment, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._deployment = deployment

    def add(self, messages: Any, *, static: bool = False) -> int:
        with self._deployment.transaction():
            return super().add(messages, static=static)
