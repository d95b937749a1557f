"""Proxy GSVs: read-only mirrors of basis GSVs published by another deployment."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..api import BasisGSV
from ..errors import WriteAccessError
from ..relations import Relationship
from ..timelines import ProxyStateVariable
from ._wire import EdgeSpec, Topology

__all__ = ["ProxyGSV"]

_MIRROR = object()  # only a Deployment holds it: users cannot change a proxy GSV


class ProxyGSV(BasisGSV[Any]):
    """A read-only mirror of basis GSV ``name`` of deployment ``source``: its nodes, its edges
    (constants, and proxies of its state variables) and its dependencies, kept current by the
    :class:`~gsv.deploy.Deployment` that made it. It answers every query a GSV answers and
    joins composites like any basis GSV; every change from outside is refused."""

    def __init__(self, name: str, relation_type: type[Relationship], source: str, *,
                 _key: object = None) -> None:
        if _key is not _MIRROR:
            raise WriteAccessError(
                "a ProxyGSV is made by Deployment.proxy_graph(source, name), which keeps it "
                "current")
        super().__init__(name, relation_type)
        self.source = source
        #: the topology number of the mirrored state (0: nothing received yet)
        self.tseq = 0
        #: the basis deployment's store epoch the mirrored state belongs to (None: none yet)
        self.epoch: int | None = None
        self._mirrored: list[tuple[tuple[Any, ...], Any]] = []  # (edge key, edge)
        self._deps_applied: list[tuple[Any, Any]] = []
        self._deps_key: bytes = b""

    # ------------------------------------------------------------------ refused from outside
    def _refuse(self, what: str) -> WriteAccessError:
        return WriteAccessError(
            f"ProxyGSV {self.name!r} mirrors GSV {self.name!r} of deployment {self.source!r}; "
            f"{what} there (its basis deployment), not here")

    def add_node(self, node: str) -> str:
        raise self._refuse("add nodes")

    def add_edge(self, frm: str, to: str, source: Any, *, name: str | None = None) -> Any:
        raise self._refuse("add edges")

    def remove_edge(self, edge: Any) -> None:
        raise self._refuse("remove edges")

    def remove_node(self, node: str) -> None:
        raise self._refuse("remove nodes")

    def set_dependency(self, e1: Any, e2: Any, cross_covariance: Any) -> None:
        raise self._refuse("set dependencies")

    def set_dependencies(self, dependencies: Any) -> None:
        raise self._refuse("set dependencies")

    def remove_dependency(self, e1: Any, e2: Any) -> None:
        raise self._refuse("remove dependencies")

    # ------------------------------------------------------------------ mirroring
    def check_topology(self, top: Topology, proxies: dict[str, ProxyStateVariable[Any]]) -> None:
        """Raise (a :class:`~gsv.GSVError`) if ``top`` cannot be mirrored: another type, an
        invalid constant, dependencies that are not a valid joint covariance. Changes
        nothing: the topology is tried on a scratch GSV first."""
        if top.relation != self.relation_type.__name__:
            raise WriteAccessError(
                f"ProxyGSV {self.name!r} holds {self.relation_type.__name__}; deployment "
                f"{top.deployment!r} published it holding {top.relation}")
        held = {k for k, _ in self._mirrored}
        sources = [self._source_of(e, proxies, validate=self._key_of(e) not in held)
                   for e in top.edges]
        if top.dependencies:
            scratch = BasisGSV(self.name, self.relation_type)
            edges = [scratch.add_edge(e.frm, e.to, src, name=e.name)
                     for e, src in zip(top.edges, sources, strict=True)]
            scratch.set_dependencies({(edges[i], edges[j]): c for i, j, c in top.dependencies})

    def mirror(self, top: Topology, proxies: dict[str, ProxyStateVariable[Any]],
               *, key: object, renew: frozenset[str] = frozenset()) -> None:
        """Become ``top`` (checked by :meth:`check_topology` first): edges kept where they
        did not change (so caches and composites see only what changed), the others removed
        or added, nodes no longer listed removed, dependencies replaced when they changed.
        Edges holding a state variable of ``renew`` (its proxy now interpolates, keeps or
        extrapolates otherwise, as its basis does) are added again, so that the paths this
        GSV and its composites compiled through them are compiled again."""
        if key is not _MIRROR:
            raise self._refuse("mirroring is done by the Deployment")
        old = list(self._mirrored)
        keep: list[tuple[tuple[Any, ...], Any]] = []
        wanted = [self._key_of(e) for e in top.edges]
        pool: dict[tuple[Any, ...], list[Any]] = {}
        for k, edge in old:
            pool.setdefault(k, []).append(edge)
        reused: list[Any | None] = []
        for k, e in zip(wanted, top.edges, strict=True):
            got = pool.get(k)
            reused.append(got.pop(0) if got and e.sv not in renew else None)
        deps_key = b"".join(np.asarray(c, dtype="<f8").tobytes() + bytes(f"{i},{j};", "ascii")
                            for i, j, c in top.dependencies)
        removing = any(lst for lst in pool.values())
        deps_changed = deps_key != self._deps_key or (removing and bool(self._deps_applied))
        if deps_changed:
            for e1, e2 in self._deps_applied:
                BasisGSV.remove_dependency(self, e1, e2)
            self._deps_applied = []
        for lst in pool.values():
            for edge in lst:
                BasisGSV.remove_edge(self, edge)
        for i, e in enumerate(top.edges):
            if reused[i] is None:  # checked by check_topology
                reused[i] = BasisGSV.add_edge(
                    self, e.frm, e.to, self._source_of(e, proxies, validate=False), name=e.name)
            keep.append((wanted[i], reused[i]))
        listed = set(top.nodes)
        for node in top.nodes:
            if node not in self:
                BasisGSV.add_node(self, node)
        for node in [n for n in self.nodes if n not in listed]:
            BasisGSV.remove_node(self, node)
        if top.dependencies and deps_changed:
            pairs = {(keep[i][1], keep[j][1]): c for i, j, c in top.dependencies}
            BasisGSV.set_dependencies(self, pairs)
            self._deps_applied = list(pairs)
        self._deps_key = deps_key
        self._mirrored = keep
        self.tseq = top.tseq
        self.epoch = top.epoch

    def _source_of(self, e: EdgeSpec, proxies: dict[str, ProxyStateVariable[Any]],
                   validate: bool) -> Any:
        if e.sv is not None:
            return proxies[e.sv]
        cls = self.relation_type
        if validate:
            cls.from_params(e.params, e.cov, e.rate)  # raises for invalid values
        # the constant exactly as its basis holds it (validation may change the last bits,
        # e.g. re-orthonormalizing a rotation), so that queries here equal queries there
        return cls.core.new(np.array(e.params), None if e.cov is None else np.array(e.cov),
                            True, None if e.rate is None else np.array(e.rate))

    @staticmethod
    def _key_of(e: EdgeSpec) -> tuple[Any, ...]:
        if e.sv is not None:
            return (e.frm, e.to, e.name, "sv", e.sv)
        return (e.frm, e.to, e.name, "value", np.asarray(e.params).tobytes(),
                None if e.cov is None else np.asarray(e.cov).tobytes(),
                None if e.rate is None else np.asarray(e.rate).tobytes())

    def __repr__(self) -> str:
        return (f"ProxyGSV({self.name!r} of {self.source!r}, {self.relation_type.__name__}, "
                f"{len(self.nodes)} nodes, {len(self.edges)} edges, tseq={self.tseq})")
