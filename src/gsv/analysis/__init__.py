"""Uses of uncertainty: fusion of derivations and loop consistency (budgets are
:func:`gsv.derive.budget`, next to the derivations they split)."""

from ._alpha import check_alpha
from ._consistency import (
    ConsistencyReport,
    Residual,
    compare,
    consistency_report,
    fundamental_cycles,
    loop_residual,
)
from ._fusion import FUSE_EXACT_ATOL, Fusion, fuse
from ._queries import AnalysisQueries

__all__ = [
    "FUSE_EXACT_ATOL",
    "AnalysisQueries",
    "ConsistencyReport",
    "Fusion",
    "Residual",
    "check_alpha",
    "compare",
    "consistency_report",
    "fundamental_cycles",
    "fuse",
    "loop_residual",
]
