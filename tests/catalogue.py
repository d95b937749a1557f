"""The bad-input catalogue's harness: a fresh world of graphs and state variables per row, a
snapshot of everything a rejected call must leave unchanged, and the check itself.

A row says what a user did wrong, the gsv error (and builtin) it must raise, and a fragment of
the message. ``check(row)`` builds a new :class:`World`, snapshots it, runs the call, checks the
error's type (a :class:`gsv.GSVError`, never a bare builtin or a numpy error) and message, and
checks the snapshot again: nodes, edges, versions, dependencies, samples and answers unchanged.

Catalogue files (``tests/test_bad_inputs*.py``) hold lists of rows and one parametrized test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv


@dataclass(frozen=True)
class Row:
    """One bad input: ``call(world)`` must raise ``error`` with ``match`` in its message
    (case-insensitive) and change nothing. ``builtin`` is the builtin exception the error must
    also be (ValueError for an argument check, TypeError for a wrong kind, KeyError for an
    unknown name...)."""

    id: str
    call: Callable[[World], Any]
    error: type[gsv.GSVError]
    match: str
    builtin: type[BaseException] = Exception


def _cov6(s: float) -> np.ndarray:
    return np.diag([s**2] * 3 + [(s / 10) ** 2] * 3)


class World:
    """A small but complete set of gsv objects, made anew for every row.

    - ``g``: a Transform BasisGSV ``A→B→C→D`` (constants with covariance; ``B→C`` a sampled
      state variable ``sv`` with samples at t = 0..10 s) and a loop edge ``A→D``, with a
      dependency between ``A→B`` and ``C→D``;
    - ``volts``: an Offset BasisGSV ``bus→load`` (constant) and ``load→sensor`` (state variable
      ``vsv``);
    - ``links``: a Link BasisGSV ``ground→relay→rover`` and ``ground→rover``;
    - ``comp``: a CompositeGSV of ``g`` and ``g2`` (``D→E``, constant);
    - ``proxy``: a ProxyStateVariable mirroring ``basis_sv`` (a Transform state variable with
      samples at t = 0..5, received once);
    - ``writer``: the Writer of ``owned``, a state variable with a claimed writer.
    """

    def __init__(self) -> None:
        T = gsv.Transform.from_components
        g = gsv.BasisGSV("arm", gsv.Transform)
        self.e_ab = g.add_edge("A", "B", T([1.0, 0, 0], covariance=_cov6(0.01)))
        sv = gsv.StateVariable("shoulder", gsv.Transform)
        times = np.arange(11.0)
        rots = Rotation.from_euler("z", times[:, None] * 3.0, degrees=True)
        sv.update_many(
            times,
            T(np.stack([times * 0.1, np.zeros(11), np.ones(11)], axis=-1), rots,
              np.broadcast_to(_cov6(0.001), (11, 6, 6))),
        )
        self.sv = sv
        self.e_bc = g.add_edge("B", "C", sv)
        self.e_cd = g.add_edge("C", "D", T([0.0, 0.5, 0], covariance=_cov6(0.02)))
        self.e_ad = g.add_edge("A", "D", T([1.2, 0.5, 1.0], covariance=_cov6(0.05)))
        g.set_dependency(self.e_ab, self.e_cd, np.eye(6) * 1e-6)
        self.g = g

        volts = gsv.BasisGSV("volts", gsv.Offset)
        volts.add_edge("bus", "load", gsv.Offset(-0.7, 1e-4))
        vsv = gsv.StateVariable("load.sensor", gsv.Offset)
        vsv.update_many(np.arange(5.0), gsv.Offset(np.linspace(0.1, 0.5, 5), 1e-6))
        self.vsv = vsv
        volts.add_edge("load", "sensor", vsv)
        self.volts = volts

        links = gsv.BasisGSV("links", gsv.Link)
        links.add_edge("ground", "relay", gsv.Link(1e6, symmetric=True))
        links.add_edge("relay", "rover", gsv.Link(2e6, symmetric=True))
        links.add_edge("ground", "rover", gsv.Link(8e3, symmetric=True))
        self.links = links

        g2 = gsv.BasisGSV("tool", gsv.Transform)
        g2.add_edge("D", "E", T([0.0, 0.0, 0.2]))
        self.g2 = g2
        self.comp = gsv.CompositeGSV("frames", [g, g2])

        basis_sv = gsv.StateVariable("remote.pose", gsv.Transform)
        basis_sv.update_many(np.arange(6.0), T(np.zeros((6, 3)) + [1.0, 2.0, 3.0]))
        proxy = gsv.ProxyStateVariable("remote.pose", gsv.Transform)
        proxy.receive(basis_sv.replication_batch(0))
        self.basis_sv = basis_sv
        self.proxy = proxy

        owned = gsv.StateVariable("owned", gsv.Offset)
        self.writer = owned.claim_writer("estimator")
        self.writer.update(0.0, gsv.Offset(1.0, 0.01))
        self.owned = owned

    # ------------------------------------------------------------------ what must not change
    def snapshot(self) -> tuple[Any, ...]:
        """Everything a rejected call must leave as it was, as comparable plain data."""
        out: list[Any] = []
        for graph in (self.g, self.volts, self.links, self.g2, self.comp):
            out.append((graph.name, graph.nodes, tuple(e.id for e in graph.edges),
                        repr(graph._version_key()), _deps(graph)))
        for s in (self.sv, self.vsv, self.basis_sv, self.proxy, self.owned):
            out.append((s.name, s.version, len(s), _bytes(s.times)))
        out.append(_answer(self.g.relationship("A", "D", t=2.5)))
        out.append(_answer(self.g.relationship("A", "C", t=np.array([0.5, 7.25]))))
        out.append(_answer(self.volts.relationship("bus", "sensor", t=1.5)))
        out.append(_answer(self.links.relationship("ground", "rover")))
        out.append(_answer(self.comp.relationship("A", "E", t=3.0)))
        out.append(_answer(self.proxy.at(np.array([0.0, 2.5]))))
        return tuple(out)


def _bytes(a: Any) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes()


def _deps(graph: gsv.GSV) -> tuple[Any, ...]:
    table = graph._dependency_table()
    return tuple(sorted((k, _bytes(v)) for k, v in table.items() if isinstance(v, np.ndarray)))


def _answer(v: gsv.Relationship) -> tuple[Any, ...]:
    return (v.shape, _bytes(v.params), _bytes(v.covariance), bool(np.all(v.known)))


def check(row: Row) -> None:
    """Run one row: the right error, the right message, nothing changed."""
    world = World()
    before = world.snapshot()
    with pytest.raises(Exception) as info:  # the type is checked below
        row.call(world)
    err = info.value
    assert isinstance(err, row.error), (
        f"{row.id}: expected {row.error.__name__}, got {type(err).__name__}: {err}"
    )
    assert isinstance(err, gsv.GSVError)
    assert isinstance(err, row.builtin), f"{row.id}: {type(err).__name__} is not a {row.builtin}"
    assert row.match.lower() in str(err).lower(), f"{row.id}: message {str(err)!r}"
    assert world.snapshot() == before, f"{row.id}: the rejected call changed something"


def rows_params(rows: list[Row]) -> Any:
    ids = [r.id for r in rows]
    assert len(set(ids)) == len(ids), "duplicate row ids"
    return pytest.mark.parametrize("row", rows, ids=ids)
