"""Derivations: evaluating paths (sampling, composition, Jacobians, covariance, rates), compiled
plans, arbitration among alternatives, budgets, and the query methods of every GSV.

Reads graphs only through :class:`gsv.graph.GraphView`.
"""

from ._arbitration import Candidate, Derivations, arbitrate, per_time, retrying
from ._budget import (
    Budget,
    BudgetTerm,
    Linearization,
    format_value,
    linearize,
    variances_in_units,
)
from ._compose import evaluate_hops
from ._covariance import METHODS, check_method
from ._derivation import Accept, Derivation, Utility, across_times, budget, check_derivation
from ._native import native_available, native_enabled, use_native
from ._plan import CHUNK, FrozenRun
from ._queries import DerivationQueries
from ._sampling import edge_span, latest_common_time
from ._utility import mean_utility, most_certain

__all__ = [
    "CHUNK",
    "METHODS",
    "Accept",
    "Budget",
    "BudgetTerm",
    "Candidate",
    "Derivation",
    "DerivationQueries",
    "Derivations",
    "FrozenRun",
    "Linearization",
    "Utility",
    "across_times",
    "arbitrate",
    "budget",
    "check_derivation",
    "check_method",
    "edge_span",
    "evaluate_hops",
    "format_value",
    "latest_common_time",
    "linearize",
    "mean_utility",
    "most_certain",
    "native_available",
    "native_enabled",
    "per_time",
    "retrying",
    "use_native",
    "variances_in_units",
]
