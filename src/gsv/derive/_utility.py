"""Utilities: how derivations are ranked (higher is better), by default and from user code."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..relations import Relationship
from ..search import number_result, per_time_result
from ._derivation import Derivation, Utility

__all__ = ["mean_utility", "most_certain", "scorer"]


def mean_utility(u: Any) -> float:
    """One number from per-time utilities: their mean; ``-inf`` when any time scores ``-inf``
    (an unknown value); 0 for an empty batch of times (ties then go to the fewest hops)."""
    u = np.asarray(u, dtype=np.float64)
    if u.size == 0:
        return 0.0
    if np.any(u == -np.inf):
        return float("-inf")
    return float(np.mean(u))


def most_certain(d: Derivation) -> float:
    """The *most certain* utility: minus the trace of the derived covariance (the sum of its
    variances; for ``Transform`` m² and rad² added as numbers), averaged over a batch of times.
    An unknown value scores ``-inf``; an empty batch of times scores 0. It is the default of
    Transform, Offset and Gain GSVs (each type's default is its ``default_utility``)."""
    return mean_utility(Relationship.core.default_utility(d.value))


def scorer(rt: type[Relationship], utility: Utility | None) -> Callable[[Derivation], float]:
    """One number per derivation, higher is better: the user's ``utility`` (checked), or the
    relationship type's ``default_utility`` averaged over the batch of times."""
    if utility is not None:
        user = utility

        def scored(d: Derivation) -> float:
            # an unknown value scores -inf, as with the default utilities: a user's utility
            # is asked only about values known at every time (a rate or a cost of an unknown
            # value is NaN, which it could only return)
            if not d.value.is_known:
                return float("-inf")
            return number_result(user(d), "utility", d)

        return scored

    def default(d: Derivation) -> float:
        raw = rt.core.default_utility(d.value)
        # one per time of the batch (a constant path's value may carry the batch in its
        # covariance only): any shape is averaged
        return mean_utility(per_time_result(raw, f"{rt.__name__}.default_utility",
                                            np.shape(raw), d, number=True))

    return default
