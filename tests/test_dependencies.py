"""Dependencies set in either edge order mean the same thing, constant or time-varying."""

from __future__ import annotations

import numpy as np
import pytest

import gsv


def _two_edges(kind: str) -> tuple[gsv.BasisGSV, gsv.Edge, gsv.Edge]:
    g = gsv.BasisGSV("deps", gsv.Transform)
    sv_a = gsv.StateVariable("a", gsv.Transform)
    sv_b = gsv.StateVariable("b", gsv.Transform)
    times = [0.0, 10.0]
    for k, sv in enumerate((sv_a, sv_b)):
        sv.update_many(times, gsv.Transform.from_components(
            translation=[[1.0 + k, 0.0, 0.0], [1.0 + k, 0.5, 0.0]],
            rotation=[[0.0, 0.0, np.sin(0.1), np.cos(0.1)]] * 2,
            covariance=np.broadcast_to(np.eye(6) * (0.04 + 0.01 * k), (2, 6, 6)),
        ))
    if kind == "constant":
        a = g.add_edge("A", "B", gsv.Transform.from_components(
            translation=[1.0, 0.0, 0.0], covariance=np.eye(6) * 0.04))
        b = g.add_edge("B", "C", gsv.Transform.from_components(
            translation=[0.0, 2.0, 0.0], rotation=[0.0, 0.0, np.sin(0.2), np.cos(0.2)],
            covariance=np.eye(6) * 0.05))
    else:
        a = g.add_edge("A", "B", sv_a)
        b = g.add_edge("B", "C", sv_b)
    return g, a, b


def _cross() -> np.ndarray:
    rng = np.random.default_rng(7)
    return 0.01 * rng.uniform(-1.0, 1.0, (6, 6))  # not symmetric: its transpose differs


@pytest.mark.parametrize("kind", ["constant", "sampled"])
@pytest.mark.parametrize("varying", [False, True])
def test_dependency_order_does_not_matter(kind: str, varying: bool) -> None:
    c = _cross()
    t = None if kind == "constant" and not varying else 4.0

    def dep(m: np.ndarray) -> object:
        return gsv.MatrixTimeline([0.0, 10.0], [m, m]) if varying else m

    g1, a1, b1 = _two_edges(kind)
    g1.set_dependency(a1, b1, dep(c))  # E[xi_a xi_b^T] = C
    g2, a2, b2 = _two_edges(kind)
    g2.set_dependency(b2, a2, dep(c.T))  # the same statement, edges the other way round
    np.testing.assert_allclose(g2.dependency(a2, b2, 4.0), c, rtol=0, atol=1e-15)
    np.testing.assert_allclose(g2.dependency(b2, a2, 4.0), c.T, rtol=0, atol=1e-15)
    r1 = g1.relationship("A", "C", t=t)
    r2 = g2.relationship("A", "C", t=t)
    np.testing.assert_allclose(r2.covariance, r1.covariance, rtol=1e-12, atol=1e-15)
    # and the dependency counts: without it the covariance differs
    g3, _, _ = _two_edges(kind)
    assert not np.allclose(g3.relationship("A", "C", t=t).covariance, r1.covariance)


def test_a_composite_sets_several_dependencies_and_removes_one():
    """CompositeGSV has set_dependencies and remove_dependency, as BasisGSV does (the docs
    promised both; a dependency set on a composite could not be removed)."""
    b1, b2 = gsv.BasisGSV("b1", gsv.Offset), gsv.BasisGSV("b2", gsv.Offset)
    x = b1.add_edge("A", "B", gsv.Offset(1.0, 0.1))
    y = b2.add_edge("B", "C", gsv.Offset(2.0, 0.1))
    z = b2.add_edge("C", "D", gsv.Offset(3.0, 0.1))
    cc = gsv.CompositeGSV("cc", [b1, b2])
    plain = float(cc.relationship("A", "D").variance)
    cc.set_dependencies({(x, y): 0.05, (y, z): 0.02})
    assert float(cc.relationship("A", "D").variance) == pytest.approx(plain + 2 * 0.07)
    with pytest.raises(gsv.CovarianceError):
        cc.set_dependencies({(x, y): 0.05, (x, z): 0.5})  # not PSD: nothing changes
    assert float(cc.relationship("A", "D").variance) == pytest.approx(plain + 2 * 0.07)
    cc.remove_dependency(y, x)
    assert float(cc.relationship("A", "D").variance) == pytest.approx(plain + 2 * 0.02)
    with pytest.raises(gsv.UnknownEdgeError, match="no dependency between"):
        cc.remove_dependency(x, y)


def test_a_time_varying_dependency_of_a_one_dof_type_takes_one_number_per_time():
    """MatrixTimeline(times, (n,)) for Offset: the 1x1 blocks (it wanted (n, 1, 1))."""
    g = gsv.BasisGSV("volts", gsv.Offset)
    a_sv = gsv.StateVariable("a", gsv.Offset)
    a_sv.update_many([0.0, 1.0], gsv.Offset([1.0, 1.0], [1.0, 1.0]))
    a = g.add_edge("x", "y", a_sv)
    b = g.add_edge("y", "z", gsv.Offset(2.0, 1.0))
    g.set_dependency(a, b, gsv.MatrixTimeline([0.0, 1.0], [0.5, 0.2]))
    assert float(g.relationship("x", "z", 0.5).variance) == pytest.approx(2.0 + 2 * 0.35)
    with pytest.raises(gsv.ShapeError, match=r"\(3, d, d\) \(or \(3,\) for a type with one"):
        gsv.MatrixTimeline([0.0, 1.0, 2.0], [0.5, 0.2])


def test_a_time_varying_dependency_is_checked_when_set_at_its_sample_times():
    """A MatrixTimeline that makes the pair's joint covariance indefinite at its samples is
    refused by set_dependency, which changes nothing (it was accepted, and the next query
    raised with advice about groups of dependencies); one that fits is kept."""
    g = gsv.BasisGSV("g", gsv.Transform)
    pose = gsv.Transform.from_components([1.0, 0.0, 0.0], covariance=np.eye(6) * 1e-4)
    a = g.add_edge("A", "B", pose)
    b = g.add_edge("B", "C", pose)
    bad = gsv.MatrixTimeline([0.0, 1.0], [np.eye(6), np.eye(6)])
    with pytest.raises(gsv.CovarianceError, match=r"time-varying dependency \(at its sample "
                       r"times \[0\.0, 1\.0\]\) is not positive semi-definite"):
        g.set_dependency(a, b, bad)
    assert g._dependency_table() == {}
    sv = gsv.StateVariable("s", gsv.Transform)
    sv.update_many([0.0, 1.0], gsv.Transform.from_components(
        [[1.0, 0.0, 0.0]] * 2, covariance=np.stack([np.eye(6) * 1e-4] * 2)))
    c = g.add_edge("C", "D", sv)
    with pytest.raises(gsv.CovarianceError, match="time-varying dependency"):
        g.set_dependency(b, c, bad)
    g.set_dependency(b, c, gsv.MatrixTimeline([0.0, 1.0], [np.eye(6) * 5e-5, np.eye(6) * 1e-5]))
    assert g.relationship("B", "D", 0.5).covariance[0, 0] == pytest.approx(2e-4 + 2 * 3e-5)


def _offset_chain(m: int, variance: float = 1.0) -> tuple[gsv.BasisGSV, list[gsv.Edge]]:
    g = gsv.BasisGSV("chain", gsv.Offset)
    return g, [g.add_edge(f"n{i}", f"n{i + 1}", gsv.Offset(1.0, variance)) for i in range(m)]


def test_set_dependencies_refuses_a_group_whose_pairs_each_pass_and_changes_nothing():
    """Three correlations each fine as a pair (|0.9| < 1) make an indefinite group: refused as a
    whole, naming the group's edges, and neither the table nor the version moves."""
    g, (a, b, c) = _offset_chain(3)
    before = (dict(g._dependency_table()), g._version_key())
    with pytest.raises(gsv.CovarianceError,
                       match=r"the dependency between n0→n1 .* and n1→n2 .* makes the joint "
                             r"covariance of the 3 correlated edges indefinite \(smallest "
                             r"eigenvalue -0\.8\); edges: n0→n1.*, n1→n2.*, n2→n3"):
        g.set_dependencies({(a, b): 0.9, (b, c): 0.9, (a, c): -0.9})
    assert (dict(g._dependency_table()), g._version_key()) == before
    # the same group, one pair at a time, is checked pairwise only (as documented)
    g.set_dependency(a, b, 0.9)
    g.set_dependency(b, c, 0.9)
    g.set_dependency(a, c, -0.9)
    assert len(g._dependency_table()) == 3


def test_set_dependencies_checks_each_group_once(monkeypatch: pytest.MonkeyPatch):
    """A chain of 40 correlated edges set at once is one group: one joint check of it (not one
    per new dependency), and a second, separate group gets its own. A chain that is indefinite
    only as a whole (1 + 1.2 cos(k pi / 7) < 0 for six edges) is still refused."""
    import gsv.graph._dependencies as deps

    sizes: list[int] = []
    real = deps.check_spd

    def counting(c: np.ndarray, name: str) -> None:
        sizes.append(c.shape[-1])
        real(c, name)

    monkeypatch.setattr(deps, "check_spd", counting)
    g, es = _offset_chain(50)
    g.set_dependencies({(es[i], es[i + 1]): 0.45 for i in range(39)}
                       | {(es[i], es[i + 1]): 0.3 for i in range(41, 49)})
    assert sorted(s for s in sizes if s > 2) == [9, 40]  # pairs are 2x2; two groups
    assert len(g._dependency_table()) == 47
    h, fs = _offset_chain(6)
    with pytest.raises(gsv.CovarianceError, match="of the 6 correlated edges indefinite"):
        h.set_dependencies({(fs[i], fs[i + 1]): 0.6 for i in range(5)})
    assert not h._dependency_table()


def test_removing_an_edge_drops_exactly_its_dependencies():
    g, (a, b, c, d, e) = _offset_chain(5)
    g.set_dependencies({(a, b): 0.1, (c, b): 0.2, (c, d): 0.3, (a, d): 0.05, (d, e): 0.1})
    held = g._dependency_table()
    g.remove_edge(b)
    assert g.dependency(a, b) is None and g.dependency(b, c) is None
    assert g.dependency(d, c) == pytest.approx(np.array([[0.3]]))
    assert g.dependency(a, d) == pytest.approx(np.array([[0.05]]))
    assert len(g._dependency_table()) == 3
    assert len(held) == 5 and tuple(sorted((b.id, c.id))) in held  # the old table is intact
    g.remove_edge(e)
    assert sorted(g._dependency_table()) == sorted(
        [tuple(sorted((c.id, d.id))), tuple(sorted((a.id, d.id)))])
    # the index followed: a group through the remaining edges is still found and checked
    f = g.add_edge("n4", "n9", gsv.Offset(1.0, 1.0))
    with pytest.raises(gsv.CovarianceError, match="of the 3 correlated edges indefinite"):
        g.set_dependencies({(a, c): 0.9, (c, d): 0.9, (a, d): -0.9})
    g.set_dependencies({(d, f): 0.1})
    g.remove_dependency(a, d)
    assert sorted(g._dependency_table()) == sorted(
        [tuple(sorted((c.id, d.id))), tuple(sorted((d.id, f.id)))])


def test_the_indexed_table_matches_a_dict_through_many_changes():
    """The published table (shards copied on write, regrown as it grows and shrinks) reads as
    the plain dict of the same changes, and each published table stays as it was."""
    from gsv.graph._dependencies import EMPTY_TABLE

    rng = np.random.default_rng(3)
    table, ref = EMPTY_TABLE, {}
    history = []
    for step in range(400):
        if rng.random() < 0.6 or not ref:
            put = {}
            for _ in range(int(rng.integers(1, 40))):
                a, b = sorted(rng.choice(300, 2, replace=False).tolist())
                put[(a, b)] = step
            table = table.changed(put)
            ref.update(put)
        else:
            keys = list(ref)
            gone = [keys[int(i)] for i in rng.integers(0, len(keys), int(rng.integers(1, 60)))]
            table = table.changed(drop=gone)
            for k in gone:
                ref.pop(k, None)
        history.append((table, dict(ref)))
        assert len(table) == len(ref) and bool(table) == bool(ref)
    for t, r in history[::37]:
        assert dict(t) == r
        for (a, b), v in r.items():
            assert t.get((a, b)) == v and t.get((b, a)) is None
        for i in range(300):
            expect = {b if a == i else a for a, b in r if i in (a, b)}
            assert t.partners(i) == expect
