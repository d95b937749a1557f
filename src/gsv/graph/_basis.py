"""Basis graphs: the direct relationships estimated in this deployment, and their topology."""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence
from typing import Any, Protocol

from ..errors import ArgumentTypeError, InvalidRelationshipError, TopologyError, UnknownEdgeError
from ..relations import Relationship
from ..timelines import StateVariable, Timeline
from ._args import check_node_name, edge_arg, show
from ._dependencies import (
    EMPTY_TABLE,
    DependencyTable,
    IndexedTable,
    drop_dependency,
    publish_dependencies,
    publish_dependency,
)
from ._edge import Edge, Hop, Source
from ._forest import Adjacency, SpanningForest, linked, unlinked
from ._structure import STAMPS, Graph

__all__ = ["BasisGraph", "TopologyListener"]


class TopologyListener(Protocol):
    """What a basis graph tells the composites holding it, under its lock, before its version
    bump (internal protocol between :class:`BasisGraph` and :class:`CompositeGraph`)."""

    def _node_added(self, basis: BasisGraph, node: str) -> None: ...
    def _node_removed(self, basis: BasisGraph, node: str) -> None: ...
    def _edge_added(self, basis: BasisGraph, edge: Edge) -> None: ...
    def _edge_removed(self, basis: BasisGraph, edge: Edge) -> None: ...


class BasisGraph(Graph):
    """A graph of direct relationships estimated in this deployment.

    ``add_edge(frm, to, source)`` adds ``R_frm_to`` (a constant value of the GSV's relationship
    type, or a :class:`~gsv.StateVariable` of it) and creates missing nodes; several edges may join
    the same two nodes. Nodes and edges can be added and removed at any time, from any thread
    (see docs/concurrency.md).

    Concurrency by design: mutations hold the GSV's lock (one at a time) and publish every change
    by replacing, never mutating, what readers read: a node's adjacency is a tuple replaced whole,
    the dependency table an immutable :class:`~gsv.graph._dependencies.IndexedTable` replaced
    whole (by a copy sharing what did not change); the version is bumped last. Queries take no lock.

    Scale: the connected components (their nodes and edge counts) and a spanning forest are
    maintained as edges come and go (:class:`~gsv.graph.SpanningForest`), at the cost of the
    smaller side of a merge or split, so a query in a tree component takes its only path up and
    down the forest, whatever the size of the graph.
    """

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        super().__init__(name, relation_type)
        self._adj: dict[str, Sequence[tuple[Edge, str, bool]]] = {}
        self._edges: dict[int, Edge] = {}
        self._deps: IndexedTable = EMPTY_TABLE
        #: the edge of each time-varying source (a state variable or timeline, by identity):
        #: one source holds one direct relationship
        self._sources: dict[int, Edge] = {}
        self._version = 0
        self._lock = threading.RLock()
        #: writers in progress (0 or 1): readers trust the component tables only when it is 0
        #: and the version did not move while they looked
        self._busy = 0
        self._forest = SpanningForest()
        #: work counters (nodes visited by topology maintenance and tree searches), for tests
        self.stats = self._forest.stats
        #: the composites holding this graph (directly or through nested composites), weakly:
        #: each is told of every node and edge added or removed, under this lock, before the
        #: version bump (a tuple replaced whole; dead references are dropped at the next change)
        self._listeners: tuple[weakref.ref[Any], ...] = ()

    # ------------------------------------------------------------------ internal protocol
    def _version_key(self) -> Any:
        # caches keyed by it live on this graph, so the counter alone identifies a state
        return self._version

    def _adjacency(self) -> Adjacency:
        return self._adj

    def _dependency_table(self) -> DependencyTable:
        return self._deps

    def _basis_graphs(self) -> list[BasisGraph]:
        return [self]

    def _holds_basis(self, basis: Any) -> bool:
        return basis is self

    def _bump(self, deps: bool = False) -> None:
        """The last step of every change: the version bumped, then a fresh version stamp for
        each composite holding this graph (at any depth), so their keys move too; ``deps``:
        the dependency table changed (published already), so a fresh dependency stamp too."""
        self._version += 1
        for ref in self._listeners:
            comp = ref()
            if comp is not None:
                if deps:
                    comp._dep_stamp = next(STAMPS)
                comp._stamp = next(STAMPS)

    def _edge_map(self) -> dict[int, Edge]:
        return self._edges.copy()

    # ------------------------------------------------------------------ topology
    def add_node(self, node: str) -> str:
        """Add an isolated node (no-op if present); edges create their nodes themselves."""
        check_node_name(node)
        with self._lock:
            if node not in self._adj:
                self._busy += 1
                try:
                    self._new_node(node)
                finally:
                    self._bump()
                    self._busy -= 1
        return node

    def add_edge(
        self,
        frm: str,
        to: str,
        source: Source,
        *,
        name: str | None = None,
    ) -> Edge:
        """Add the direct relationship ``R_frm_to`` (the state of ``to`` relative to ``frm``)."""
        check_node_name(frm)
        check_node_name(to)
        if name is not None and not isinstance(name, str):
            raise ArgumentTypeError(f"an edge's name must be a string or None; got {show(name)}")
        if frm == to:
            raise TopologyError(
                f"self-edge {frm!r}→{to!r} rejected: a node's relationship to itself is always "
                "the identity"
            )
        self._check_source(frm, to, source)
        edge = Edge(frm, to, source, self, name)
        timed = not isinstance(source, Relationship)
        with self._lock:
            if timed:
                if id(source) in self._sources:
                    self._refuse_second_edge(edge, self._sources[id(source)])
                for ref in self._listeners:  # the composites holding this graph, at any depth
                    comp = ref()
                    if comp is not None:
                        comp._check_source_free(edge)
            self._busy += 1
            try:
                self._link(edge)
                if self._listeners:
                    self._tell("_edge_added", edge)
            finally:
                self._bump()
                self._busy -= 1
        return edge

    def set_edge(
        self,
        frm: str,
        to: str,
        source: Source,
        *,
        name: str | None = None,
    ) -> Edge:
        """Make ``source`` the one direct relationship between ``frm`` and ``to``
        (pytransform3d's ``add_transform``, which replaces): the edge between the two nodes,
        in either direction, is replaced by ``frm → to`` holding ``source``, or the edge is
        added if there is none. :meth:`add_edge` instead adds another, parallel edge (an
        alternative derivation, as two sensors of one relationship). One change of the graph:
        a concurrent query finds the old edge or the new one. Refused, changing nothing,
        where two or more edges join the nodes (which one?) or the old edge has dependencies
        (they would be lost: remove them, or the edge, first)."""
        check_node_name(frm)
        check_node_name(to)
        with self._lock:
            old = list({id(e): e for e, _, _ in self._adj.get(frm, ())
                        if {e.frm, e.to} == {frm, to}}.values())
            if len(old) > 1:
                raise TopologyError(
                    f"set_edge {frm!r}→{to!r}: {len(old)} edges join these nodes "
                    f"({', '.join(e.label() for e in old)}); remove_edge the ones to replace, "
                    "or add_edge another")
            if old and self._deps.keys_of(old[0].id):
                raise TopologyError(
                    f"set_edge {frm!r}→{to!r}: edge {old[0].label()} has dependencies, which "
                    "replacing it would drop; remove them (remove_dependency) or the edge "
                    "(remove_edge) first")
            edge = self.add_edge(frm, to, source, name=name)
            if old:
                self._busy += 1
                try:
                    self._drop_edge(old[0])
                finally:
                    self._bump()
                    self._busy -= 1
        return edge

    def remove_edge(self, edge: Edge) -> None:
        """Remove an edge (and its dependencies); its nodes stay."""
        edge_arg(edge, "remove_edge")
        with self._lock:
            if self._edges.get(edge.id) is not edge:
                raise UnknownEdgeError(
                    f"edge {edge.label()} is not in GSV {self.name!r} (already removed, or from "
                    f"another GSV); it has {len(self._edges)} "
                    f"edge{'' if len(self._edges) == 1 else 's'}"
                )
            self._busy += 1
            try:
                self._drop_edge(edge)
            finally:
                self._bump()
                self._busy -= 1

    def remove_node(self, node: str) -> None:
        """Remove a node and every edge touching it."""
        self._check_node(node)
        with self._lock:
            if node not in self._adj:
                self._check_node(node)  # removed meanwhile by another thread
            self._busy += 1
            try:
                for edge, _, _ in self._adj[node]:
                    if self._edges.get(edge.id) is edge:
                        self._drop_edge(edge)
                self._forget_node(node)
                if self._listeners:
                    self._tell("_node_removed", node)
            finally:
                self._bump()
                self._busy -= 1

    # ------------------------------------------------------------------ dependencies
    def set_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
        """Set the cross-covariance ``E[xi_e1 xi_e2^T]`` between two of its edges (constant, or
        a :class:`~gsv.timelines.MatrixTimeline`). The pair's joint covariance is checked here;
        the joint covariance of a whole derivation is checked when it is assembled. To check a
        group of dependencies as a whole on insertion, use :meth:`set_dependencies`."""
        publish_dependency(self, e1, e2, cross_covariance)

    def set_dependencies(self, dependencies: dict[tuple[Edge, Edge], Any]) -> None:
        """Set several dependencies at once, validated together: every group of constant edges
        they correlate must have a positive semi-definite joint covariance. All or nothing."""
        publish_dependencies(self, dependencies)

    def remove_dependency(self, e1: Edge, e2: Edge) -> None:
        """Remove the dependency between ``e1`` and ``e2``."""
        drop_dependency(self, e1, e2)

    # ------------------------------------------------------------------ paths in trees
    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        """From the component tables: ``(None,)`` when ``frm`` and ``to`` are in different
        components, ``(path,)`` when they share a tree component (its only simple path, up and
        down the forest), None when their component has cycles (or a writer is busy)."""
        version = self._version
        if self._busy:
            return None
        forest = self._forest
        ca, comp = forest.component(frm)
        cb = forest.comp_of.get(to)
        if ca is None or cb is None or comp is None:
            return None
        if ca != cb:
            out: tuple[tuple[Hop, ...] | None] | None = (None,)
        elif comp.edges == len(comp.nodes) - 1:
            if comp.dirty:
                self._repair(ca)
                return None
            forest.stats["tree_searches"] += 1
            walked = forest.walk(frm, to, len(comp.nodes))
            out = None if walked is None else (walked,)
        else:
            out = None
        if self._busy or self._version != version:
            return None  # the tables moved while we read them: search instead
        return out

    def _repair(self, cid: int) -> None:
        """Rebuild the spanning forest of a component whose tree edge was removed while a detour
        kept it connected (O(component), once, when it is next queried as a tree)."""
        with self._lock:
            comp = self._forest.comps.get(cid)
            if comp is None or not comp.dirty:
                return
            self._busy += 1
            try:
                self._forest.repair(self._adj, cid)
            finally:
                self._bump()
                self._busy -= 1

    def _cycle_rank(self, node: str) -> int | None:
        version = self._version
        if self._busy:
            return None
        rank = self._forest.cycle_rank(node)
        if self._busy or self._version != version:
            return None
        return rank

    def _component_size(self, node: str) -> int | None:
        return self._forest.component_size(node)

    # ------------------------------------------------------------------ under the lock, busy
    def _new_node(self, node: str) -> None:
        self._forest.new_node(node)
        self._adj[node] = ()
        if self._listeners:
            self._tell("_node_added", node)

    def _tell(self, what: str, item: Any) -> None:
        """Pass a change to the composites holding this graph (called under the lock)."""
        dead = False
        for ref in self._listeners:
            comp = ref()
            if comp is None:
                dead = True
            else:
                getattr(comp, what)(self, item)
        if dead:
            self._listeners = tuple(r for r in self._listeners if r() is not None)

    def _link(self, edge: Edge) -> None:
        """Put ``edge`` into the adjacency and the component tables."""
        frm, to = edge.frm, edge.to
        for node in (frm, to):
            if node not in self._adj:
                self._new_node(node)
        self._edges[edge.id] = edge
        if not isinstance(edge.source, Relationship):  # a state variable or timeline: once
            self._sources[id(edge.source)] = edge
        adj = self._adj
        adj[frm] = linked(adj[frm], (edge, to, True))
        adj[to] = linked(adj[to], (edge, frm, False))
        self._forest.join(adj, frm, to, edge)

    def _unlink(self, edge: Edge) -> None:
        """Take ``edge`` out of the adjacency and the component tables."""
        adj = self._adj
        adj[edge.frm] = unlinked(adj[edge.frm], edge)
        adj[edge.to] = unlinked(adj[edge.to], edge)
        del self._edges[edge.id]
        if self._sources.get(id(edge.source)) is edge:
            del self._sources[id(edge.source)]
        self._forest.split(adj, edge.frm, edge.to, edge)

    def _copy_tables(self, b: BasisGraph) -> None:
        """Become a copy of ``b``'s graph (adjacency, components, forest), this graph being
        empty (both locks held, busy): dict copies instead of one insertion per edge."""
        self._adj.update(b._adj)
        self._edges.update(b._edges)
        self._sources.update(b._sources)
        self._forest.copy_from(b._forest)

    def _forget_node(self, node: str) -> None:
        """Take an isolated node out of the adjacency and the component tables."""
        del self._adj[node]
        self._forest.forget_node(node)

    def _drop_edge(self, edge: Edge) -> None:
        gone = self._deps.keys_of(edge.id)  # from the table's index: no scan of the table
        if gone:
            self._deps = self._deps.changed(drop=gone)
            for ref in self._listeners:  # (published: the composites' merged tables are old)
                comp = ref()
                if comp is not None:
                    comp._dep_stamp = next(STAMPS)
        self._unlink(edge)
        if self._listeners:
            self._tell("_edge_removed", edge)
        edge._release()

    def _refuse_second_edge(self, edge: Edge, first: Edge) -> None:
        src: Any = edge.source
        kind = "state variable" if isinstance(src, StateVariable) else "timeline"
        raise TopologyError(
            f"edge {edge.label()} rejected: {kind} {src.name!r} is already the source of edge "
            f"{first.label()}. A {kind} holds one direct relationship: on "
            "two edges its one estimate would count as two independent ones (a derivation "
            "through both would understate its uncertainty). Give the other edge its own "
            f"{kind}, or remove edge {first.label()} first"
        )

    def _check_source(self, frm: str, to: str, source: Any) -> None:
        rt = self.relation_type
        if isinstance(source, StateVariable | Timeline):
            if source.relation_type is not rt:
                kind = "state variable" if isinstance(source, StateVariable) else "timeline"
                raise InvalidRelationshipError(
                    f"GSV {self.name!r} holds {rt.__name__} relationships; {kind} "
                    f"{source.name!r} for edge {frm}→{to} holds {source.relation_type.__name__}"
                )
            return
        if not isinstance(source, Relationship):
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: the source must be a {rt.__name__} value, a "
                f"gsv.StateVariable or a timeline; got {type(source).__name__}"
            )
        if type(source) is not rt:
            raise InvalidRelationshipError(
                f"GSV {self.name!r} holds {rt.__name__} relationships; got "
                f"{type(source).__name__} for edge {frm}→{to}"
            )
        if not source.single:
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: a constant source must be a single value (batch shape ()), "
                f"got batch shape {source.shape}; use a StateVariable for values over time"
            )
        if not source.is_known:
            raise InvalidRelationshipError(
                f"edge {frm}→{to}: a direct relationship must be known; leave the edge out instead"
            )


