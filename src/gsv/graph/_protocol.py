"""The internal protocol between the graph layer and the layers above it.

Search, derivation and analysis code read a graph only through the members declared here
(structural typing: every :class:`~gsv.graph.Graph` provides them). Names with a leading
underscore are internal: users never need them, but they are a contract between gsv's layers,
kept in one place so that a reader sees everything one layer may ask of another.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence
from contextlib import AbstractContextManager
from typing import Any, Protocol

from ..relations import Relationship
from ._cache import LRUCache
from ._dependencies import DependencyTable
from ._edge import Edge, Hop
from ._forest import Adjacency, SpanningForest

__all__ = ["BasisInternals", "EdgeInternals", "GraphView"]


class GraphView(Protocol):
    """What the search, derive and analysis layers may read of a graph."""

    name: str
    relation_type: type[Relationship]
    #: False bypasses every cache of the graph's queries (for testing)
    cache: bool
    #: joint covariances of constant paths already checked: edge ids -> version key
    _joint_checked: LRUCache[tuple[int, ...], Any]

    @property
    def nodes(self) -> tuple[str, ...]: ...
    @property
    def edges(self) -> tuple[Edge, ...]: ...
    def __contains__(self, node: object) -> bool: ...
    def dependency(self, e1: Edge, e2: Edge, t: Any = None) -> Any: ...

    def _version_key(self) -> Any: ...
    def _adjacency(self) -> Adjacency: ...
    def _dependency_table(self) -> DependencyTable: ...
    def _basis_graphs(self) -> Sequence[Any]: ...
    def _edge_map(self) -> dict[int, Edge]: ...
    def _holds(self, edge: Edge) -> bool: ...
    def _holds_basis(self, basis: Any) -> bool: ...
    def _check_node(self, node: Any) -> None: ...
    def _raise_no_path(self, frm: str, to: str) -> None: ...
    def _tree_path(self, frm: str, to: str) -> tuple[tuple[Hop, ...] | None] | None: ...
    def _cycle_rank(self, node: str) -> int | None: ...
    def _component_size(self, node: str) -> int | None: ...
    def _settle(self) -> None: ...
    def _writers_held(self) -> AbstractContextManager[None]: ...


class BasisInternals(Protocol):
    """What a composite graph reads and changes of the basis graphs it merges (their tables
    under their lock, busy; see :class:`~gsv.graph.CompositeGraph`)."""

    _adj: dict[str, Sequence[tuple[Edge, str, bool]]]
    _edges: dict[int, Edge]
    _lock: threading.RLock
    _busy: int
    _version: int
    _forest: SpanningForest
    _listeners: tuple[weakref.ref[Any], ...]
    #: the edge of each state variable or timeline (by id), each on one edge only
    _sources: dict[int, Edge]

    def _new_node(self, node: str) -> None: ...
    def _forget_node(self, node: str) -> None: ...
    def _link(self, edge: Edge) -> None: ...
    def _unlink(self, edge: Edge) -> None: ...
    def _copy_tables(self, b: Any) -> None: ...


class BasisListener(Protocol):
    """What a basis graph asks of the composites holding it (its listeners), under its lock
    before a change (the change itself is told through ``_edge_added`` and the like), and what
    it sets in them after each change, version bumped (:meth:`BasisGraph._bump`)."""

    #: the composite's version key, a fresh :data:`~gsv.graph._structure.STAMPS` number
    _stamp: int
    #: the key of the composite's merged dependency table, fresh after each change of a table
    _dep_stamp: int

    def _check_source_free(self, edge: Edge) -> None: ...


class EdgeInternals(Protocol):
    """What the basis graph holding an edge may do to it."""

    def _release(self) -> None:
        """Forget the owner: the edge was removed (``edge.gsv`` becomes None)."""
