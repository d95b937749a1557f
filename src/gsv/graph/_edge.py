"""Edges (direct relationships) and hops (an edge walked in one direction)."""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING, Any, NamedTuple

from ..errors import TimeRequiredError
from ..relations import Relationship
from ..timelines import StateVariable

if TYPE_CHECKING:
    from ._gsv import BasisGSV

_ids = itertools.count()


class Edge:
    """A direct relationship ``R_frm_to`` of a basis GSV: the state of ``to`` relative to ``frm``.

    Its ``source`` is a constant relationship value or a :class:`~gsv.StateVariable`. Edges are
    compared by identity: two edges between the same nodes (two sensors of one relationship) are
    different edges.
    """

    __slots__ = ("_inv", "_owner", "frm", "id", "name", "source", "to")

    def __init__(
        self, frm: str, to: str, source: Relationship | StateVariable[Any], owner: BasisGSV,
        name: str | None,
    ) -> None:
        self.frm = frm
        self.to = to
        self.source = source
        self.name = name
        self.id = next(_ids)
        self._owner: BasisGSV | None = owner
        self._inv: Relationship | None = None

    @property
    def gsv(self) -> BasisGSV | None:
        """The basis GSV holding this edge (None once removed)."""
        return self._owner

    @property
    def gsv_name(self) -> str:
        return self._owner.name if self._owner is not None else "<removed>"

    @property
    def is_constant(self) -> bool:
        return isinstance(self.source, Relationship)

    def value_at(self, t: Any, *, inverted: bool = False) -> Relationship:
        """The direct relationship at time ``t`` (``None`` only for constant edges)."""
        src = self.source
        if isinstance(src, Relationship):
            if not inverted:
                return src
            if self._inv is None:
                self._inv = src.inv()
            return self._inv
        if t is None:
            raise TimeRequiredError(
                f"t=None, but edge {self.label()} is time-varying ({src!r}); pass t= "
                "(seconds on the graph's clock)"
            )
        v: Relationship = src.at(t)
        return v.inv() if inverted else v

    def label(self) -> str:
        tag = f" {self.name!r}" if self.name else ""
        return f"{self.frm}→{self.to}{tag} [{self.gsv_name}]"

    def __repr__(self) -> str:
        return f"Edge({self.label()})"


class Hop(NamedTuple):
    """One step of a derivation: an edge walked forward (frm→to) or backward (inverted)."""

    edge: Edge
    forward: bool

    @property
    def start(self) -> str:
        return self.edge.frm if self.forward else self.edge.to

    @property
    def end(self) -> str:
        return self.edge.to if self.forward else self.edge.frm

    def __repr__(self) -> str:
        e = self.edge
        tag = f" {e.name!r}" if e.name else ""
        inv = "" if self.forward else "⁻¹"
        return f"{e.frm}→{e.to}{tag}{inv} [{e.gsv_name}]"
