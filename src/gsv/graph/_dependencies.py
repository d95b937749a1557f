"""Dependencies between direct relationships: cross-covariances ``E[ξ_a ξ_bᵀ]`` between edges,
their validation, and the one builder of joint covariances.

A graph's dependency table maps ``(id_a, id_b)`` with ``id_a < id_b`` to a constant
``(dof, dof)`` array or a :class:`~gsv.timelines.MatrixTimeline`, for the edges' stored
directions. Tables are replaced whole, never mutated, so readers need no lock.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import numpy as np

from .._arrays import FloatArray
from ..errors import (
    ArgumentTypeError,
    CovarianceError,
    InvalidRelationshipError,
    TopologyError,
    UnknownEdgeError,
)
from ..relations import Relationship
from ..relations._checks import as_float_array, check_finite, check_spd
from ..timelines import MatrixTimeline
from ._args import edge_arg, show
from ._edge import Edge


class DependencyHolder(Protocol):
    """What the dependency checks read of a graph (internal protocol)."""

    name: str
    relation_type: type[Relationship]

    @property
    def edges(self) -> tuple[Edge, ...]: ...

    def _basis_graphs(self) -> Sequence[Any]: ...


class DependencyOwner(DependencyHolder, Protocol):
    """A graph that stores dependencies: its table (replaced whole under its lock) and version
    (internal protocol between the basis and composite graphs and this module)."""

    _deps: dict[tuple[int, int], Any]
    _version: int
    _lock: Any


def publish_dependencies(graph: DependencyOwner, dependencies: Any) -> None:
    """Several dependencies validated together (every group of constant edges they correlate
    must have a positive semi-definite joint covariance), then published at once: all or
    nothing."""
    if not isinstance(dependencies, dict):
        raise ArgumentTypeError(
            "set_dependencies takes a dict {(edge1, edge2): cross_covariance}; got "
            f"{show(dependencies)}"
        )
    for key in dependencies:
        if not (isinstance(key, tuple) and len(key) == 2):
            raise ArgumentTypeError(
                f"set_dependencies: each key must be a pair of edges; got {show(key)}"
            )
    checked = [(e1, e2, validate_dependency(graph, e1, e2, c))
               for (e1, e2), c in dependencies.items()]
    with graph._lock:
        table = dict(graph._deps)
        for e1, e2, c in checked:
            store_dependency(table, e1, e2, c)
        check_groups(graph, table, [(e1, e2) for e1, e2, _ in checked])
        graph._deps = table
        graph._version += 1


def drop_dependency(graph: DependencyOwner, e1: Edge, e2: Edge) -> None:
    """Remove the dependency ``graph`` holds between ``e1`` and ``e2`` (UnknownEdgeError when
    it holds none: one set in a constituent is removed there)."""
    edge_arg(e1, "remove_dependency")
    edge_arg(e2, "remove_dependency")
    key = (min(e1.id, e2.id), max(e1.id, e2.id))
    with graph._lock:
        if key not in graph._deps:
            raise UnknownEdgeError(
                f"no dependency between {e1.label()} and {e2.label()} in GSV {graph.name!r}"
            )
        graph._deps = {k: v for k, v in graph._deps.items() if k != key}
        graph._version += 1


def publish_dependency(graph: DependencyOwner, e1: Edge, e2: Edge, cross_covariance: Any) -> None:
    """Validate ``E[ξ_e1 ξ_e2ᵀ]`` and publish ``graph``'s new table with it (then bump the
    version): readers see the old table or the new one, never half of a change."""
    c = validate_dependency(graph, e1, e2, cross_covariance)
    with graph._lock:
        deps = dict(graph._deps)
        store_dependency(deps, e1, e2, c)
        graph._deps = deps
        graph._version += 1


__all__ = [
    "DependencyHolder",
    "DependencyOwner",
    "DependencyTable",
    "check_group",
    "check_groups",
    "drop_dependency",
    "joint_covariance",
    "publish_dependencies",
    "publish_dependency",
    "store_dependency",
    "validate_dependency",
]

DependencyTable = Mapping[tuple[int, int], Any]


def joint_covariance(
    dof: int,
    covariances: Sequence[FloatArray | None],
    cross: Sequence[tuple[int, int, FloatArray]],
) -> FloatArray:
    """The joint covariance ``(..., n·dof, n·dof)`` of ``n`` quantities: ``covariances[i]``
    (``(..., dof, dof)`` or None for exact) on the diagonal, and each ``(i, j, C_ij)`` of
    ``cross`` with its transpose off it (batch axes broadcast)."""
    d = dof
    n = len(covariances)
    batch = np.broadcast_shapes(*(np.shape(c)[:-2] for c in covariances if c is not None),
                                *(np.shape(c)[:-2] for *_, c in cross))
    joint = np.zeros(batch + (n * d, n * d))
    for i, c in enumerate(covariances):
        if c is not None:
            joint[..., i * d : (i + 1) * d, i * d : (i + 1) * d] = c
    for i, j, c in cross:
        joint[..., i * d : (i + 1) * d, j * d : (j + 1) * d] = c
        joint[..., j * d : (j + 1) * d, i * d : (i + 1) * d] = np.swapaxes(c, -1, -2)
    return joint


def store_dependency(
    table: dict[tuple[int, int], Any], e1: Edge, e2: Edge, c: Any
) -> None:
    """Put ``E[ξ_e1 ξ_e2ᵀ]`` into ``table`` under the ordered key."""
    if e1.id < e2.id:
        table[(e1.id, e2.id)] = c
    elif isinstance(c, MatrixTimeline):
        table[(e2.id, e1.id)] = MatrixTimeline(c.times, np.swapaxes(c.matrices, -1, -2),
                                               name=c.name)
    else:
        t = np.array(c.T)
        t.flags.writeable = False
        table[(e2.id, e1.id)] = t


def validate_dependency(
    graph: DependencyHolder, e1: Edge, e2: Edge, cross_covariance: Any
) -> Any:
    """``cross_covariance`` checked as a dependency between two edges of ``graph`` (shape,
    finite, the pair's joint covariance PSD when both are constant), read-only."""
    for e in (e1, e2):
        edge_arg(e, "set_dependency")
        if e.gsv is None or e.gsv not in graph._basis_graphs():
            raise UnknownEdgeError(
                f"edge {e.label()} is not in GSV {graph.name!r}; dependencies join edges of "
                "the GSV they are set on"
            )
    if e1 is e2:
        raise TopologyError(
            f"set_dependency needs two different edges; {e1.label()} was given twice "
            "(an edge's own uncertainty is its covariance)"
        )
    d = graph.relation_type.dof
    if isinstance(cross_covariance, MatrixTimeline):
        if cross_covariance.shape != (d, d):
            raise InvalidRelationshipError(
                f"cross_covariance timeline: expected ({d}, {d}) matrices for "
                f"{graph.relation_type.__name__} edges, got {cross_covariance.shape}"
            )
        _check_timed_joint(e1, e2, cross_covariance)
        return cross_covariance
    c = as_float_array(cross_covariance, "cross_covariance")
    if d == 1 and c.shape == ():
        c = c.reshape(1, 1)
    if c.shape != (d, d):
        raise InvalidRelationshipError(
            f"cross_covariance: expected shape ({d}, {d}) for {graph.relation_type.__name__} "
            f"edges, got {c.shape}"
        )
    check_finite(c, "cross_covariance", relationship=False)
    s1, s2 = e1.source, e2.source
    if isinstance(s1, Relationship) and isinstance(s2, Relationship):
        joint = np.block([[s1.covariance, c], [c.T, s2.covariance]])
        check_spd(joint, f"joint covariance of {e1.label()} and {e2.label()} with this "
                  "dependency")
    out = np.array(c)
    out.flags.writeable = False
    return out


def _check_timed_joint(e1: Edge, e2: Edge, c: MatrixTimeline) -> None:
    """A time-varying dependency checked at its sample times (where both edges have data):
    the pair's joint covariance PSD there. Between samples of a pair of constant edges it is
    then PSD too (a convex combination of PSD matrices with the same diagonal blocks); with a
    time-varying edge every query checks it again."""
    times = np.asarray(c.times)
    both = e1.covers(times) & e2.covers(times)
    if not both.any():
        return
    tt = times[both]
    c1 = np.broadcast_to(e1.value_at(tt).covariance, (len(tt),) + c.shape)
    c2 = np.broadcast_to(e2.value_at(tt).covariance, (len(tt),) + c.shape)
    m = c.matrices[both]
    joint = np.concatenate([np.concatenate([c1, m], axis=-1),
                            np.concatenate([np.swapaxes(m, -1, -2), c2], axis=-1)], axis=-2)
    check_spd(joint, f"joint covariance of {e1.label()} and {e2.label()} with this "
              f"time-varying dependency (at its sample times {tt.tolist()[:8]})")


def check_groups(
    graph: DependencyHolder, table: DependencyTable, new: list[tuple[Edge, Edge]]
) -> None:
    """With the dependencies in ``table``, the joint covariance of every constant edge linked
    by them to a new dependency's edges must be positive semi-definite."""
    by_id = {e.id: e for e in graph.edges}
    for e1, e2 in new:
        check_group(graph, table, by_id, e1, e2)


def check_group(
    graph: DependencyHolder, table: DependencyTable, by_id: dict[int, Edge], e1: Edge, e2: Edge
) -> None:
    """The joint covariance of the constant edges linked by ``table`` to ``e1`` must be
    positive semi-definite (CovarianceError naming them otherwise)."""
    group: list[int] = []
    queue = [e1.id]
    while queue:
        cur = queue.pop()
        if cur in group:
            continue
        group.append(cur)
        for a, b in table:
            if a == cur and b not in group:
                queue.append(b)
            elif b == cur and a not in group:
                queue.append(a)
    edges = [by_id[i] for i in group if i in by_id]
    if len(edges) <= 2 or not all(isinstance(e.source, Relationship) for e in edges):
        return
    covs: list[FloatArray | None] = []
    for e in edges:
        src = e.source
        assert isinstance(src, Relationship)
        covs.append(src.covariance)
    cross = []
    for i, e in enumerate(edges):
        for j in range(i + 1, len(edges)):
            f = edges[j]
            c = table.get((e.id, f.id)) if e.id < f.id else None
            if c is None and e.id > f.id:
                c = table.get((f.id, e.id))
                c = None if c is None or isinstance(c, MatrixTimeline) else np.swapaxes(c, -1, -2)
            if c is not None and not isinstance(c, MatrixTimeline):
                cross.append((i, j, c))
    n = len(edges)
    joint = joint_covariance(graph.relation_type.dof, covs, cross)
    lo = float(np.linalg.eigvalsh(joint)[0])
    if lo < -1e-9 * max(1.0, float(np.max(np.abs(joint)))):
        raise CovarianceError(
            f"the dependency between {e1.label()} and {e2.label()} makes the joint "
            f"covariance of the {n} correlated edges indefinite (smallest eigenvalue "
            f"{lo:.3g}); edges: " + ", ".join(e.label() for e in edges)
        )


