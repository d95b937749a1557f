"""Dependencies between direct relationships: cross-covariances ``E[ξ_a ξ_bᵀ]`` between edges,
their validation, and the one builder of joint covariances.

A graph's dependency table maps ``(id_a, id_b)`` with ``id_a < id_b`` to a constant
``(dof, dof)`` array or a :class:`~gsv.timelines.MatrixTimeline`, for the edges' stored
directions. Tables are published whole, never mutated, so readers need no lock: a basis or
composite graph's own table is an :class:`IndexedTable`, whose changed copies share what did not
change (a change costs about the square root of the table's size plus the dependencies of the
edges it names) and which indexes the dependencies of each edge (a group of correlated edges is
found, and an edge's dependencies dropped, without scanning the table).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, Protocol, TypeVar

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    CovarianceError,
    InvalidRelationshipError,
    TopologyError,
    UnknownEdgeError,
)
from ..relations import Relationship
from ..relations._checks import as_float_array, check_finite, check_spd
from ..timelines import MatrixTimeline
from ._args import edge_arg, show
from ._edge import Edge


class DependencyHolder(Protocol):
    """What the dependency checks read of a graph (internal protocol)."""

    name: str
    relation_type: type[Relationship]

    @property
    def edges(self) -> tuple[Edge, ...]: ...

    def _basis_graphs(self) -> Sequence[Any]: ...
    def _holds_basis(self, basis: Any) -> bool: ...


class DependencyOwner(DependencyHolder, Protocol):
    """A graph that stores dependencies: its table (replaced whole under its lock) and version
    (internal protocol between the basis and composite graphs and this module)."""

    _deps: IndexedTable
    _version: int
    _lock: Any

    def _bump(self, deps: bool = False) -> None:
        """Bump the version (and the keys of the composites holding the graph), last; ``deps``:
        the change was of the dependency table."""


def publish_dependencies(graph: DependencyOwner, dependencies: Any) -> None:
    """Several dependencies validated together (every group of constant edges they correlate
    must have a positive semi-definite joint covariance), then published at once: all or
    nothing."""
    if not isinstance(dependencies, dict):
        raise ArgumentTypeError(
            "set_dependencies takes a dict {(edge1, edge2): cross_covariance}; got "
            f"{show(dependencies)}"
        )
    for key in dependencies:
        if not (isinstance(key, tuple) and len(key) == 2):
            raise ArgumentTypeError(
                f"set_dependencies: each key must be a pair of edges; got {show(key)}"
            )
    checked = [(e1, e2, validate_dependency(graph, e1, e2, c))
               for (e1, e2), c in dependencies.items()]
    entries: dict[tuple[int, int], Any] = {}
    for e1, e2, c in checked:
        store_dependency(entries, e1, e2, c)
    with graph._lock:
        table = graph._deps.changed(entries)
        check_groups(graph, table, [(e1, e2) for e1, e2, _ in checked])
        graph._deps = table
        graph._bump(deps=True)


def drop_dependency(graph: DependencyOwner, e1: Edge, e2: Edge) -> None:
    """Remove the dependency ``graph`` holds between ``e1`` and ``e2`` (UnknownEdgeError when
    it holds none: one set in a constituent is removed there)."""
    edge_arg(e1, "remove_dependency")
    edge_arg(e2, "remove_dependency")
    key = (min(e1.id, e2.id), max(e1.id, e2.id))
    with graph._lock:
        if key not in graph._deps:
            raise UnknownEdgeError(
                f"no dependency between {e1.label()} and {e2.label()} in GSV {graph.name!r}"
            )
        graph._deps = graph._deps.changed(drop=[key])
        graph._bump(deps=True)


def publish_dependency(graph: DependencyOwner, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
    """Validate ``E[ξ_e1 ξ_e2ᵀ]`` and publish ``graph``'s new table with it (then bump the
    version): readers see the old table or the new one, never half of a change."""
    c = validate_dependency(graph, e1, e2, cross_covariance)
    entry: dict[tuple[int, int], Any] = {}
    store_dependency(entry, e1, e2, c)
    with graph._lock:
        graph._deps = graph._deps.changed(entry)
        graph._bump(deps=True)


__all__ = [
    "EMPTY_TABLE",
    "DependencyHolder",
    "DependencyOwner",
    "DependencyTable",
    "IndexedTable",
    "check_group",
    "check_groups",
    "drop_dependency",
    "joint_covariance",
    "merge_table",
    "publish_dependencies",
    "publish_dependency",
    "store_dependency",
    "validate_dependency",
]

DependencyTable = Mapping[tuple[int, int], Any]

K = TypeVar("K")
V = TypeVar("V")


class _CowMap(Mapping[K, V]):
    """An immutable mapping split into shards by key hash, so that a changed copy
    (:meth:`changed`) copies only the shards it touches and the tuple of shards: about
    ``sqrt(n)`` references each, not ``n``. Readers use it as any mapping, without a lock."""

    __slots__ = ("_len", "_mask", "_shards")

    def __init__(self, shards: tuple[dict[K, V], ...] = ({},), length: int = 0) -> None:
        self._shards = shards
        self._mask = len(shards) - 1  # a power of two
        self._len = length

    def __getitem__(self, key: K) -> V:
        return self._shards[hash(key) & self._mask][key]

    def get(self, key: K, default: Any = None) -> Any:
        return self._shards[hash(key) & self._mask].get(key, default)

    def __contains__(self, key: object) -> bool:
        return key in self._shards[hash(key) & self._mask]

    def __iter__(self) -> Iterator[K]:
        return itertools.chain.from_iterable(self._shards)

    def __len__(self) -> int:
        return self._len

    def __bool__(self) -> bool:
        return self._len > 0

    def __repr__(self) -> str:
        return f"{type(self).__name__}({dict(self)!r})"

    def changed(
        self, put: Iterable[tuple[K, V]] = (), drop: Iterable[K] = ()
    ) -> _CowMap[K, V]:
        """A copy with the pairs of ``put`` set, then the keys of ``drop`` removed (those
        absent are ignored); this mapping is left as it was."""
        shards = list(self._shards)
        mask = self._mask
        copied: set[int] = set()
        n = self._len
        for key, value in put:
            i = hash(key) & mask
            if i not in copied:
                shards[i] = dict(shards[i])
                copied.add(i)
            n += key not in shards[i]
            shards[i][key] = value
        for key in drop:
            i = hash(key) & mask
            if key in shards[i]:
                if i not in copied:
                    shards[i] = dict(shards[i])
                    copied.add(i)
                del shards[i][key]
                n -= 1
        width = len(shards)
        if n > 4 * width * width or (width > 1 and 16 * n < width * width):
            # about sqrt(n) shards again: every entry rehashed, once per fourfold change of n
            width = 1
            while width * width < n:
                width *= 2
            fresh: list[dict[K, V]] = [{} for _ in range(width)]
            for part in shards:
                for key, value in part.items():
                    fresh[hash(key) & (width - 1)][key] = value
            shards = fresh
        return _CowMap(tuple(shards), n)


class IndexedTable(Mapping[tuple[int, int], Any]):
    """A published dependency table: ``(id_a, id_b) -> E[ξ_a ξ_bᵀ]`` with ``id_a < id_b`` (read
    as any mapping), and its adjacency index (the edges each edge depends on). Immutable:
    writers publish a changed copy (:meth:`changed`), which copies only the parts it touches,
    so readers need no lock and a change costs about ``sqrt(len)`` plus the dependencies of
    the edges it names, not the whole table."""

    __slots__ = ("_entries", "_partners")

    def __init__(
        self,
        entries: _CowMap[tuple[int, int], Any] | None = None,
        partners: _CowMap[int, frozenset[int]] | None = None,
    ) -> None:
        self._entries: _CowMap[tuple[int, int], Any] = _CowMap() if entries is None else entries
        self._partners: _CowMap[int, frozenset[int]] = (
            _CowMap() if partners is None else partners)

    def __getitem__(self, key: tuple[int, int]) -> Any:
        return self._entries[key]

    def get(self, key: tuple[int, int], default: Any = None) -> Any:
        return self._entries.get(key, default)

    def __contains__(self, key: object) -> bool:
        return key in self._entries

    def __iter__(self) -> Iterator[tuple[int, int]]:
        return iter(self._entries)

    def __len__(self) -> int:
        return len(self._entries)

    def __bool__(self) -> bool:
        return bool(self._entries)

    def __repr__(self) -> str:
        return f"IndexedTable({dict(self._entries)!r})"

    def merge_into(self, out: dict[tuple[int, int], Any]) -> None:
        """``out.update(self)``, a shard at a time (dict to dict)."""
        for part in self._entries._shards:
            out.update(part)

    def partners(self, edge_id: int) -> frozenset[int]:
        """The ids of the edges with a dependency on edge ``edge_id``."""
        out: frozenset[int] = self._partners.get(edge_id, frozenset())
        return out

    def keys_of(self, edge_id: int) -> list[tuple[int, int]]:
        """The keys of edge ``edge_id``'s dependencies."""
        return [(edge_id, p) if edge_id < p else (p, edge_id) for p in self.partners(edge_id)]

    def changed(
        self, put: Mapping[tuple[int, int], Any] | None = None,
        drop: Iterable[tuple[int, int]] = (),
    ) -> IndexedTable:
        """A copy with the keys of ``drop`` removed (absent ones ignored) and the entries of
        ``put`` set; this table is left as it was."""
        put = put or {}
        gone = [k for k in drop if k in self._entries and k not in put]
        rows: dict[int, set[int]] = {}

        def row(i: int) -> set[int]:
            if i not in rows:
                rows[i] = set(self.partners(i))
            return rows[i]

        for a, b in put:
            row(a).add(b)
            row(b).add(a)
        for a, b in gone:
            row(a).discard(b)
            row(b).discard(a)
        partners = self._partners.changed(
            ((i, frozenset(r)) for i, r in rows.items() if r),
            [i for i, r in rows.items() if not r])
        return IndexedTable(self._entries.changed(put.items(), gone), partners)


EMPTY_TABLE = IndexedTable()


def merge_table(out: dict[tuple[int, int], Any], table: DependencyTable) -> None:
    """``out.update(table)``, nothing done for an empty table (a composite merges the
    tables of all its constituents, most of them often empty)."""
    if not table:
        return
    if isinstance(table, IndexedTable):
        table.merge_into(out)
    else:
        out.update(table)


def joint_covariance(
    dof: int,
    covariances: Sequence[FloatArray | None],
    cross: Sequence[tuple[int, int, FloatArray]],
) -> FloatArray:
    """The joint covariance ``(..., n·dof, n·dof)`` of ``n`` quantities: ``covariances[i]``
    (``(..., dof, dof)`` or None for exact) on the diagonal, and each ``(i, j, C_ij)`` of
    ``cross`` with its transpose off it (batch axes broadcast)."""
    d = dof
    n = len(covariances)
    batch = np.broadcast_shapes(*(np.shape(c)[:-2] for c in covariances if c is not None),
                                *(np.shape(c)[:-2] for *_, c in cross))
    joint = np.zeros(batch + (n * d, n * d))
    for i, c in enumerate(covariances):
        if c is not None:
            joint[..., i * d : (i + 1) * d, i * d : (i + 1) * d] = c
    for i, j, c in cross:
        joint[..., i * d : (i + 1) * d, j * d : (j + 1) * d] = c
        joint[..., j * d : (j + 1) * d, i * d : (i + 1) * d] = np.swapaxes(c, -1, -2)
    return joint


def store_dependency(
    table: dict[tuple[int, int], Any], e1: Edge, e2: Edge, c: Any
) -> None:
    """Put ``E[ξ_e1 ξ_e2ᵀ]`` into ``table`` under the ordered key."""
    if e1.id < e2.id:
        table[(e1.id, e2.id)] = c
    elif isinstance(c, MatrixTimeline):
        table[(e2.id, e1.id)] = MatrixTimeline(c.times, np.swapaxes(c.matrices, -1, -2),
                                               name=c.name)
    else:
        t = np.array(c.T)
        t.flags.writeable = False
        table[(e2.id, e1.id)] = t


def validate_dependency(
    graph: DependencyHolder, e1: Edge, e2: Edge, cross_covariance: Any
) -> Any:
    """``cross_covariance`` checked as a dependency between two edges of ``graph`` (shape,
    finite, the pair's joint covariance PSD when both are constant), read-only."""
    for e in (e1, e2):
        edge_arg(e, "set_dependency")
        if e.gsv is None or not graph._holds_basis(e.gsv):
            raise UnknownEdgeError(
                f"edge {e.label()} is not in GSV {graph.name!r}; dependencies join edges of "
                "the GSV they are set on"
            )
    if e1 is e2:
        raise TopologyError(
            f"set_dependency needs two different edges; {e1.label()} was given twice "
            "(an edge's own uncertainty is its covariance)"
        )
    d = graph.relation_type.dof
    if isinstance(cross_covariance, MatrixTimeline):
        if cross_covariance.shape != (d, d):
            raise InvalidRelationshipError(
                f"cross_covariance timeline: expected ({d}, {d}) matrices for "
                f"{graph.relation_type.__name__} edges, got {cross_covariance.shape}"
            )
        _check_timed_joint(e1, e2, cross_covariance)
        return cross_covariance
    c = as_float_array(cross_covariance, "cross_covariance")
    if d == 1 and c.shape == ():
        c = c.reshape(1, 1)
    if c.shape != (d, d):
        raise InvalidRelationshipError(
            f"cross_covariance: expected shape ({d}, {d}) for {graph.relation_type.__name__} "
            f"edges, got {c.shape}"
        )
    check_finite(c, "cross_covariance", relationship=False)
    s1, s2 = e1.source, e2.source
    if isinstance(s1, Relationship) and isinstance(s2, Relationship):
        joint = np.block([[s1.covariance, c], [c.T, s2.covariance]])
        check_spd(joint, f"joint covariance of {e1.label()} and {e2.label()} with this "
                  "dependency")
    out = np.array(c)
    out.flags.writeable = False
    return out


def _check_timed_joint(e1: Edge, e2: Edge, c: MatrixTimeline) -> None:
    """A time-varying dependency checked at its sample times (where both edges have data):
    the pair's joint covariance PSD there. Between samples of a pair of constant edges it is
    then PSD too (a convex combination of PSD matrices with the same diagonal blocks); with a
    time-varying edge every query checks it again."""
    times = np.asarray(c.times)
    both = e1.covers(times) & e2.covers(times)
    if not both.any():
        return
    tt = times[both]
    c1 = np.broadcast_to(e1.value_at(tt).covariance, (len(tt),) + c.shape)
    c2 = np.broadcast_to(e2.value_at(tt).covariance, (len(tt),) + c.shape)
    m = c.matrices[both]
    joint = np.concatenate([np.concatenate([c1, m], axis=-1),
                            np.concatenate([np.swapaxes(m, -1, -2), c2], axis=-1)], axis=-2)
    check_spd(joint, f"joint covariance of {e1.label()} and {e2.label()} with this "
              f"time-varying dependency (at its sample times {tt.tolist()[:8]})")


def check_groups(
    graph: DependencyHolder, table: IndexedTable, new: list[tuple[Edge, Edge]]
) -> None:
    """With the dependencies in ``table``, the joint covariance of every constant edge linked
    by them to a new dependency's edges must be positive semi-definite: one check per group
    (several new dependencies often join one group), named after its first new dependency."""
    by_id = {e.id: e for e in graph.edges}
    done: set[int] = set()
    for e1, e2 in new:
        if e1.id in done:
            continue
        group = dependency_group(table, e1.id)
        done |= group
        check_group(graph, table, by_id, e1, e2, group)


def dependency_group(table: IndexedTable, start: int) -> set[int]:
    """The ids of the edges linked to edge ``start`` by ``table``'s dependencies (``start``
    too), through its index: the work is the group's dependencies."""
    group = {start}
    stack = [start]
    while stack:
        for p in table.partners(stack.pop()):
            if p not in group:
                group.add(p)
                stack.append(p)
    return group


def check_group(
    graph: DependencyHolder,
    table: IndexedTable,
    by_id: dict[int, Edge],
    e1: Edge,
    e2: Edge,
    group: set[int] | None = None,
) -> None:
    """The joint covariance of the constant edges linked by ``table`` to ``e1`` (``group``,
    when already found) must be positive semi-definite (CovarianceError naming them
    otherwise). Cholesky first (:func:`~gsv.relations._checks.check_spd`); only a matrix it
    refuses takes the eigenvalue test, which decides and words the error."""
    ids = sorted(i for i in (dependency_group(table, e1.id) if group is None else group)
                 if i in by_id)
    edges = [by_id[i] for i in ids]
    if len(edges) <= 2 or not all(isinstance(e.source, Relationship) for e in edges):
        return
    covs: list[FloatArray | None] = []
    for e in edges:
        src = e.source
        assert isinstance(src, Relationship)
        covs.append(src.covariance)
    pos = {i: k for k, i in enumerate(ids)}
    cross = []
    for a in ids:
        for b in table.partners(a):
            if a < b and b in pos:
                c = table[(a, b)]
                if not isinstance(c, MatrixTimeline):
                    cross.append((pos[a], pos[b], c))
    n = len(edges)
    joint = joint_covariance(graph.relation_type.dof, covs, cross)
    try:
        check_spd(joint, "joint covariance")
        return
    except CovarianceError:
        pass
    lo = float(np.linalg.eigvalsh(joint)[0])
    if lo < -1e-9 * max(1.0, float(np.max(np.abs(joint)))):
        raise CovarianceError(
            f"the dependency between {e1.label()} and {e2.label()} makes the joint "
            f"covariance of the {n} correlated edges indefinite (smallest eigenvalue "
            f"{lo:.3g}); edges: " + ", ".join(e.label() for e in edges)
        )
