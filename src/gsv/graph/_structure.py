"""What every graph of relationships is: named nodes, edges, dependencies and versions.

:class:`Graph` is the structure every GSV shares; it answers no queries (those are the derive
and analysis layers, assembled with it into the public classes in :mod:`gsv.api`). Concrete
graphs provide the internal protocol of :class:`gsv.graph.GraphView`: a version key that
changes with every topology or dependency change, the adjacency (``node -> ((edge, neighbour,
forward), ...)``, tuples replaced whole, never mutated), the dependency table, the basis graphs
holding the edges, and what their component tables know without a search.
"""

from __future__ import annotations

import contextlib
import itertools
import threading
from abc import ABC, abstractmethod
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from ..errors import (
    ArgumentTypeError,
    InvalidRelationshipError,
    NoPathError,
    TopologyError,
    UnknownNodeError,
)
from ..relations import Relationship
from ..timelines import MatrixTimeline
from ._args import edge_arg, node_arg, show, snapshot, suggestions
from ._dependencies import DependencyTable
from ._edge import Edge, Hop
from ._forest import Adjacency, SpanningForest, reachable

__all__ = ["STAMPS", "STRUCTURE_LOCK", "Graph"]

#: Serializes changes of composites' constituents (rare), so that the basis GSVs attached to
#: every composite, nested or not, follow them without lock-order cycles; a thread holds two
#: basis GSVs' locks at once only under it.
STRUCTURE_LOCK = threading.RLock()

#: Version stamps of composites: each change below a composite (in any basis GSV it holds, at
#: any depth, or in a composite between) gives it a fresh stamp, drawn here after the change is
#: published. ``next`` is atomic, so concurrent writers never hand a composite a stamp it had
#: before (a plain ``+= 1`` could lose an update and repeat one).
STAMPS = itertools.count(1)


class Graph(ABC):
    """The structure of a graph state variable: its nodes, edges and dependencies."""

    name: str
    relation_type: type[Relationship]

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        if not isinstance(name, str) or not name:
            raise TopologyError(f"a GSV name must be a non-empty string; got {name!r}")
        if not (isinstance(relation_type, type) and issubclass(relation_type, Relationship)):
            raise InvalidRelationshipError(
                f"GSV {name!r}: relation_type must be a Relationship subclass such as "
                f"gsv.Transform or gsv.Offset; got {relation_type!r}"
            )
        self.name = name
        self.relation_type = relation_type

    # ------------------------------------------------------------------ internal protocol
    @abstractmethod
    def _version_key(self) -> Any:
        """A value that changes whenever the topology or a dependency changes."""

    @abstractmethod
    def _adjacency(self) -> Adjacency:
        """``node -> ((edge, neighbour, forward), ...)``."""

    @abstractmethod
    def _dependency_table(self) -> DependencyTable:
        """``(id_a, id_b) -> E[ξ_a ξ_bᵀ]`` for every dependency of the graph."""

    @abstractmethod
    def _basis_graphs(self) -> Sequence[Any]:
        """The basis graphs holding this graph's edges (each once)."""

    def _edge_map(self) -> dict[int, Edge]:
        """``edge id -> edge`` of every edge (a copy)."""
        out: dict[int, Edge] = {}
        for b in self._basis_graphs():
            out.update(b._edge_map())
        return out

    def _holds_basis(self, basis: Any) -> bool:
        """Whether ``basis`` is one of the basis graphs holding this graph's edges."""
        return any(basis is b for b in self._basis_graphs())

    def _holds(self, edge: Edge) -> bool:
        """Whether ``edge`` is one of this graph's edges now (a lookup in its basis graph's
        table, no copy: user searches ask this for every hop they yield)."""
        owner = edge.gsv
        return owner is not None and self._holds_basis(owner) and \
            owner._edges.get(edge.id) is edge

    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None:
        """``(path,)`` when ``frm`` and ``to`` share a tree component (its only simple path),
        ``(None,)`` when they are in different components, None when unknown without a search."""
        return None

    def _component_size(self, node: str) -> int | None:
        """The size of ``node``'s component when known without a search (else None)."""
        return None

    def _cycle_rank(self, node: str) -> int | None:
        """Independent cycles of ``node``'s component (edges - nodes + 1), when known."""
        return None

    def _settle(self) -> None:
        """Wait until no writer of this graph's basis graphs is half-way through a change (they
        hold their lock while they write), so the version read next is the new one; and no
        composite is half-way through a change of constituents (they hold STRUCTURE_LOCK, and
        change their version key before their merged graph)."""
        with STRUCTURE_LOCK:
            pass
        for b in self._basis_graphs():
            with b._lock:
                pass

    @contextlib.contextmanager
    def _writers_held(self) -> Iterator[None]:
        """Hold off every writer of this graph's topology meanwhile: :data:`STRUCTURE_LOCK`
        first (no composite's constituents change), then its basis graphs' locks, read once
        under it (the order composites take them in). For a query that kept losing its
        candidates to concurrent changes."""
        with contextlib.ExitStack() as stack:
            stack.enter_context(STRUCTURE_LOCK)
            for b in self._basis_graphs():
                stack.enter_context(b._lock)
            yield

    # ------------------------------------------------------------------ structure
    @property
    def nodes(self) -> tuple[str, ...]:
        """Node names, in the order they were first added."""
        return tuple(snapshot(self._adjacency()))

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Every edge, in the order added (constituents in order for a composite)."""
        return tuple(self._edge_map().values())

    def has_node(self, node: str) -> bool:
        node_arg(node, "node")
        return node in self._adjacency()

    def __contains__(self, node: object) -> bool:
        return isinstance(node, str) and node in self._adjacency()

    def edges_of(self, node: str) -> tuple[Edge, ...]:
        """The edges touching ``node``."""
        self._check_node(node)
        return tuple(e for e, _, _ in self._adjacency().get(node, ()))

    def dependency(self, e1: Edge, e2: Edge, t: Any = None) -> Any:
        """The cross-covariance ``E[xi_e1 xi_e2^T]`` if one was set, else None; a time-varying
        one is evaluated at ``t`` (or returned as its MatrixTimeline when ``t`` is None)."""
        edge_arg(e1, "dependency")
        edge_arg(e2, "dependency")
        table = self._dependency_table()
        flip = e1.id > e2.id
        c = table.get((e2.id, e1.id) if flip else (e1.id, e2.id))
        if c is None:
            return None
        if isinstance(c, MatrixTimeline):
            if t is None:
                return c if not flip else MatrixTimeline(
                    c.times, np.swapaxes(c.matrices, -1, -2), name=c.name)
            c = c.at(t)
        return np.swapaxes(c, -1, -2) if flip else c

    def components(self) -> list[set[str]]:
        """The connected components, as sets of node names (of one moment: the copy is taken
        with the writers held off, as each edge change writes both its ends' entries)."""
        with self._writers_held():
            adj = self._adjacency()
            snap = adj.copy() if isinstance(adj, dict) else adj
        forest = SpanningForest.build(snap)
        return [set(c.nodes) for c in forest.comps.values()]

    def _check_node(self, node: Any) -> None:
        adj = self._adjacency()
        if isinstance(node, str) and node in adj:
            return
        if not isinstance(node, str):
            raise ArgumentTypeError(
                f"a node of GSV {self.name!r} is a name (a string); got {show(node)}"
            )
        close = suggestions(node, adj)
        hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else "."
        count = len(adj)
        try:
            first = list(itertools.islice(adj, 20))
        except RuntimeError:  # resized by another thread; the message only shows examples
            first = []
        shown = ", ".join(first) + (f" (+{count - len(first)} more)" if count > len(first) else "")
        raise UnknownNodeError(
            f"Unknown node {node!r} in GSV {self.name!r}{hint} "
            f"Known nodes: {shown if count else '(none)'}",
            node=node, suggestions=tuple(close),
        )


    def _raise_no_path(self, frm: str, to: str) -> None:
        adj = self._adjacency()
        rt = self.relation_type
        if not rt.core.invertible and not getattr(adj, "directed", False) and to in reachable(
                adj, frm):
            raise NoPathError(
                f"No path from {frm!r} to {to!r} in GSV {self.name!r} walking its edges "
                f"forward: {rt.__name__} has no inverse (an edge gives the way from its frm to "
                f"its to only), and the edges joining them lead the other way; add an edge "
                f"{frm!r}→... that leads to {to!r}"
            )
        a = self._component_size(frm)
        if a is None:
            a = len(reachable(adj, frm))
        b = self._component_size(to)
        if b is None:
            b = len(reachable(adj, to))
        raise NoPathError(
            f"No path from {frm!r} to {to!r} in GSV {self.name!r}: they are in different "
            f"components ({frm!r} in one of {a} node{'s' * (a != 1)}, {to!r} in one of "
            f"{b} node{'s' * (b != 1)}); add an edge joining them"
        )


    def __repr__(self) -> str:
        adj = self._adjacency()
        return (
            f"{type(self).__name__}({self.name!r}, {self.relation_type.__name__}, "
            f"{len(adj)} nodes, {len(self.edges)} edges)"
        )


