"""The analysis methods every GSV offers: fusion of alternative derivations and loop
consistency (a mixin assembled into the public classes, :mod:`gsv.api`)."""

from __future__ import annotations

from typing import Any

from ..derive import Accept, Derivations, retrying
from ..search import DEFAULT_MAX_PATHS
from ._consistency import ConsistencyReport, consistency_report
from ._fusion import Fusion, fuse

__all__ = ["AnalysisQueries"]


class AnalysisQueries:
    """Uses of a GSV's uncertainty (a mixin: ``self`` also has :class:`DerivationQueries`)."""

    def fuse(
        self,
        frm: str,
        to: str,
        t: Any = None,
        n: int = DEFAULT_MAX_PATHS,
        accept: Accept | None = None,
        *,
        max_paths: int = DEFAULT_MAX_PATHS,
    ) -> Fusion:
        """Fuse up to ``n`` derivations of ``R_frm_to`` (those ``accept`` passes) into one
        estimate, accounting for shared edges and dependencies (see :func:`gsv.fuse`). A
        derivation without a value at every time of ``t`` is left out (``left_out`` counts them,
        and the printout says so)."""
        def once() -> Fusion:
            ds: Derivations = self.derivations(  # type: ignore[attr-defined]
                frm, to, t, n=n, accept=accept, max_paths=max_paths)
            out = fuse(list(ds))
            out.left_out = int(getattr(ds, "unavailable", 0) or 0)
            return out

        # (the derivations are evaluated again: an edge another thread removed between the
        # two restarts the query on the new topology, as relationship() does)
        out: Fusion = retrying(self._view(), once)  # type: ignore[attr-defined]
        return out

    def consistency_report(self, t: Any = None, alpha: float = 0.01) -> ConsistencyReport:
        """Residuals of every independent cycle at ``t``, the inconsistent ones, and the edges
        most likely at fault (see :func:`gsv.consistency_report`)."""
        out: ConsistencyReport = retrying(
            self._view(),  # type: ignore[attr-defined]
            lambda: consistency_report(self, t, alpha))  # type: ignore[arg-type]
        return out
