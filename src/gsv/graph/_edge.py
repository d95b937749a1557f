"""Edges (direct relationships) and hops (an edge walked in one direction)."""

from __future__ import annotations

import itertools
from typing import Any, NamedTuple, Protocol

import numpy as np

from ..errors import TimeRequiredError
from ..relations import Relationship
from ..timelines import StateVariable, Timeline, as_times

Source = Relationship | StateVariable[Any] | Timeline



class EdgeOwner(Protocol):
    """What an edge knows of the basis graph holding it: its name (for labels)."""

    name: str

_ids = itertools.count()


class Edge:
    """A direct relationship ``R_frm_to`` of a basis GSV: the state of ``to`` relative to ``frm``.

    Its ``source`` is a constant relationship value, a :class:`~gsv.StateVariable` (basis, proxy
    or derived) or a :class:`~gsv.timelines.Timeline`; edges see updates at once. Edges are
    compared by id (one object per edge of a basis graph; an implicit graph's move provided again
    keeps its id): two edges between the same nodes (two sensors of one relationship) are
    different edges.
    """

    __slots__ = ("_inv", "_owner", "frm", "id", "name", "source", "to")

    def __init__(
        self, frm: str, to: str, source: Source, owner: EdgeOwner, name: str | None,
    ) -> None:
        self.frm = frm
        self.to = to
        self.source = source
        self.name = name
        self.id = next(_ids)
        self._owner: EdgeOwner | None = owner
        self._inv: Relationship | None = None

    @property
    def gsv(self) -> Any:
        """The basis GSV holding this edge (None once removed)."""
        return self._owner

    @property
    def gsv_name(self) -> str:
        return self._owner.name if self._owner is not None else "<removed>"

    @property
    def is_constant(self) -> bool:
        return isinstance(self.source, Relationship)

    @property
    def version(self) -> int:
        """The source's version (0 for a constant): it changes whenever the edge's values do."""
        src = self.source
        return 0 if isinstance(src, Relationship) else src.version

    def inverse_constant(self) -> Relationship:
        """The inverse of a constant source (computed once)."""
        assert isinstance(self.source, Relationship)
        if self._inv is None:
            self._inv = self.source.inv()
        return self._inv

    def __eq__(self, other: object) -> bool:
        # by id: one Edge object per edge of a basis graph; an implicit graph's move provided
        # again (after its node fell out of the cache) keeps its id, and is the same edge
        return self is other or (type(other) is Edge and other.id == self.id)

    def __hash__(self) -> int:
        return hash(self.id)

    def _release(self) -> None:
        """Called by the owning graph when it removes this edge (internal protocol)."""
        self._owner = None

    def sample(self, t: Any) -> tuple[Relationship, np.ndarray[Any, np.dtype[np.bool_]] | None]:
        """The direct relationship at ``t`` and where it was predicted (None: nowhere)."""
        src = self.source
        if isinstance(src, Relationship):
            return src, None
        if t is None:
            raise TimeRequiredError(
                f"t=None, but edge {self.label()} is time-varying ({src!r}); pass t= "
                "(seconds on the graph's clock)"
            )
        tt = t if isinstance(t, np.ndarray) and t.dtype == np.float64 else as_times(t, "query")
        v, predicted = src._query(tt)
        return v, (predicted if np.any(predicted) else None)

    def value_at(self, t: Any, *, inverted: bool = False) -> Relationship:
        """The direct relationship at time ``t`` (``None`` only for constant edges)."""
        if inverted and isinstance(self.source, Relationship):
            return self.inverse_constant()
        v = self.sample(t)[0]
        return v.inv() if inverted else v

    def covers(self, t: Any) -> np.ndarray[Any, np.dtype[np.bool_]]:
        """Where the edge has a value at ``t``."""
        src = self.source
        tt = as_times(t, "query")
        if isinstance(src, Relationship):
            return np.ones(tt.shape, dtype=bool)
        return src.covers(tt)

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
