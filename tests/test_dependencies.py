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
