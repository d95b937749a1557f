"""The public contract of CONVENTIONS.md, exercised as written there."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

import gsv


def test_values_contract():
    x, y, z = 1.0, 2.0, 3.0
    T = gsv.Transform.from_components(translation=[x, y, z], rotation=Rotation.from_euler(
        "z", 90, degrees=True), covariance=None)
    T2 = gsv.Transform.from_components(translation=np.zeros((5, 3)),
                                       rotation=[0, 0, 0, 1], covariance=np.eye(6) * 1e-4)
    assert T2.shape == (5,) and T2.covariance.shape == (5, 6, 6)
    M = gsv.Transform.from_matrix(T.as_matrix(), covariance=None)
    assert M.allclose(T)
    assert gsv.Transform.from_matrix(np.tile(np.eye(4), (4, 1, 1))).shape == (4,)
    assert gsv.Transform.identity().allclose(gsv.Transform.from_matrix(np.eye(4)))
    assert T.translation.shape == (3,)
    assert isinstance(T.rotation, Rotation)
    assert T.as_matrix().shape == (4, 4)
    assert T.covariance.shape == (6, 6) and not T.covariance.any()
    p_B = np.array([1.0, 0.0, 0.0])
    assert np.allclose(T.apply(p_B), [1.0, 3.0, 3.0])  # rotate x into y, then translate
    T_A_B, T_B_C = T, gsv.Transform.from_components([1, 0, 0])
    assert np.allclose((T_A_B @ T_B_C).translation, [1.0, 3.0, 3.0])
    assert (T.inv() @ T).allclose(gsv.Transform.identity(), atol=1e-12)
    V = gsv.Offset(5.0, variance=0.0)
    assert float(V.value) == 5.0 and float(V.variance) == 0.0
    V1, V2 = gsv.Offset(1.0, 0.1), gsv.Offset(2.0, 0.2)
    assert float((V1 @ V2).value) == 3.0 and float(V1.inv().value) == -1.0


def test_direction_convention_rover_arm_formula():
    rng = np.random.default_rng(0)
    vals = {k: gsv.Transform.from_components(rng.normal(size=3), Rotation.random(rng=rng))
            for k in ("AB", "BC", "CD", "AE")}
    g = gsv.BasisGSV("arm", gsv.Transform)
    for k, v in vals.items():
        g.add_edge(k[0], k[1], v)
    T_D_E = vals["CD"].inv() @ vals["BC"].inv() @ vals["AB"].inv() @ vals["AE"]
    assert g.relationship("D", "E").allclose(T_D_E, atol=1e-12)


def test_graph_contract():
    g = gsv.BasisGSV("arm", gsv.Transform)
    e = g.add_edge("A", "B", gsv.Transform.from_components([1, 0, 0], covariance=np.eye(6) * 1e-4))
    assert (e.frm, e.to) == ("A", "B")
    e2 = g.add_edge("B", "C", gsv.Transform.from_components([0, 1, 0], covariance=np.eye(6) * 1e-4))
    g.add_edge("C", "D", gsv.Transform.identity())
    g.add_edge("D", "E", gsv.Transform.identity())
    g.set_dependency(e, e2, np.eye(6) * 5e-5)
    assert g.nodes == ("A", "B", "C", "D", "E")
    assert len(g.edges) == 4
    r = g.relationship("D", "E", t=None, accept=None, utility=None)
    assert isinstance(r, gsv.Transform)
    ds = g.derivations("A", "E", t=None, n=1, accept=None, utility=None)
    assert isinstance(ds, list) and ds[0].path == ("A", "B", "C", "D", "E")
    assert isinstance(ds[0].value, gsv.Transform)
    assert ds[0].evaluate(None).allclose(ds[0].value)
    g.remove_edge(e)
    g.remove_node("B")
    assert "B" not in g.nodes
    g2 = gsv.BasisGSV("nav", gsv.Transform)
    g2.add_edge("E", "F", gsv.Transform.identity())
    c = gsv.CompositeGSV("frames", [g, g2])
    c2 = gsv.CompositeGSV("all", [c])
    assert c2.derivations("C", "F")[0].path == ("C", "D", "E", "F")


def test_state_variable_contract():
    sv = gsv.StateVariable("arm.shoulder", gsv.Transform)
    r0, r1 = Rotation.from_euler("z", 0, degrees=True), Rotation.from_euler("z", 90, degrees=True)
    sv.update(0.0, gsv.Transform.from_components([0, 0, 0], r0, np.eye(6) * 1e-4))
    sv.update(2.0, gsv.Transform.from_components([2, 0, 0], r1, np.eye(6) * 3e-4))
    v = sv.at(0.5)
    assert np.allclose(v.translation, [0.5, 0, 0])
    slerp = Slerp([0.0, 2.0], Rotation.concatenate([r0, r1]))
    assert np.allclose(v.rotation.as_matrix(), slerp([0.5]).as_matrix()[0], atol=1e-12)
    assert np.allclose(v.covariance, np.eye(6) * 1.5e-4)
    times = np.linspace(0, 2, 7)
    batch = sv.at(times)
    assert batch.shape == (7,)
    for i, t in enumerate(times):
        assert sv.at(t).allclose(batch[i], atol=0)  # batch equals scalar queries exactly
    g = gsv.BasisGSV("arm", gsv.Transform)
    g.add_edge("A", "B", sv)
    g.add_edge("B", "C", gsv.Transform.from_components([0, 1, 0]))
    assert g.relationship("A", "C", t=times).shape == (7,)
    assert np.allclose(g.relationship("A", "C", t=2.0).translation, [1.0, 0.0, 0.0], atol=1e-12)
    with pytest.raises(gsv.TimelineRangeError):
        g.relationship("A", "C", t=3.0)
    with pytest.raises(gsv.TimeRequiredError):
        g.relationship("A", "C")


def test_state_variable_many_samples():
    sv = gsv.StateVariable("clock", gsv.Offset)
    n = 100_000
    # one sample per call (the writer's path, through several growths of the buffer), then the
    # rest in one bulk call: a Python loop of 100 000 calls is not what this checks
    k = 2_000
    for i in range(k):
        sv.update(float(i), gsv.Offset(2.0 * i))
    assert len(sv) == k
    rest = np.arange(k, n, dtype=float)
    sv.update_many(rest, gsv.Offset(2.0 * rest))
    assert len(sv) == n
    q = np.random.default_rng(0).uniform(0, n - 1, 1000)
    assert np.allclose(sv.at(q).value, 2.0 * q)


def test_one_public_home():
    """Every exported class and function reports ``gsv`` as its module; the submodules named in
    the docs are attributes of ``gsv`` after a plain ``import gsv``."""
    import importlib
    import sys

    assert repr(gsv.BasisGSV) == "<class 'gsv.BasisGSV'>"
    for name in gsv.__all__:
        obj = getattr(gsv, name)
        if callable(obj) and not isinstance(obj, type(gsv)):
            assert obj.__module__ == "gsv", name
    # A plain ``import gsv`` as in a new interpreter, but in this one (a new Python costs a
    # second): forget every gsv module, import the package afresh, then put the originals back.
    # Only what gsv/__init__.py itself imports can make the attributes appear.
    # (the compiled gsv._core stays: an extension module is initialized once per interpreter)
    def ours(name):
        return name == "gsv" or (name.startswith("gsv.") and name != "gsv._core")

    saved = {k: v for k, v in sys.modules.items() if ours(k)}
    try:
        for k in saved:
            del sys.modules[k]
        fresh = importlib.import_module("gsv")
        assert fresh is not gsv and "gsv.covariance" in sys.modules  # really imported anew
        assert callable(fresh.covariance.to_gtsam) and callable(fresh.time.from_iso)
    finally:
        for k in [k for k in sys.modules if ours(k)]:
            del sys.modules[k]
        sys.modules.update(saved)
    assert sys.modules["gsv"] is gsv


def _chi2_sf_reference(x: float, dof: int) -> float:
    """The chi² survival function in closed form: Q(x; 1) = erfc(sqrt(x / 2)), Q(x; 2) =
    exp(-x / 2), Q(x; k + 2) = Q(x; k) + (x / 2)^(k / 2) exp(-x / 2) / Γ(k / 2 + 1)."""
    if math.isnan(x):
        return math.nan
    if x <= 0.0:
        return 1.0  # below the support
    if math.isinf(x):
        return 0.0
    k = 2 - dof % 2
    q = math.exp(-x / 2) if k == 2 else math.erfc(math.sqrt(x / 2))
    while k < dof:
        q += math.exp((k / 2) * math.log(x / 2) - x / 2 - math.lgamma(k / 2 + 1))
        k += 2
    return q


@pytest.mark.parametrize("shape", [(), (1,), (3, 2)])
def test_p_values_are_the_chi2_survival_function(shape):
    """gsv's chi² p-values (fusion, loop residuals) against the closed form, also below the
    support (rounding can make a Mahalanobis distance -1e-17) and for nan and inf."""
    from gsv.analysis._consistency import chi2_sf

    rng = np.random.default_rng(4)
    specials = np.array([-1.0, -1e-17, -0.0, 0.0, np.nan, np.inf, 1e-300, 0.3, 700.0])
    for dof in range(1, 13):
        for x in (rng.exponential(2.0 * dof, shape), specials):
            got = chi2_sf(x, dof)
            want = np.vectorize(_chi2_sf_reference)(x, dof)
            assert np.shape(got) == np.shape(x) and np.asarray(got).dtype == np.float64
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)
    # and through the public API: a fusion's and a loop's p-values
    g = gsv.BasisGSV("loop", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0, 0.1))
    g.add_edge("b", "c", gsv.Offset(1.0, 0.2))
    g.add_edge("a", "c", gsv.Offset(2.5, 0.3))
    fusion = g.fuse("a", "c")
    assert fusion.dof == 1 and 0.0 < float(fusion.p_value) < 1.0
    assert float(fusion.p_value) == pytest.approx(
        _chi2_sf_reference(float(fusion.chi2), 1), rel=1e-12)
    (residual,) = g.consistency_report().cycles
    assert residual.dof == 1 and 0.0 < float(residual.p_value) < 1.0
    assert float(residual.p_value) == pytest.approx(
        _chi2_sf_reference(float(residual.mahalanobis2), 1), rel=1e-12)


def test_a_gsv_is_generic_in_its_relationship_type():
    """BasisGSV("arm", gsv.Transform) is a BasisGSV[Transform] for type checkers: its
    relationship() is declared to give the GSV's type (it gave Relationship, so the README's
    examples failed mypy --strict: "Relationship" has no attribute "apply")."""
    import typing

    from gsv.derive._queries import R

    hints = typing.get_type_hints(gsv.BasisGSV.relationship)
    assert hints["return"] is R and R.__bound__ is gsv.Relationship
    assert typing.get_type_hints(gsv.BasisGSV.__init__)["relation_type"] == type[
        typing.get_args(gsv.BasisGSV.__orig_bases__[1])[0]]
    g = gsv.BasisGSV[gsv.Transform]("arm", gsv.Transform)  # subscripting works at run time
    assert type(g) is gsv.BasisGSV and repr(gsv.BasisGSV) == "<class 'gsv.BasisGSV'>"
