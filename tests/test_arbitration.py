"""Path arbitration as in the paper's section 5: pass/fail, utility, n best, and both."""

from __future__ import annotations

import numpy as np
import pytest

import gsv


@pytest.fixture
def triangle():
    """Three derivations of V_A_C: direct (var 0.5), via B (var 0.1 + 0.1), via D (var 0.05·2)."""
    g = gsv.BasisGSV("v", gsv.Offset)
    direct = g.add_edge("A", "C", gsv.Offset(3.0, 0.5), name="direct")
    g.add_edge("A", "B", gsv.Offset(1.0, 0.1))
    g.add_edge("B", "C", gsv.Offset(2.1, 0.1))
    g.add_edge("A", "D", gsv.Offset(1.5, 0.05))
    g.add_edge("D", "C", gsv.Offset(1.4, 0.05))
    return g, direct


def test_default_utility_prefers_most_certain(triangle):
    g, _ = triangle
    ds = g.derivations("A", "C", n=3)
    assert [d.path for d in ds] == [("A", "D", "C"), ("A", "B", "C"), ("A", "C")]
    assert [d.utility for d in ds] == pytest.approx([-0.1, -0.2, -0.5])
    assert float(g.relationship("A", "C").value) == pytest.approx(2.9)
    assert ds.tried == 3 and ds.rejected == 0 and ds.exhaustive


def test_n_best(triangle):
    g, _ = triangle
    assert len(g.derivations("A", "C", n=2)) == 2
    assert len(g.derivations("A", "C", n=10)) == 3


def test_pass_fail_criterion(triangle):
    g, direct = triangle
    not_via_d = g.derivations("A", "C", n=3, accept=lambda d: "D" not in d.path)
    assert [d.path for d in not_via_d] == [("A", "B", "C"), ("A", "C")]
    assert not_via_d.rejected == 1
    only_direct = g.relationship("A", "C", accept=lambda d: direct in d.edges)
    assert float(only_direct.value) == 3.0


def test_utility_function(triangle):
    g, _ = triangle
    largest = g.derivations("A", "C", n=3, utility=lambda d: float(d.value.value))
    assert [float(d.value.value) for d in largest] == pytest.approx([3.1, 3.0, 2.9])
    fewest_hops = g.derivation("A", "C", utility=lambda d: -len(d))
    assert fewest_hops.path == ("A", "C")


def test_utility_and_criterion_together(triangle):
    g, _ = triangle
    ds = g.derivations(
        "A", "C", n=1, accept=lambda d: len(d) > 1, utility=lambda d: float(d.value.value)
    )
    assert [d.path for d in ds] == [("A", "B", "C")]


def test_ties_broken_by_fewer_hops():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0))
    g.add_edge("B", "C", gsv.Offset(1.0))
    g.add_edge("A", "C", gsv.Offset(2.0))
    ds = g.derivations("A", "C", n=2)  # both exact: utility 0 for both
    assert [len(d) for d in ds] == [1, 2]
    ds = g.derivations("A", "C", n=2, utility=lambda d: 1.0)
    assert [len(d) for d in ds] == [1, 2]


def test_accept_rejecting_every_derivation_says_how_many(triangle):
    g, _ = triangle
    with pytest.raises(gsv.NoAcceptableDerivationError, match="rejected all 3 derivations") as e:
        g.relationship("A", "C", accept=lambda d: False)
    assert isinstance(e.value, gsv.NoPathError)
    assert "from 'A' to 'C'" in str(e.value)


def test_utility_must_return_one_number(triangle):
    g, _ = triangle
    with pytest.raises(ValueError, match="one number"):
        g.relationship("A", "C", utility=lambda d: np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="NaN"):
        g.relationship("A", "C", utility=lambda d: float("nan"))


def test_arbitration_at_a_time_skips_paths_without_data():
    """A sensor that only covers part of the time line is a candidate only where it has data."""
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 1.0))
    sv = gsv.StateVariable("close-range sensor", gsv.Offset)
    sv.update(50.0, gsv.Offset(1.02, 0.001))
    sv.update(60.0, gsv.Offset(1.01, 0.001))
    g.add_edge("A", "B", sv)
    assert float(g.relationship("A", "B", t=55.0).variance) == pytest.approx(0.001)
    far = g.derivations("A", "B", t=10.0, n=2)
    assert len(far) == 1 and far.unavailable == 1
    assert float(far[0].value.variance) == 1.0
