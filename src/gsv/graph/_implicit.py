"""Implicit graphs: direct relationships computed on demand (paper section 5).

"A GSV may represent direct relationships as queries on the derived state, rather than by
storing each direct relationship." An :class:`ImplicitGSV` asks an *edge provider* for the edges
leaving a node only when a search reaches that node, so a graph of millions of nodes (every cell
of an elevation map) is never materialized.

The provider protocol::

    class Provider:
        def edges_from(self, node) -> Iterable[tuple[node, Relationship]]:
            '''The moves out of ``node``: (neighbour, R_node_neighbour).'''
        def has_node(self, node) -> bool: ...
        version: int            # optional: bump when the underlying state changes

Nodes may be any hashable (a grid cell ``(i, j)``). Edges are walked forward only (as provided);
a relationship type with an inverse can still be queried backwards by providing both moves.
Provided edges are cached per node until the provider's version changes.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from ..errors import (
    ArgumentTypeError,
    CallbackError,
    InvalidArgumentError,
    NoPathError,
    UnknownNodeError,
    UnsupportedOperationError,
)
from ..relations import Relationship
from ._basis import BasisGraph
from ._dependencies import DependencyTable
from ._edge import Edge
from ._structure import Graph


class EdgeProvider(Protocol):
    def edges_from(self, node: Any) -> Iterable[tuple[Any, Relationship]]: ...

    def has_node(self, node: Any) -> bool: ...


#: mixed into provided edges' ids (distinct from a basis graph's small ones)
_PROVIDED = "gsv.ImplicitGSV edge"


class _LazyAdjacency(Mapping[Any, Sequence[tuple[Edge, Any, bool]]]):
    #: each node lists only the edges leaving it (searches must walk forward from the start)
    directed = True

    def __init__(self, owner: ImplicitGraph) -> None:
        self._owner = owner
        self._cache: dict[Any, list[tuple[Edge, Any, bool]]] = {}

    def __getitem__(self, node: Any) -> list[tuple[Edge, Any, bool]]:
        hit = self._cache.get(node)
        if hit is not None:
            return hit
        owner = self._owner
        if not owner.provider.has_node(node):
            raise KeyError(node)
        out: list[tuple[Edge, Any, bool]] = []
        rt = owner.relation_type
        got = owner.provider.edges_from(node)
        try:
            moves = list(got)
        except TypeError:
            raise CallbackError(
                f"implicit GSV {owner.name!r}: provider.edges_from({node!r}) must return an "
                f"iterable of (neighbour, {rt.__name__}) pairs; got {type(got).__name__}"
            ) from None
        for move in moves:
            if not (isinstance(move, tuple) and len(move) == 2):
                raise CallbackError(
                    f"implicit GSV {owner.name!r}: provider.edges_from({node!r}) must yield "
                    f"(neighbour, {rt.__name__}) pairs; got {move!r:.60}"
                )
            nbr, value = move
            if type(value) is not rt:
                raise CallbackError(
                    f"implicit GSV {owner.name!r} holds {rt.__name__}; its provider gave "
                    f"{type(value).__name__} for {node!r}→{nbr!r}"
                )
            if value.shape != ():
                raise CallbackError(
                    f"implicit GSV {owner.name!r}: its provider gave a batch of values (shape "
                    f"{value.shape}) for {node!r}→{nbr!r}; an edge holds one value"
                )
            e = Edge(node, nbr, value, owner._anchor, None)
            # the same id whenever this move is provided again (after its node fell out of the
            # cache): searches ban and tell edges apart by id, and a new id per provision made
            # one route come back as many
            e.id = hash((_PROVIDED, node, len(out)))
            out.append((e, nbr, True))
        with owner._lock:
            won = self._cache.get(node)
            if won is not None:
                return won  # another thread provided this node meanwhile: one set of edges
            while len(self._cache) >= owner.cache_nodes:
                self._cache.pop(next(iter(self._cache)))  # the oldest entry
            self._cache[node] = out
        return out

    def get(self, node: Any, default: Any = None) -> Any:
        try:
            return self[node]
        except KeyError:
            return default

    def __contains__(self, node: object) -> bool:
        return self._owner.provider.has_node(node)

    def __iter__(self) -> Iterator[Any]:
        raise ArgumentTypeError(
            f"implicit GSV {self._owner.name!r} computes its edges on demand and does not "
            "enumerate its nodes"
        )

    def __len__(self) -> int:
        raise ArgumentTypeError(f"implicit GSV {self._owner.name!r} does not count its nodes")


#: a basis GSV's methods that an implicit GSV leaves to its provider, or has no use for
_TOPOLOGY = frozenset({"add_edge", "add_node", "remove_edge", "remove_node"})
_DEPENDENCIES = frozenset({"set_dependency", "set_dependencies", "remove_dependency"})


class ImplicitGraph(Graph):
    """A GSV whose direct relationships come from an :class:`EdgeProvider` on demand."""

    def __init__(
        self,
        name: str,
        relation_type: type[Relationship],
        provider: EdgeProvider,
        *,
        cache_nodes: int = 1_000_000,
    ) -> None:
        for method in ("edges_from", "has_node"):
            if not callable(getattr(provider, method, None)):
                raise ArgumentTypeError(
                    f"implicit GSV {name!r}: the provider must have edges_from(node) and "
                    f"has_node(node) methods; {type(provider).__name__} has no {method}()"
                )
        if isinstance(cache_nodes, bool) or not isinstance(cache_nodes, int | np.integer):
            raise ArgumentTypeError(
                f"cache_nodes must be a positive integer (nodes whose edges are kept); got "
                f"{cache_nodes!r}"
            )
        if cache_nodes < 1:
            raise InvalidArgumentError(
                f"cache_nodes must be a positive integer (nodes whose edges are kept); got "
                f"{cache_nodes!r}"
            )
        super().__init__(name, relation_type)
        self._lock = threading.Lock()
        self.provider = provider
        self.cache_nodes = int(cache_nodes)
        self._adj = _LazyAdjacency(self)
        self._seen_version = getattr(provider, "version", 0)
        # provided edges need a basis GSV as their owner, for labels and validity
        self._anchor = BasisGraph(name, relation_type)

    def __getattr__(self, name: str) -> Any:
        # (only for attributes not found: a basis GSV's methods, explained)
        what = self.__dict__.get("name", "?")
        if name in _TOPOLOGY:
            raise UnsupportedOperationError(
                f"implicit GSV {what!r} has no {name}(): its nodes and edges are what its "
                "provider's has_node and edges_from say; change what they return, and change "
                "the provider's version attribute so that cached derivations are dropped",
                name=name, obj=self,
            )
        if name in _DEPENDENCIES:
            raise UnsupportedOperationError(
                f"implicit GSV {what!r} has no {name}(): its provided edges are independent "
                "(it holds no dependencies); for correlated edges, give them to a basis GSV "
                "(gsv.BasisGSV) and join the two in a gsv.CompositeGSV",
                name=name, obj=self,
            )
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}",
                             name=name, obj=self)

    def _version_key(self) -> Any:
        self._adjacency()  # a new provider version releases the old edges (kept derivations)
        return (id(self), getattr(self.provider, "version", 0))

    def _adjacency(self) -> _LazyAdjacency:
        v = getattr(self.provider, "version", 0)
        if v != self._seen_version:
            with self._lock:
                old, self._adj = self._adj, _LazyAdjacency(self)
                self._seen_version = v
                cached = list(old._cache.values())
            # the edges of the old version are gone: a derivation kept from before is no
            # longer valid, and evaluating it raises (it would give the old values)
            for moves in cached:
                for e, _, _ in moves:
                    e._release()
        return self._adj

    def _dependency_table(self) -> DependencyTable:
        return {}

    def _basis_graphs(self) -> list[BasisGraph]:
        return []

    def _holds(self, edge: Edge) -> bool:
        return edge.gsv is self._anchor

    @property
    def edges(self) -> tuple[Edge, ...]:
        """Refused, as ``nodes`` is: the edges are computed on demand (``edges_of(node)``
        gives one node's)."""
        raise ArgumentTypeError(
            f"implicit GSV {self.name!r} computes its edges on demand and does not enumerate "
            "them; edges_of(node) gives the edges leaving one node"
        )

    def has_node(self, node: Any) -> bool:
        return self._has(node)

    def __contains__(self, node: object) -> bool:
        try:
            return self._has(node)
        except ArgumentTypeError:
            return False

    def _has(self, node: Any) -> bool:
        try:
            hash(node)
        except TypeError:
            raise ArgumentTypeError(
                f"a node of implicit GSV {self.name!r} must be hashable (a name, a grid cell "
                f"tuple); got {type(node).__name__} {node!r:.60}"
            ) from None
        return bool(self.provider.has_node(node))

    def _check_node(self, node: Any) -> None:
        if not self._has(node):
            raise UnknownNodeError(
                f"Unknown node {node!r} in implicit GSV {self.name!r} (its provider's "
                "has_node says so)", node=node,
            )

    def _raise_no_path(self, frm: str, to: str) -> None:
        raise NoPathError(
            f"No path from {frm!r} to {to!r} in implicit GSV {self.name!r} was found by the search"
        )

    def __repr__(self) -> str:
        rt = self.relation_type.__name__
        return f"ImplicitGSV({self.name!r}, {rt}, provider={self.provider!r})"
