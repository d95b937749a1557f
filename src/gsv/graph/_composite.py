"""Composite graphs: graphs of the same relationship type linked by the nodes they share."""

from __future__ import annotations

import contextlib
import threading
import weakref
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from ..errors import (
    ArgumentTypeError,
    InvalidRelationshipError,
    TopologyError,
    UnsupportedOperationError,
)
from ..relations import Relationship
from ..timelines import StateVariable
from ._args import show
from ._basis import BasisGraph
from ._dependencies import (
    EMPTY_TABLE,
    DependencyTable,
    IndexedTable,
    drop_dependency,
    merge_table,
    publish_dependencies,
    publish_dependency,
)
from ._edge import Edge, Hop
from ._forest import Adjacency
from ._implicit import ImplicitGraph
from ._structure import STAMPS, STRUCTURE_LOCK, Graph

__all__ = ["CompositeGraph"]

#: a basis GSV's topology methods, which a composite leaves to its constituents
_CONSTITUENTS_DO = frozenset({"add_edge", "add_node", "remove_edge", "remove_node"})


class CompositeGraph(Graph):
    """A GSV made of other GSVs of the same relationship type, linked by nodes they share.

    Constituents may be basis GSVs or composites, to any depth. Changes in a constituent are
    visible at once. Dependencies between edges of *different* constituents are none by default
    (separate estimators); ``set_dependency`` on the composite adds them.

    Scale: the composite keeps a private merged graph (a *shadow* basis graph holding the very
    edges of its basis GSVs, their owner unchanged) with its own components and spanning
    forest. Each basis GSV tells the composites holding it (weakly referenced) of every node
    and edge it adds or removes, inside its lock and before its version bump, so a topology
    change costs the composite what it costs the basis, not a rebuild; adding or removing a
    constituent costs the edges of the basis GSVs entering or leaving (or, when fewer, of those
    staying: the merged graph is then built anew and swapped in). Nodes are listed in the order
    they entered the merged graph. Lock order: constituent changes (one module lock) → a basis
    GSV's lock → the shadow's lock, never the reverse.
    """

    def __init__(self, name: str, constituents: Iterable[Graph]) -> None:
        if isinstance(constituents, Graph):
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be a list of GSVs; got one GSV "
                f"({constituents.name!r}): write [{constituents.name}]"
            )
        try:
            cons = list(constituents)
        except TypeError:
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be a list of GSVs; got "
                f"{show(constituents)}"
            ) from None
        rt = _common_type(name, cons)
        super().__init__(name, rt)
        _check_constituents(self, [], cons)
        self._constituents: list[Graph] = cons
        self._lock = threading.RLock()
        self._deps: IndexedTable = EMPTY_TABLE
        self._version = 0
        #: the version key: a fresh stamp after every change below this composite (its own,
        #: its constituents' at any depth: each basis GSV stamps every composite holding it,
        #: each composite its ancestors), so a query compares one number, whatever K
        self._stamp = next(STAMPS)
        #: the key of the merged dependency table: a fresh stamp after every change of a
        #: dependency table below (or of the constituents), not of the topology
        self._dep_stamp = self._stamp
        self._dep_cache: tuple[Any, DependencyTable] | None = None
        #: the merged graph of the basis GSVs: their edges, its own components and forest
        self._shadow = BasisGraph(name, rt)
        #: how many attached basis GSVs hold each node (it leaves the shadow at 0)
        self._node_refs: dict[str, int] = {}
        #: the basis GSVs whose edges are in the shadow (each once), and their ids
        self._attached: tuple[BasisGraph, ...] = ()
        self._attached_ids: frozenset[int] = frozenset()
        #: the composites holding this one directly (weakly), told when its constituents change
        self._parents: tuple[weakref.ref[CompositeGraph], ...] = ()
        #: work counters of the merged graph (as BasisGraph.stats), for tests
        self.stats = self._shadow.stats
        with STRUCTURE_LOCK:
            self._check_entering_sources(_flat_bases(cons))
            for c in cons:
                if isinstance(c, CompositeGraph):
                    c._parents = (*c._parents, weakref.ref(self))
            self._resync()

    @property
    def constituents(self) -> tuple[Graph, ...]:
        return tuple(self._constituents)

    def __getattr__(self, name: str) -> Any:
        # (only for attributes not found: the basis GSVs' topology methods, explained)
        if name in _CONSTITUENTS_DO:
            names = ", ".join(repr(c.name) for c in self.__dict__.get("_constituents", ()))
            raise UnsupportedOperationError(
                f"composite GSV {self.__dict__.get('name', '?')!r} has no {name}(): its nodes "
                f"and edges are those of its constituents ({names or 'none'}), seen at once; "
                f"call {name} on the constituent that holds (or is to hold) them",
                name=name, obj=self,
            )
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}",
                             name=name, obj=self)

    def add_constituent(self, gsv: Graph) -> None:
        """Link another GSV of the same relationship type into this composite."""
        if not isinstance(gsv, Graph):
            raise ArgumentTypeError(f"a constituent must be a GSV; got {show(gsv)}")
        if gsv.relation_type is not self.relation_type:
            raise InvalidRelationshipError(
                f"composite {self.name!r} holds {self.relation_type.__name__} relationships; "
                f"Graph {gsv.name!r} holds {gsv.relation_type.__name__}"
            )
        with STRUCTURE_LOCK, self._lock:
            _check_constituents(self, self._constituents, [gsv])
            self._check_entering_sources(gsv._basis_graphs())
            self._constituents = [*self._constituents, gsv]
            if isinstance(gsv, CompositeGraph):
                gsv._parents = (*gsv._parents, weakref.ref(self))
            self._resync(gsv)
            self._bump()

    def remove_constituent(self, gsv: Graph) -> None:
        if not isinstance(gsv, Graph):
            raise ArgumentTypeError(f"a constituent is a GSV; got {show(gsv)}")
        with STRUCTURE_LOCK, self._lock:
            if not any(gsv is c for c in self._constituents):
                raise TopologyError(f"Graph {gsv.name!r} is not a constituent of {self.name!r}")
            self._constituents = [c for c in self._constituents if c is not gsv]
            if isinstance(gsv, CompositeGraph):
                gsv._parents = tuple(r for r in gsv._parents
                                     if r() is not self and r() is not None)
            self._resync()
            self._bump()

    def _bump(self, deps: bool = True) -> None:
        """The last step of a change of this composite (its constituents or its own
        dependencies): the version bumped, then fresh stamps (of the version key and of the
        dependency table, ``deps`` being always so) here and in every composite holding it, at
        any depth."""
        self._version += 1
        todo: list[CompositeGraph] = [self]
        seen: set[int] = set()
        while todo:
            comp = todo.pop()
            if id(comp) in seen:
                continue
            seen.add(id(comp))
            comp._dep_stamp = next(STAMPS)
            comp._stamp = next(STAMPS)
            todo.extend(p for p in (r() for r in comp._parents) if p is not None)

    # ------------------------------------------------------------------ the merged graph
    def _resync(self, added: Graph | None = None) -> None:
        """After a constituent change (under the module lock): attach the basis GSVs that
        entered this composite and detach those that left, here and in every composite that
        holds it; versions are bumped by the caller afterwards. ``added``: the change was
        this constituent, appended (this composite's basis GSVs are then its old ones and the
        new ones of ``added``, in that order, found without a walk over every constituent)."""
        todo: list[CompositeGraph] = [self]
        done: set[int] = set()
        while todo:
            comp = todo.pop()
            if id(comp) in done:
                continue
            done.add(id(comp))
            old, old_ids = comp._attached, comp._attached_ids
            if comp is self and added is not None:
                entering = [b for b in _flat_bases([added], fresh=True) if id(b) not in old_ids]
                leaving: list[BasisGraph] = []
                new = [*old, *entering]
                new_ids = old_ids | {id(b) for b in entering}
            else:
                new = _flat_bases(comp._constituents, fresh=True)
                new_ids = frozenset(id(b) for b in new)
                leaving = [b for b in old if id(b) not in new_ids]
                entering = [b for b in new if id(b) not in old_ids]
            # the shadow holds the edges of every basis GSV attached before: the staying ones'
            # count is its count less the leaving ones'
            staying = len(comp._shadow._edges) - sum(len(b._edges) for b in leaving)
            if sum(len(b._edges) for b in (*leaving, *entering)) > staying:
                comp._rebuild(old, new)  # cheaper than edge by edge: build a new merged graph
            else:
                for b in leaving:
                    comp._detach(b)
                for b in entering:
                    comp._attach(b)
            comp._attached = tuple(new)
            comp._attached_ids = new_ids
            todo.extend(p for p in (r() for r in comp._parents) if p is not None)

    def _rebuild(self, old: Sequence[BasisGraph], new: Sequence[BasisGraph]) -> None:
        """Replace the merged graph by one built from ``new``: the largest basis GSV's tables
        copied, the others' edges inserted. All the basis GSVs' locks are held meanwhile (no
        change can be told half-way); readers keep the old graph until the new one is
        published by one assignment. Only called under the module lock, so no other thread
        holds two basis locks at once."""
        sh = BasisGraph(self.name, self.relation_type)
        sh.stats = self.stats
        refs: dict[str, int] = {}
        old_ids = {id(b) for b in old}
        both = [*old, *(b for b in new if id(b) not in old_ids)]
        with contextlib.ExitStack() as stack:
            for b in both:
                stack.enter_context(b._lock)
            for b in both:
                b._listeners = tuple(r for r in b._listeners
                                     if r() is not self and r() is not None)
            first = max(new, key=lambda b: len(b._edges), default=None)
            if first is not None:
                sh._copy_tables(first)
                refs.update(dict.fromkeys(first._adj, 1))
            for b in new:
                b._listeners = (*b._listeners, weakref.ref(self))
                if b is first:
                    continue
                for node in b._adj:
                    n = refs.get(node, 0)
                    refs[node] = n + 1
                    if n == 0:
                        sh._new_node(node)
                for edge in b._edges.values():
                    sh._link(edge)
            self._node_refs = refs
            self._shadow = sh

    def _attach(self, b: BasisGraph) -> None:
        """Put a basis GSV's nodes and edges into the shadow and listen to its changes."""
        sh = self._shadow
        with b._lock, sh._lock:
            b._listeners = (*(r for r in b._listeners if r() is not None), weakref.ref(self))
            sh._busy += 1
            try:
                if not sh._adj:  # the first basis Graph (a new composite): copy its tables
                    sh._copy_tables(b)
                    self._node_refs.update(dict.fromkeys(b._adj, 1))
                    return
                for node in b._adj:
                    self._count_node(node)
                for edge in b._edges.values():
                    sh._link(edge)
            finally:
                sh._version += 1
                sh._busy -= 1

    def _detach(self, b: BasisGraph) -> None:
        """Take a basis GSV's edges (and the nodes no other basis GSV holds) out of the shadow
        and stop listening to it."""
        sh = self._shadow
        with b._lock, sh._lock:
            b._listeners = tuple(r for r in b._listeners if r() is not self and r() is not None)
            sh._busy += 1
            try:
                for edge in b._edges.values():
                    sh._unlink(edge)
                for node in b._adj:
                    self._uncount_node(node)
            finally:
                sh._version += 1
                sh._busy -= 1

    def _count_node(self, node: str) -> None:
        n = self._node_refs.get(node, 0)
        self._node_refs[node] = n + 1
        if n == 0:
            self._shadow._new_node(node)

    def _uncount_node(self, node: str) -> None:
        n = self._node_refs[node] - 1
        if n:
            self._node_refs[node] = n
        else:
            del self._node_refs[node]
            self._shadow._forget_node(node)

    def _shadow_change(self, fn: Callable[[Any], None], item: Any) -> None:
        sh = self._shadow
        with sh._lock:
            sh._busy += 1
            try:
                fn(item)
            finally:
                sh._version += 1
                sh._busy -= 1

    # what a basis Graph tells its composites (under its lock, before its version bump)
    def _node_added(self, basis: BasisGraph, node: str) -> None:
        self._shadow_change(self._count_node, node)

    def _node_removed(self, basis: BasisGraph, node: str) -> None:
        self._shadow_change(self._uncount_node, node)

    def _check_source_free(self, edge: Edge) -> None:
        """Refuse ``edge`` (about to enter a basis GSV this composite holds) when its state
        variable or timeline is already the source of an edge of another of its basis GSVs."""
        first = self._shadow._sources.get(id(edge.source))
        if first is not None and first is not edge:
            _refuse_shared_source(self, edge, first)

    def _check_entering_sources(self, entering: Sequence[BasisGraph]) -> None:
        """Refuse a change that would bring into this composite (and each composite holding it)
        basis GSVs whose edges share a state variable or timeline with one another or with
        the basis GSVs already there: the cost is the entering GSVs' edges."""
        comps: list[CompositeGraph] = [self]
        listed = {id(self)}
        k = 0
        while k < len(comps):
            for p in (r() for r in comps[k]._parents):
                if p is not None and id(p) not in listed:
                    listed.add(id(p))
                    comps.append(p)
            k += 1
        for comp in comps:
            attached = comp._attached_ids
            fresh = [b for b in entering if id(b) not in attached]
            seen: dict[int, Edge] = {}
            for b in fresh:
                for sid, e in b._sources.items():
                    first = comp._shadow._sources.get(sid) or seen.get(sid)
                    if first is not None and first is not e:
                        _refuse_shared_source(comp, e, first)
                    seen[sid] = e

    def _edge_added(self, basis: BasisGraph, edge: Edge) -> None:
        self._shadow_change(self._shadow._link, edge)

    def _edge_removed(self, basis: BasisGraph, edge: Edge) -> None:
        self._shadow_change(self._shadow._unlink, edge)

    def _version_key(self) -> Any:
        # caches keyed by it live on this composite; every change below it draws a new stamp
        return self._stamp

    def _basis_graphs(self) -> list[BasisGraph]:
        return list(self._attached)

    def _holds_basis(self, basis: Any) -> bool:
        return id(basis) in self._attached_ids

    def _adjacency(self) -> Adjacency:
        return self._shadow._adj

    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        return self._shadow._tree_path(frm, to)

    def _edge_map(self) -> dict[int, Edge]:
        out: dict[int, Edge] = {}
        for b in self._basis_graphs():
            out.update(b._edges.copy())
        return out

    def _cycle_rank(self, node: str) -> int | None:
        return self._shadow._cycle_rank(node)

    def _component_size(self, node: str) -> int | None:
        return self._shadow._component_size(node)

    def _dependency_table(self) -> DependencyTable:
        key = self._dep_stamp  # (read first: a table merged later is at least as new)
        if self._dep_cache is not None and self._dep_cache[0] == key:
            return self._dep_cache[1]
        table: dict[tuple[int, int], Any] = {}
        for c in self._constituents:
            merge_table(table, c._dependency_table())
        merge_table(table, self._deps)
        self._dep_cache = (key, table)
        return table

    def set_dependency(self, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
        """Set a cross-covariance between two edges anywhere in this composite."""
        publish_dependency(self, e1, e2, cross_covariance)

    def set_dependencies(self, dependencies: dict[tuple[Edge, Edge], Any]) -> None:
        """Set several dependencies between edges anywhere in this composite, validated
        together (as :meth:`BasisGSV.set_dependencies`). All or nothing."""
        publish_dependencies(self, dependencies)

    def remove_dependency(self, e1: Edge, e2: Edge) -> None:
        """Remove a dependency set on this composite (one set in a constituent is removed
        there)."""
        drop_dependency(self, e1, e2)



def _common_type(name: str, cons: Sequence[Graph]) -> type[Relationship]:
    if not cons:
        raise TopologyError(f"composite {name!r} needs at least one constituent GSV")
    for c in cons:
        if not isinstance(c, Graph):
            raise ArgumentTypeError(
                f"composite {name!r}: constituents must be GSVs; got {show(c)}"
            )
    rt = cons[0].relation_type
    for c in cons[1:]:
        if c.relation_type is not rt:
            raise InvalidRelationshipError(
                f"composite {name!r}: constituents must share one relationship type; "
                f"{cons[0].name!r} holds {rt.__name__}, {c.name!r} holds "
                f"{c.relation_type.__name__}"
            )
    return rt


def _descendants(g: Graph) -> list[Graph]:
    out: list[Graph] = []
    if isinstance(g, CompositeGraph):
        for c in g._constituents:
            out.append(c)
            out.extend(_descendants(c))
    return out


def _refuse_shared_source(comp: CompositeGraph, edge: Edge, first: Edge) -> None:
    src: Any = edge.source
    kind = "state variable" if isinstance(src, StateVariable) else "timeline"
    raise TopologyError(
        f"composite {comp.name!r}: {kind} {src.name!r} is the source of edge {first.label()} and "
        f"of edge {edge.label()}. A {kind} holds one direct relationship: in one composite its "
        "one estimate would count as two independent ones (fusing the two would halve its "
        f"variance). Keep the edge in one of the two GSVs (the composite sees it there), or "
        f"give the other edge its own {kind}"
    )


def _check_constituents(
    self: CompositeGraph, existing: Sequence[Graph], cons: Sequence[Graph]
) -> None:
    """Refuse ``cons`` as new constituents next to ``existing`` (already checked)."""
    listed = {id(c) for c in existing}
    for c in cons:
        if isinstance(c, ImplicitGraph):
            raise TopologyError(
                f"composite {self.name!r}: implicit GSV {c.name!r} cannot be a constituent (its "
                "edges are computed on demand, so no merged graph can hold them, and it would "
                "be invisible to the composite's queries); query it on its own, or give the "
                "composite a basis GSV holding the edges it needs"
            )
    for c in cons:
        if c is self or any(d is self for d in _descendants(c)):
            raise TopologyError(
                f"composite {self.name!r} cannot contain itself (through {c.name!r})"
            )
        if id(c) in listed:
            raise TopologyError(f"composite {self.name!r}: Graph {c.name!r} is listed twice")
        listed.add(id(c))


def _flat_bases(cons: Sequence[Graph], fresh: bool = False) -> list[BasisGraph]:
    """The basis GSVs of ``cons`` (at any depth), each once, in order; ``fresh``: of nested
    composites from their constituents, not from what they attached (which lags behind while
    a change of constituents is being followed up the composites)."""
    out: list[BasisGraph] = []
    seen: set[int] = set()
    for c in cons:
        bases = _flat_bases(c._constituents, True) if fresh and isinstance(
            c, CompositeGraph) else c._basis_graphs()
        for b in bases:
            if id(b) not in seen:
                seen.add(id(b))
                out.append(b)
    return out
