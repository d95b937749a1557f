"""Compiled evaluation plans: constant runs pre-composed once, and large batches in chunks."""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from .._arrays import BoolArray, FloatArray
from ..errors import TimelineRangeError
from ..graph import DependencyTable, Hop
from ..relations import Relationship
from ._compose import evaluate_hops

__all__ = ["CHUNK", "FrozenRun", "compile_plan", "evaluate_chunked"]

#: Batches of more times than this are evaluated in chunks of this many (cache-sized temporaries).
CHUNK = 8192

#: Times per chunk for ``method="fourth"``: its fourth-order terms take kilobytes per time and
#: hop (a 4-edge path at 20 000 times peaked at 162 MB unchunked, 46 MB in chunks; a million
#: times at once would need gigabytes).
FOURTH_CHUNK = 4096

_frozen_ids = itertools.count(-1, -1)


class FrozenRun:
    """A run of constant, independent hops composed once; stands in for them in a plan."""

    __slots__ = ("_inv", "hops", "id", "value")

    def __init__(self, hops: tuple[Hop, ...], value: Relationship) -> None:
        self.hops = hops
        self.value = value
        self.id = next(_frozen_ids)
        self._inv: Relationship | None = None

    is_constant = True

    @property
    def gsv(self) -> Any:
        return self.hops[0].edge.gsv

    def sample(self, t: Any) -> tuple[Relationship, None]:
        return self.value, None

    def inverse_constant(self) -> Relationship:
        if self._inv is None:
            self._inv = self.value.inv()
        return self._inv

    def label(self) -> str:
        return "[" + ", ".join(repr(h) for h in self.hops) + "]"



def compile_plan(
    cls: type[Relationship], hops: tuple[Hop, ...], table: DependencyTable
) -> tuple[Hop, ...]:
    """The evaluation plan of a path: runs of consecutive constant edges that no dependency
    touches are pre-composed once (with their covariance) into one factor; other hops stay
    live."""
    dep_ids = {i for pair in table for i in pair}
    plan: list[Hop] = []
    run: list[Hop] = []

    def flush() -> None:
        if len(run) >= 2:
            value = evaluate_hops(cls, tuple(run), None, {})
            plan.append(Hop(FrozenRun(tuple(run), value), True))  # type: ignore[arg-type]
        else:
            plan.extend(run)
        run.clear()

    for h in hops:
        if h.edge.is_constant and h.edge.id not in dep_ids:
            run.append(h)
        else:
            flush()
            plan.append(h)
    flush()
    return tuple(plan)


def _raise_for_all_times(plan: tuple[Hop, ...], flat: FloatArray) -> None:
    """A chunk's range error names only that chunk's times: raise the first hop's error for
    every time of the whole batch it has no data at (as an unchunked query would), if any."""
    for h in plan:
        covered = h.edge.covers(flat)
        if not np.all(covered):
            h.edge.sample(flat[~covered])  # raises its TimelineRangeError for all of them


def evaluate_chunked(
    cls: type[Relationship],
    plan: tuple[Hop, ...],
    t: FloatArray,
    table: DependencyTable,
    masks: list[BoolArray],
    validate: bool,
    method: str = "first",
) -> Relationship:
    """Evaluate a large batch of times in chunks of ``CHUNK`` (``FOURTH_CHUNK`` for
    ``method="fourth"``): the same vectorized computation, with temporaries small enough to
    stay in cache."""
    if all(h.edge.is_constant for h in plan):
        # one value at every time: computed once and broadcast, as for fewer times
        return evaluate_hops(cls, plan, t, table, masks, None, method, 0, None, validate)
    flat = t.reshape(-1)
    parts = []
    chunk_masks: list[np.ndarray[Any, np.dtype[np.bool_]]] = []
    step = FOURTH_CHUNK if method == "fourth" else CHUNK
    for start in range(0, flat.size, step):
        sub_t = flat[start : start + step]
        sub_masks: list[np.ndarray[Any, np.dtype[np.bool_]]] = []
        try:  # (every chunk validated: a joint covariance may fail at any of its times)
            part = evaluate_hops(cls, plan, sub_t, table, sub_masks, None,
                                 method, 0, None, validate)
        except TimelineRangeError:
            _raise_for_all_times(plan, flat)
            raise
        if part._rate_src is not None and not isinstance(part._rate_src, np.ndarray):
            # the chunk's rate now, from the samples this chunk was evaluated from (a deferred
            # rate would keep every chunk's intermediates alive, and one recomputed when read
            # would see the edges' data as it is then): its intermediates are freed here
            part = type(part).core.new(part._params, part._cov, part._known, part._rate)
        parts.append(part)
        m = np.zeros(sub_t.shape, dtype=bool)
        for x in sub_masks:
            m = m | x
        chunk_masks.append(m)
    if any(np.any(m) for m in chunk_masks):
        masks.append(np.concatenate(chunk_masks).reshape(t.shape))
    shape = t.shape
    params = np.concatenate([p._params for p in parts]).reshape(shape + cls.param_shape)
    cov = None
    if any(p._cov is not None for p in parts):
        cov = np.concatenate([p.covariance for p in parts]).reshape(shape + (cls.dof, cls.dof))
    rate_all = None
    if all(p._rate_src is not None for p in parts):
        rate_all = np.concatenate([p._rate for p in parts]).reshape(shape + (cls.dof,))
    return cls.core.new(params, cov, all(p._known for p in parts), rate_all)


