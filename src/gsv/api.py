"""The public graph classes, assembled once from the layers below: a structure
(:mod:`gsv.graph`) with derivation queries (:mod:`gsv.derive`) and analysis
(:mod:`gsv.analysis`). No lower layer imports this module."""

from __future__ import annotations

from .analysis import AnalysisQueries
from .derive import DerivationQueries
from .graph import BasisGraph, CompositeGraph, Graph, ImplicitGraph
from .relations import Relationship

__all__ = ["GSV", "BasisGSV", "CompositeGSV", "ImplicitGSV"]


class GSV(DerivationQueries, AnalysisQueries, Graph):
    """What every graph state variable offers: its nodes and edges, and derivation queries."""

    def __init__(self, name: str, relation_type: type[Relationship]) -> None:
        super().__init__(name, relation_type)
        self._init_queries()


class BasisGSV(BasisGraph, GSV):
    __doc__ = BasisGraph.__doc__


class CompositeGSV(CompositeGraph, GSV):
    __doc__ = CompositeGraph.__doc__


class ImplicitGSV(ImplicitGraph, GSV):
    __doc__ = ImplicitGraph.__doc__
