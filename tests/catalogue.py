"""The bad-input catalogue's harness: a fresh world of graphs and state variables per row, a
snapshot of everything a rejected call must leave unchanged, and the check itself.

A row says what a user did wrong, the gsv error (and builtin) it must raise, and a fragment of
the message. ``check(row)`` gives the call a new :class:`World` (built when the call first uses
it, and checked to be built like the reference world), runs the call, checks the error's type
(a :class:`gsv.GSVError`, never a bare builtin or a numpy error) and message, and snapshots the
row's world after the call: nodes, edges, versions, dependencies, samples and answers must equal
those of a fresh world.

Cost: a World is deterministic except for edge ids (a process-wide counter), so snapshots record
edge ids relative to the world's first edge (``e_ab``), and the snapshot of a fresh World -- six
relationship queries, most of a row's cost -- is computed once per process and compared with each
row's world *after* its call. Before the call acts on it, each row's world is compared with the
reference on its cheap structural part (everything but the queries), so a world built differently
is reported as such rather than as a change made by the call. A row whose call never uses its
world builds none (see :class:`_LazyWorld`; about 45% of the rows). The constant relationship
values a World is made of are built once per process and shared: values are immutable (read-only
arrays), and ``check`` verifies after every row that their bytes are unchanged.

Catalogue files (``tests/test_bad_inputs*.py``) hold lists of rows and one parametrized test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, cast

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


class _Values:
    """The immutable relationship values every World is made of, built once per process (a
    World still gets new graphs, state variables, proxy and writer)."""

    def __init__(self) -> None:
        T = gsv.Transform.from_components
        self.ab = T([1.0, 0, 0], covariance=_cov6(0.01))
        self.times = np.arange(11.0)
        rots = Rotation.from_euler("z", self.times[:, None] * 3.0, degrees=True)
        self.shoulder = T(
            np.stack([self.times * 0.1, np.zeros(11), np.ones(11)], axis=-1), rots,
            np.broadcast_to(_cov6(0.001), (11, 6, 6)),
        )
        self.cd = T([0.0, 0.5, 0], covariance=_cov6(0.02))
        self.ad = T([1.2, 0.5, 1.0], covariance=_cov6(0.05))
        self.bus_load = gsv.Offset(-0.7, 1e-4)
        self.load_sensor = gsv.Offset(np.linspace(0.1, 0.5, 5), 1e-6)
        self.ground_relay = gsv.Link(1e6, symmetric=True)
        self.relay_rover = gsv.Link(2e6, symmetric=True)
        self.ground_rover = gsv.Link(8e3, symmetric=True)
        self.de = T([0.0, 0.0, 0.2])
        self.remote = T(np.zeros((6, 3)) + [1.0, 2.0, 3.0])
        self.owned = gsv.Offset(1.0, 0.01)

    def fingerprint(self) -> tuple[Any, ...]:
        """The bytes of every shared value (and of the sample times array)."""
        return (_bytes(self.times),) + tuple(
            _answer(v) for v in vars(self).values() if isinstance(v, gsv.Relationship)
        )


_VALUES: _Values | None = None
_VALUES_PRINT: tuple[Any, ...] = ()


def _values() -> _Values:
    global _VALUES, _VALUES_PRINT
    if _VALUES is None:
        _VALUES = _Values()
        _VALUES_PRINT = _VALUES.fingerprint()
    return _VALUES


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
        v = _values()
        g = gsv.BasisGSV("arm", gsv.Transform)
        self.e_ab = g.add_edge("A", "B", v.ab)
        sv = gsv.StateVariable("shoulder", gsv.Transform)
        sv.update_many(v.times, v.shoulder)
        self.sv = sv
        self.e_bc = g.add_edge("B", "C", sv)
        self.e_cd = g.add_edge("C", "D", v.cd)
        self.e_ad = g.add_edge("A", "D", v.ad)
        g.set_dependency(self.e_ab, self.e_cd, np.eye(6) * 1e-6)
        self.g = g

        volts = gsv.BasisGSV("volts", gsv.Offset)
        volts.add_edge("bus", "load", v.bus_load)
        vsv = gsv.StateVariable("load.sensor", gsv.Offset)
        vsv.update_many(np.arange(5.0), v.load_sensor)
        self.vsv = vsv
        volts.add_edge("load", "sensor", vsv)
        self.volts = volts

        links = gsv.BasisGSV("links", gsv.Link)
        links.add_edge("ground", "relay", v.ground_relay)
        links.add_edge("relay", "rover", v.relay_rover)
        links.add_edge("ground", "rover", v.ground_rover)
        self.links = links

        g2 = gsv.BasisGSV("tool", gsv.Transform)
        g2.add_edge("D", "E", v.de)
        self.g2 = g2
        self.comp = gsv.CompositeGSV("frames", [g, g2])

        basis_sv = gsv.StateVariable("remote.pose", gsv.Transform)
        basis_sv.update_many(np.arange(6.0), v.remote)
        proxy = gsv.ProxyStateVariable("remote.pose", gsv.Transform)
        proxy.receive(basis_sv.replication_batch(0))
        self.basis_sv = basis_sv
        self.proxy = proxy

        owned = gsv.StateVariable("owned", gsv.Offset)
        self.writer = owned.claim_writer("estimator")
        self.writer.update(0.0, v.owned)
        self.owned = owned
        # a composite's version key is a stamp drawn from one process-wide counter (never the
        # same twice): recorded relative to the world's own, as edge ids are
        self._stamp0 = self.comp._version_key()

    # ------------------------------------------------------------------ what must not change
    def snapshot(self) -> tuple[Any, ...]:
        """Everything a rejected call must leave as it was, as comparable plain data (edge ids
        relative to this world's first edge, so that two fresh worlds compare equal)."""
        return self.structure() + self.answers()

    def structure(self) -> tuple[Any, ...]:
        """The cheap part of :meth:`snapshot`: nodes, edges (ids, ends, names, sources),
        versions, dependencies and samples."""
        base = self.e_ab.id
        out: list[Any] = []
        for graph in (self.g, self.volts, self.links, self.g2, self.comp):
            key = graph._version_key()
            if graph is self.comp:
                key = key - self._stamp0
            out.append((graph.name, graph.nodes, tuple(self._edge(e, base) for e in graph.edges),
                        repr(key), _deps(graph, base)))
        for s in (self.sv, self.vsv, self.basis_sv, self.proxy, self.owned):
            out.append((s.name, s.version, len(s), _bytes(s.times), s.writer))
        return tuple(out)

    def answers(self) -> tuple[Any, ...]:
        """The expensive part of :meth:`snapshot`: six queries across the world."""
        return (
            _answer(self.g.relationship("A", "D", t=2.5)),
            _answer(self.g.relationship("A", "C", t=np.array([0.5, 7.25]))),
            _answer(self.volts.relationship("bus", "sensor", t=1.5)),
            _answer(self.links.relationship("ground", "rover")),
            _answer(self.comp.relationship("A", "E", t=3.0)),
            _answer(self.proxy.at(np.array([0.0, 2.5]))),
        )

    def _edge(self, e: Any, base: int) -> tuple[Any, ...]:
        src = e.source
        if isinstance(src, gsv.Relationship):
            source: Any = _answer(src)
        else:  # which of this world's state variables (or another object: its type)
            source = next((k for k, o in vars(self).items() if o is src), type(src).__name__)
        return (e.id - base, e.frm, e.to, e.name, source)


def _bytes(a: Any) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes()


def _deps(graph: gsv.GSV, base: int) -> tuple[Any, ...]:
    table = graph._dependency_table()
    return tuple(sorted(
        ((a - base, b - base), _bytes(v) if isinstance(v, np.ndarray) else type(v).__name__)
        for (a, b), v in table.items()
    ))


def _answer(v: gsv.Relationship) -> tuple[Any, ...]:
    return (v.shape, _bytes(v.params), _bytes(v.covariance), bool(np.all(v.known)))


_FRESH: tuple[Any, ...] | None = None


def fresh_snapshot() -> tuple[Any, ...]:
    """The snapshot of a fresh, untouched World (computed once per process)."""
    global _FRESH
    if _FRESH is None:
        _FRESH = World().snapshot()
    return _FRESH


class _LazyWorld:
    """The row's World, built on the call's first use of it (before the call does anything with
    it), its structure then compared with the reference's. A row whose call never touches its
    world (a constructor given bad arguments, say) builds none: it could not have reached one,
    since a World's objects are reachable only through it, and gsv keeps no global state that a
    World's objects read (only the edge-id counter, which snapshots ignore); the values shared by
    every World are checked after every row all the same."""

    def __init__(self) -> None:
        self._world: World | None = None
        self._built: tuple[Any, ...] | None = None

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):  # copy, pickle, ... probe dunders: no World for those
            raise AttributeError(name)
        if self._world is None:
            self._world = World()
            self._built = self._world.structure()
        return getattr(self._world, name)


def check(row: Row) -> None:
    """Run one row: the right error, the right message, nothing changed."""
    fresh = fresh_snapshot()
    lazy = _LazyWorld()
    with pytest.raises(Exception) as info:  # the type is checked below
        row.call(cast(World, lazy))
    world, built = lazy._world, lazy._built
    if built is not None:
        assert built == fresh[: len(built)], (
            f"{row.id}: the row's World was built differently from the reference World"
        )
    err = info.value
    assert isinstance(err, row.error), (
        f"{row.id}: expected {row.error.__name__}, got {type(err).__name__}: {err}"
    )
    assert isinstance(err, gsv.GSVError)
    assert isinstance(err, row.builtin), f"{row.id}: {type(err).__name__} is not a {row.builtin}"
    assert row.match.lower() in str(err).lower(), f"{row.id}: message {str(err)!r}"
    if world is not None:
        try:
            after = world.snapshot()
        except gsv.GSVError as e:  # e.g. an edge gone: a query of the snapshot has no path
            raise AssertionError(
                f"{row.id}: the rejected call changed something: the snapshot raises {e!r}"
            ) from e
        assert after == fresh, f"{row.id}: the rejected call changed something"
    assert _values().fingerprint() == _VALUES_PRINT, (
        f"{row.id}: the rejected call changed a relationship value shared by every World"
    )


def rows_params(rows: list[Row]) -> Any:
    ids = [r.id for r in rows]
    assert len(set(ids)) == len(ids), "duplicate row ids"
    return pytest.mark.parametrize("row", rows, ids=ids)
