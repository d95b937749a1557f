"""The public graph classes, assembled once from the layers below: a structure
(:mod:`gsv.graph`) with derivation queries (:mod:`gsv.derive`) and analysis
(:mod:`gsv.analysis`). No lower layer imports this module."""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

from .analysis import AnalysisQueries
from .derive import DerivationQueries
from .graph import BasisGraph, CompositeGraph, EdgeProvider, Graph, ImplicitGraph
from .relations import Relationship

__all__ = ["GSV", "BasisGSV", "CompositeGSV", "ImplicitGSV"]

#: the relationship type a GSV holds (``BasisGSV("arm", gsv.Transform)`` is a
#: ``BasisGSV[Transform]``: its ``relationship()`` gives a Transform, for type checkers too)
R = TypeVar("R", bound=Relationship)


class GSV(DerivationQueries[R], AnalysisQueries, Graph):
    """What every graph state variable offers: its nodes and edges, and derivation queries."""

    def __init__(self, name: str, relation_type: type[R]) -> None:
        super().__init__(name, relation_type)
        self._init_queries()


class BasisGSV(BasisGraph, GSV[R]):
    __doc__ = BasisGraph.__doc__

    def __init__(self, name: str, relation_type: type[R]) -> None:
        super().__init__(name, relation_type)


class CompositeGSV(CompositeGraph, GSV[R]):
    __doc__ = CompositeGraph.__doc__

    def __init__(self, name: str, constituents: Iterable[GSV[R]]) -> None:
        super().__init__(name, constituents)


class ImplicitGSV(ImplicitGraph, GSV[R]):
    __doc__ = ImplicitGraph.__doc__

    def __init__(self, name: str, relation_type: type[R], provider: EdgeProvider, *,
                 cache_nodes: int = 1_000_000) -> None:
        super().__init__(name, relation_type, provider, cache_nodes=cache_nodes)
