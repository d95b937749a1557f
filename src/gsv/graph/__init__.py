"""The structure of graphs of relationships: nodes, edges, dependencies, versions, components.

This layer answers no queries: search (:mod:`gsv.search`), derivations (:mod:`gsv.derive`) and
analysis (:mod:`gsv.analysis`) sit above it and read graphs through :class:`GraphView`; the
public classes (``gsv.BasisGSV``, ...) are assembled from these structures and those layers in
:mod:`gsv.api`.
"""

from ._args import check_node_name, count, edge_arg, node_arg, show, snapshot, suggestions
from ._basis import BasisGraph, TopologyListener
from ._cache import CACHE_SIZE, LRUCache
from ._composite import CompositeGraph
from ._dependencies import DependencyTable, joint_covariance
from ._edge import Edge, Hop, Source
from ._forest import Adjacency, SpanningForest
from ._implicit import EdgeProvider, ImplicitGraph
from ._protocol import BasisInternals, EdgeInternals, GraphView
from ._structure import Graph

__all__ = [
    "CACHE_SIZE",
    "Adjacency",
    "BasisGraph",
    "BasisInternals",
    "CompositeGraph",
    "DependencyTable",
    "Edge",
    "EdgeInternals",
    "EdgeProvider",
    "Graph",
    "GraphView",
    "Hop",
    "ImplicitGraph",
    "LRUCache",
    "Source",
    "SpanningForest",
    "TopologyListener",
    "check_node_name",
    "count",
    "edge_arg",
    "joint_covariance",
    "node_arg",
    "show",
    "snapshot",
    "suggestions",
]
