"""Basis and composite GSVs: topology, types, linking, nesting, dependencies, derivations."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ALL_TYPES, MAKERS, random_spd, random_transform
from hypothesis import given
from hypothesis import strategies as st

import gsv
from gsv.derive import evaluate_hops
from gsv.relations._base import _numeric_jacobian


def T(x=0.0, y=0.0, z=0.0, cov=None):
    return gsv.Transform.from_components([x, y, z], covariance=cov)


def test_add_edges_creates_nodes_and_parallel_edges():
    g = gsv.BasisGSV("g", gsv.Transform)
    e1 = g.add_edge("A", "B", T(1))
    e2 = g.add_edge("A", "B", T(1.1))
    assert (e1.frm, e1.to) == ("A", "B")
    assert g.nodes == ("A", "B")
    assert g.edges == (e1, e2)
    assert e1 is not e2
    ds = g.derivations("A", "B", n=5)
    assert len(ds) == 2
    assert {d.hops[0].edge for d in ds} == {e1, e2}


def test_derived_relationship_walks_edges_backwards():
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("A", "B", T(1))
    g.add_edge("C", "B", T(0, 2))
    d = g.derivation("A", "C")
    assert d.path == ("A", "B", "C")
    assert [h.forward for h in d.hops] == [True, False]
    assert np.allclose(d.value.translation, [1, -2, 0])
    assert np.allclose(g.relationship("C", "A").translation, [-1, 2, 0])


def test_identity_between_a_node_and_itself():
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(3.0, 1.0))
    r = g.relationship("A", "A")
    assert float(r.value) == 0.0 and float(r.variance) == 0.0
    assert g.derivation("B", "B").path == ("B",)


def test_relationship_and_inverse_cancel():
    rng = np.random.default_rng(5)
    g = gsv.BasisGSV("g", gsv.Transform)
    for i in range(5):
        g.add_edge(f"n{i}", f"n{i + 1}", random_transform(rng, ()))
    ab = g.relationship("n0", "n5")
    ba = g.relationship("n5", "n0")
    assert (ab @ ba).with_covariance(None).allclose(gsv.Transform.identity(), atol=1e-10)
    # the derived inverse has exactly the inverse's covariance
    assert np.allclose(ba.covariance, ab.inv().covariance, atol=1e-12)


def test_dynamic_topology():
    g = gsv.BasisGSV("g", gsv.Offset)
    e1 = g.add_edge("A", "B", gsv.Offset(1.0))
    g.add_edge("B", "C", gsv.Offset(2.0))
    assert float(g.relationship("A", "C").value) == 3.0
    e3 = g.add_edge("A", "C", gsv.Offset(2.9, 0.0))
    assert len(g.derivations("A", "C", n=3)) == 2
    g.remove_edge(e3)
    assert len(g.derivations("A", "C", n=3)) == 1
    g.remove_node("B")
    assert g.nodes == ("A", "C")
    assert e1.gsv is None and g.edges == ()
    with pytest.raises(gsv.NoPathError):
        g.relationship("A", "C")
    g.add_node("D")
    assert "D" in g.nodes
    g.add_edge("C", "D", gsv.Offset(5.0))
    g.add_edge("A", "D", gsv.Offset(1.0))
    assert float(g.relationship("A", "C").value) == -4.0


def test_same_node_in_gsvs_of_different_types():
    frames = gsv.BasisGSV("frames", gsv.Transform)
    volts = gsv.BasisGSV("volts", gsv.Offset)
    net = gsv.BasisGSV("net", gsv.Link)
    frames.add_edge("body", "gyro", T(0.1))
    volts.add_edge("ground", "gyro", gsv.Offset(5.0))
    net.add_edge("bus", "gyro", gsv.Link(1e6, symmetric=True))
    assert "gyro" in frames and "gyro" in volts and "gyro" in net
    assert float(net.relationship("gyro", "bus").rate) == 1e6


def test_link_gsv_bottleneck_and_one_way():
    net = gsv.BasisGSV("net", gsv.Link)
    net.add_edge("lander", "orbiter", gsv.Link(2e6, symmetric=True))
    net.add_edge("orbiter", "DSN", gsv.Link(1e5))  # one way: orbiter can send to Earth only
    down = net.relationship("lander", "DSN")
    assert float(down.rate) == 1e5 and bool(down.connected)
    up = net.relationship("DSN", "lander")
    assert not up.is_known and not bool(up.connected)


def test_composite_links_constituents_and_sees_changes():
    a = gsv.BasisGSV("a", gsv.Offset)
    b = gsv.BasisGSV("b", gsv.Offset)
    a.add_edge("X", "Y", gsv.Offset(1.0))
    b.add_edge("Y", "Z", gsv.Offset(2.0))
    c = gsv.CompositeGSV("c", [a, b])
    assert set(c.nodes) == {"X", "Y", "Z"}
    d = c.derivation("X", "Z")
    assert d.gsvs == ("a", "b")
    assert float(d.value.value) == 3.0
    e = b.add_edge("Z", "W", gsv.Offset(4.0))  # a change in a constituent is visible at once
    assert float(c.relationship("X", "W").value) == 7.0
    b.remove_edge(e)
    with pytest.raises(gsv.UnknownNodeError):
        c.relationship("X", "Q")
    assert "W" in c.nodes  # the node stays in b
    with pytest.raises(gsv.NoPathError):
        c.relationship("X", "W")


def test_nested_composites_to_depth():
    leaves = []
    for i in range(6):
        g = gsv.BasisGSV(f"g{i}", gsv.Offset)
        g.add_edge(f"n{i}", f"n{i + 1}", gsv.Offset(float(i)))
        leaves.append(g)
    inner = gsv.CompositeGSV("inner", leaves[:2])
    mid = gsv.CompositeGSV("mid", [inner, leaves[2]])
    outer = gsv.CompositeGSV("outer", [mid, gsv.CompositeGSV("other", leaves[3:])])
    assert float(outer.relationship("n0", "n6").value) == sum(range(6))
    assert outer.derivation("n0", "n6").gsvs == tuple(f"g{i}" for i in range(6))
    leaves[0].add_edge("n0", "n6", gsv.Offset(15.0, 1.0))
    assert len(outer.derivations("n0", "n6", n=4)) == 2


def test_composite_shares_constituents_without_duplicating_edges():
    a = gsv.BasisGSV("a", gsv.Offset)
    a.add_edge("X", "Y", gsv.Offset(1.0))
    c1 = gsv.CompositeGSV("c1", [a])
    c2 = gsv.CompositeGSV("c2", [a, c1])
    assert len(c2.edges) == 1
    assert len(c2.derivations("X", "Y", n=5)) == 1


def test_composite_add_and_remove_constituent():
    a = gsv.BasisGSV("a", gsv.Offset)
    b = gsv.BasisGSV("b", gsv.Offset)
    a.add_edge("X", "Y", gsv.Offset(1.0))
    b.add_edge("Y", "Z", gsv.Offset(1.0))
    c = gsv.CompositeGSV("c", [a])
    with pytest.raises(gsv.UnknownNodeError):
        c.relationship("X", "Z")
    c.add_constituent(b)
    assert float(c.relationship("X", "Z").value) == 2.0
    c.remove_constituent(b)
    assert "Z" not in c.nodes
    outer = gsv.CompositeGSV("outer", [c])
    with pytest.raises(gsv.TopologyError, match="cannot contain itself"):
        c.add_constituent(outer)
    assert c.constituents == (a,)


@st.composite
def chains(draw):
    n = draw(st.integers(1, 5))
    forward = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    seed = draw(st.integers(0, 2**32 - 1))
    return n, forward, seed


@given(chains())
def test_derived_covariance_against_numeric_jacobian_with_dependencies(case):
    """Σ = J Σ_joint Jᵀ over a path with inverted hops and cross-covariances, J by finite
    differences of the whole composition with respect to each stored edge."""
    n, forward, seed = case
    rng = np.random.default_rng(seed)
    joint = random_spd(rng, (), 6 * n, 0.03)
    g = gsv.BasisGSV("g", gsv.Transform)
    means, edges = [], []
    for i in range(n):
        m = random_transform(rng, (), cov=False)
        means.append(m)
        c = joint[6 * i : 6 * i + 6, 6 * i : 6 * i + 6]
        a, b = f"n{i}", f"n{i + 1}"
        edges.append(g.add_edge(a, b, m.with_covariance(c)) if forward[i] else
                     g.add_edge(b, a, m.with_covariance(c)))
    for i in range(n):
        for j in range(i + 1, n):
            g.set_dependency(edges[i], edges[j], joint[6 * i : 6 * i + 6, 6 * j : 6 * j + 6])
    d = g.derivation("n0", f"n{n}")

    def compose(params_list):
        out = np.eye(4)
        for i, p in enumerate(params_list):
            out = out @ (p if forward[i] else gsv.Transform.core.inverse_params(p))
        return out

    jac = []
    for i in range(n):
        def f(x, i=i):
            ps = [np.broadcast_to(m.params, x.shape) for m in means]
            ps[i] = x
            out = np.eye(4)
            for k, p in enumerate(ps):
                out = out @ (p if forward[k] else gsv.Transform.core.inverse_params(p))
            return out
        jac.append(_numeric_jacobian(gsv.Transform, f, means[i].params))
    J = np.concatenate(jac, axis=1)
    assert np.allclose(d.value.params, compose([m.params for m in means]), atol=1e-12)
    assert np.allclose(d.value.covariance, J @ joint @ J.T, atol=1e-7)
    # The convention's closed form: forward J_i = Ad(P_{i-1}), backward J_i = -Ad(P_i)
    prefix = np.eye(4)
    for i in range(n):
        f_i = means[i].params if forward[i] else gsv.Transform.core.inverse_params(means[i].params)
        before = prefix
        prefix = prefix @ f_i
        ad = gsv.Transform.core.new(before if forward[i] else prefix, None).adjoint()
        assert np.allclose(jac[i], ad if forward[i] else -ad, atol=1e-6)


def test_scalar_dependency_subtraction_example():
    """Paper section 5: A • B = A - B has variance σA² + σB² - 2 cov(A, B)."""
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("ref", "A", gsv.Offset(5.0, 0.04))
    b = g.add_edge("ref", "B", gsv.Offset(3.0, 0.09))
    g.set_dependency(a, b, 0.02)
    r = g.relationship("B", "A")  # V_B_A = value(A) - value(B) = A - B
    assert float(r.value) == pytest.approx(2.0)
    assert float(r.variance) == pytest.approx(0.04 + 0.09 - 2 * 0.02)
    assert np.allclose(g.dependency(b, a), [[0.02]])
    g.remove_dependency(a, b)
    assert float(g.relationship("B", "A").variance) == pytest.approx(0.13)


def test_composite_dependency_across_constituents():
    g1 = gsv.BasisGSV("g1", gsv.Offset)
    g2 = gsv.BasisGSV("g2", gsv.Offset)
    a = g1.add_edge("ref", "A", gsv.Offset(5.0, 0.04))
    b = g2.add_edge("ref", "B", gsv.Offset(3.0, 0.09))
    c = gsv.CompositeGSV("c", [g1, g2])
    assert float(c.relationship("B", "A").variance) == pytest.approx(0.13)  # independent
    with pytest.raises(gsv.UnknownEdgeError):
        g1.set_dependency(a, b, 0.01)  # b is not in g1
    c.set_dependency(a, b, 0.01)
    assert float(c.relationship("B", "A").variance) == pytest.approx(0.11)


def test_evaluate_reuses_the_path():
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0))
    sv = gsv.StateVariable("drift", gsv.Offset)
    sv.update(0.0, gsv.Offset(0.0))
    sv.update(10.0, gsv.Offset(10.0))
    g.add_edge("B", "C", sv)
    d = g.derivation("A", "C", t=2.0)
    assert float(d.value.value) == pytest.approx(3.0)
    batch = d.evaluate(np.array([0.0, 5.0, 10.0]))
    assert batch.shape == (3,)
    assert np.allclose(batch.value, [1.0, 6.0, 11.0])
    with pytest.raises(gsv.TimeRequiredError, match="time-varying"):
        g.relationship("A", "C")


def test_derivation_of_removed_edge_refuses_to_evaluate():
    g = gsv.BasisGSV("g", gsv.Offset)
    e = g.add_edge("A", "B", gsv.Offset(1.0))
    d = g.derivation("A", "B")
    g.remove_edge(e)
    with pytest.raises(gsv.UnknownEdgeError, match="was removed"):
        d.evaluate()


def test_repr_lists_hops_and_gsvs():
    a = gsv.BasisGSV("arm", gsv.Transform)
    a.add_edge("A", "B", T(1), name="shoulder")
    b = gsv.BasisGSV("nav", gsv.Transform)
    b.add_edge("A", "E", T(2))
    c = gsv.CompositeGSV("frames", [a, b])
    d = c.derivation("B", "E")
    text = repr(d)
    assert "B → A → E" in text
    assert "A→B 'shoulder'⁻¹ [arm]" in text and "A→E [nav]" in text
    assert repr(a) == "BasisGSV('arm', Transform, 2 nodes, 1 edges)"


def test_evaluate_hops_of_empty_path_is_identity_batch():
    v = evaluate_hops(gsv.Transform, (), np.zeros(4), {})
    assert v.shape == (4,)


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.__name__)
@given(chains())
def test_derived_covariance_every_type(cls, case):
    """For every relationship type: the derived value equals the composition of the hops, and its
    covariance equals J Σ_joint Jᵀ with J from central differences of the whole path."""
    n, forward, seed = case
    rng = np.random.default_rng(seed)
    d = cls.dof
    joint = random_spd(rng, (), d * n, 0.1)
    g = gsv.BasisGSV("g", cls)
    means, edges = [], []
    for i in range(n):
        m = MAKERS[cls](rng, (), cov=False)
        means.append(m)
        c = joint[d * i : d * i + d, d * i : d * i + d]
        a, b = f"n{i}", f"n{i + 1}"
        src = cls.core.new(np.array(m.params), np.array(c))
        edges.append(g.add_edge(a, b, src) if forward[i] else g.add_edge(b, a, src))
    for i in range(n):
        for j in range(i + 1, n):
            g.set_dependency(edges[i], edges[j], joint[d * i : d * i + d, d * j : d * j + d])
    got = g.relationship("n0", f"n{n}")

    def compose(ps):
        out = cls.core.identity_params()
        for k, p in enumerate(ps):
            out = cls.core.compose_params(out, p if forward[k] else cls.core.inverse_params(p))
        return out

    jac = []
    for i in range(n):
        def f(x, i=i):
            ps = [np.broadcast_to(m.params, x.shape) for m in means]
            ps[i] = x
            return compose(ps)
        jac.append(_numeric_jacobian(cls, f, means[i].params))
    J = np.concatenate(jac, axis=1)
    assert np.allclose(got.params, compose([m.params for m in means]), atol=1e-10)
    assert np.allclose(got.covariance, J @ joint @ J.T, atol=1e-6)


def test_one_state_variable_is_the_source_of_one_edge():
    """A state variable (or timeline) already on an edge of this GSV is refused for a second
    edge (its one estimate counted twice as independent understated a derivation's
    uncertainty: variance 2 instead of 4 here), and the refusal changes nothing; once its edge
    is removed (or its node), it may go on another. A constant value may be on several edges:
    each is its own relationship with its own, independent error."""
    sv = gsv.StateVariable("o", gsv.Offset)
    sv.update_many([0.0, 1.0], gsv.Offset([1.0, 1.0], [1.0, 1.0]))
    tl = gsv.timelines.SampledTimeline(gsv.Offset, name="tl")
    tl.extend([0.0, 1.0], gsv.Offset([1.0, 1.0], [1.0, 1.0]))
    g = gsv.BasisGSV("g", gsv.Offset)
    first = g.add_edge("a", "b", sv)
    g.add_edge("x", "y", tl)
    before = (g._version_key(), set(g.nodes), len(g.edges))
    with pytest.raises(gsv.TopologyError, match=r"state variable 'o' is already the source "
                       r"of edge a→b .*its own state variable"):
        g.add_edge("b", "c", sv)
    with pytest.raises(gsv.TopologyError, match="timeline 'tl' is already the source"):
        g.add_edge("y", "z", tl)
    assert (g._version_key(), set(g.nodes), len(g.edges)) == before
    g.remove_edge(first)
    second = g.add_edge("b", "c", sv)
    g.remove_node("c")
    g.add_edge("c", "d", sv)
    assert second.gsv is None
    one = gsv.Offset(1.0, 1.0)
    g.add_edge("p", "q", one)
    g.add_edge("q", "r", one)
    assert float(g.relationship("p", "r").variance) == 2.0


def test_one_state_variable_on_edges_of_two_gsvs_of_one_composite_is_refused():
    """The same state variable on A→B in g1 and in g2, linked by a composite, was two
    independent estimates there: fusing them halved its variance (0.5 for one estimate of
    variance 1). The composite (at any depth) refuses it, whichever comes first: building it,
    adding a constituent, or adding the edge to a GSV it holds; each refusal changes nothing.
    Once one of the two edges is gone, the composite takes the other GSV."""
    sv = gsv.StateVariable("pose", gsv.Offset)
    sv.update(0.0, gsv.Offset(1.0, 1.0))
    g1, g2, g3 = (gsv.BasisGSV(n, gsv.Offset) for n in ("g1", "g2", "g3"))
    e1 = g1.add_edge("A", "B", sv)
    g2.add_edge("A", "B", sv)
    g3.add_edge("B", "C", gsv.Offset(1.0))
    msg = r"state variable 'pose' is the source of edge A→B \[g1\] and of edge A→B \[g2\]"
    with pytest.raises(gsv.TopologyError, match=msg):
        gsv.CompositeGSV("c", [g1, g2])
    c = gsv.CompositeGSV("c", [g1, g3])
    outer = gsv.CompositeGSV("outer", [c])
    before = (c._version_key(), outer._version_key(), len(g3.edges))
    with pytest.raises(gsv.TopologyError, match="composite 'c': state variable 'pose'"):
        c.add_constituent(g2)
    with pytest.raises(gsv.TopologyError, match=r"of edge X→Y \[g3\]"):
        g3.add_edge("X", "Y", sv)
    with pytest.raises(gsv.TopologyError, match="composite 'outer': state variable 'pose'"):
        outer.add_constituent(gsv.CompositeGSV("inner", [g2]))
    assert (c._version_key(), outer._version_key(), len(g3.edges)) == before
    assert c.constituents == (g1, g3)
    g1.remove_edge(e1)
    c.add_constituent(g2)
    assert float(c.relationship("A", "C", 0.0).variance) == 1.0
    assert len(c.derivations("A", "B", 0.0, n=4)) == 1


def test_unknown_node_suggestions_ignore_case():
    """'earth' suggests SPICE's 'EARTH' (difflib alone did not: the case differs everywhere)."""
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("EARTH", "MARS BARYCENTER", gsv.Offset(1.0))
    g.add_edge("EARTH", "MOON", gsv.Offset(1.0))
    with pytest.raises(gsv.UnknownNodeError, match="did you mean 'EARTH'") as info:
        g.relationship("earth", "MOON")
    assert info.value.suggestions[0] == "EARTH"
    with pytest.raises(gsv.UnknownNodeError, match="did you mean 'MARS BARYCENTER'"):
        g.relationship("mars barycenter", "MOON")


def _depth_two() -> tuple[gsv.CompositeGSV, gsv.CompositeGSV, gsv.BasisGSV, gsv.BasisGSV]:
    """outer = [inner = [a], b]: basis a two levels down, b one."""
    a = gsv.BasisGSV("a", gsv.Offset)
    b = gsv.BasisGSV("b", gsv.Offset)
    a.add_edge("X", "Y", gsv.Offset(1.0, 0.01))
    a.add_edge("Y", "Z", gsv.Offset(2.0, 0.01))
    b.add_edge("Z", "W", gsv.Offset(4.0, 0.01))
    inner = gsv.CompositeGSV("inner", [a])
    return gsv.CompositeGSV("outer", [inner, b]), inner, a, b


def test_a_composite_answers_fresh_after_every_kind_of_change_two_levels_down():
    """Warm queries of a composite read one stamp; every change below it, at any depth, moves
    the stamp (topology, dependencies, a nested composite's own dependencies or constituents),
    and the answers after it are those of a composite built afresh."""
    outer, inner, a, _ = _depth_two()
    ea = a.edges

    def fresh(frm: str, to: str) -> tuple[float, float]:
        v = outer.relationship(frm, to)
        return float(v.value), float(v.variance)

    def check(frm: str, to: str) -> None:
        built = gsv.CompositeGSV("again", [gsv.CompositeGSV("i2", list(inner.constituents)),
                                           *outer.constituents[1:]])
        want = built.relationship(frm, to)
        assert fresh(frm, to) == (float(want.value), float(want.variance))

    assert fresh("X", "W") == (7.0, pytest.approx(0.03))
    keys = {outer._version_key()}

    def changed() -> None:
        k = outer._version_key()
        assert k not in keys
        keys.add(k)

    a.set_dependency(ea[0], ea[1], 0.005)  # a dependency in the basis at depth 2
    changed()
    assert fresh("X", "Z") == (3.0, pytest.approx(0.03))
    check("X", "W")
    a.remove_dependency(ea[0], ea[1])
    changed()
    assert fresh("X", "Z") == (3.0, pytest.approx(0.02))
    e = a.add_edge("X", "Q", gsv.Offset(9.0))  # topology at depth 2
    changed()
    assert fresh("Q", "W")[0] == -9.0 + 7.0
    inner.set_dependency(ea[0], ea[1], -0.005)  # the nested composite's own dependency
    changed()
    assert fresh("X", "Z") == (3.0, pytest.approx(0.01))
    a.set_dependency(ea[1], e, 0.0)
    changed()
    a.remove_edge(e)  # drops its dependency: the merged tables follow
    changed()
    assert outer.dependency(ea[1], e) is None and len(outer._dependency_table()) == 1
    c = gsv.BasisGSV("c", gsv.Offset)
    c.add_edge("W", "V", gsv.Offset(8.0))
    inner.add_constituent(c)  # constituents of the nested composite
    changed()
    assert fresh("X", "V")[0] == 15.0
    inner.remove_constituent(c)
    changed()
    with pytest.raises(gsv.UnknownNodeError):
        outer.relationship("X", "V")
    before = outer._version_key()
    with pytest.raises(gsv.TopologyError):
        inner.add_constituent(outer)  # refused: nothing moves
    with pytest.raises(gsv.CovarianceError):
        a.set_dependency(ea[0], ea[1], 1.0)
    assert outer._version_key() == before
    assert fresh("X", "Z") == (3.0, pytest.approx(0.01))


def test_many_constituents_keep_their_order_and_one_stamp_per_query():
    """K constituents added one by one: the merged graph lists their basis GSVs in order (as
    built at once), each once, and a warm key does not ask the constituents."""
    parts = []
    for k in range(60):
        g = gsv.BasisGSV(f"b{k}", gsv.Offset)
        g.add_edge(f"n{k}", f"n{k + 1}", gsv.Offset(1.0))
        parts.append(g)
    nested = gsv.CompositeGSV("nested", parts[10:20])
    c = gsv.CompositeGSV("c", parts[:1])
    for p in [*parts[1:10], nested, *parts[20:], parts[15]]:  # parts[15] again, through nested
        c.add_constituent(p)
    built = gsv.CompositeGSV("built", [*parts[:10], nested, *parts[20:]])
    assert c._basis_graphs() == built._basis_graphs() == parts
    assert c.edges == built.edges
    assert float(c.relationship("n0", "n60").value) == 60.0
    with pytest.raises(gsv.TopologyError, match="listed twice"):
        c.add_constituent(parts[3])
    key = c._version_key()
    calls = []
    for p in parts:
        p._version_key = lambda p=p: calls.append(p)  # type: ignore[method-assign]
    assert c._version_key() == key and float(c.relationship("n0", "n60").value) == 60.0
    assert calls == []


def test_a_routes_tied_bottleneck_is_the_same_both_ways():
    """Two links of 10 bit/s, variances 1 and 100: A→C gave variance 1 and C→A 100 (the
    prefix products took the first tied hop); Link @ Link takes the larger whatever the order,
    and so does a derivation now, both ways, at one time and over a batch."""
    g = gsv.BasisGSV("net", gsv.Link)
    g.add_edge("A", "B", gsv.Link(10.0, 1.0, symmetric=True))
    g.add_edge("B", "C", gsv.Link(10.0, 100.0, symmetric=True))
    g.add_edge("C", "D", gsv.Link(20.0, 400.0, symmetric=True))  # not the bottleneck
    for a, b in (("A", "C"), ("C", "A"), ("A", "D"), ("D", "A")):
        assert float(g.relationship(a, b).variance) == 100.0, (a, b)
    ab = gsv.Link(10.0, 1.0, symmetric=True)
    bc = gsv.Link(10.0, 100.0, symmetric=True)
    assert float((ab @ bc).variance) == float((bc.inv() @ ab.inv()).variance) == 100.0
    s = gsv.StateVariable("up", gsv.Link)
    s.update_many([0.0, 1.0, 2.0], gsv.Link([5.0, 10.0, 10.0], [9.0, 4.0, 4.0], symmetric=True))
    h = gsv.BasisGSV("h", gsv.Link)
    h.add_edge("X", "Y", s)
    h.add_edge("Y", "Z", gsv.Link(10.0, 1.0, symmetric=True))
    both = [h.relationship(a, b, [0.0, 1.0, 2.0]).variance for a, b in (("X", "Z"), ("Z", "X"))]
    assert both[0].tolist() == both[1].tolist() == [9.0, 4.0, 4.0]


def test_set_edge_replaces_the_one_edge_between_two_nodes():
    """pytransform3d's add_transform replaces; add_edge adds a parallel edge (an alternative
    derivation), so a port that called add_edge to update kept answering with the first value
    (the tie between exact edges goes to the first). set_edge replaces, in either direction;
    it refuses, changing nothing, where several edges join the nodes or the old one has
    dependencies; a composite holding the graph sees the change."""
    g = gsv.BasisGSV("g", gsv.Transform)
    comp = gsv.CompositeGSV("c", [g])
    for x in (1.0, 2.0, 3.0):
        g.set_edge("A", "B", gsv.Transform.from_components([x, 0.0, 0.0]))
    assert len(g.edges) == 1 and g.relationship("A", "B").translation[0] == 3.0
    assert comp.relationship("A", "B").translation[0] == 3.0
    e = g.set_edge("B", "A", gsv.Transform.from_components([5.0, 0.0, 0.0]), name="back")
    assert g.edges == (e,) and (e.frm, e.to, e.name) == ("B", "A", "back")
    assert comp.relationship("A", "B").translation[0] == -5.0
    g.add_edge("A", "B", gsv.Transform.from_components([9.0, 0.0, 0.0]))
    version = g._version_key()
    with pytest.raises(gsv.TopologyError, match="2 edges join these nodes"):
        g.set_edge("A", "B", gsv.Transform.identity())
    h = gsv.BasisGSV("h", gsv.Offset)
    a = h.add_edge("x", "y", gsv.Offset(1.0, 0.1))
    b = h.add_edge("y", "z", gsv.Offset(1.0, 0.1))
    h.set_dependency(a, b, 0.01)
    with pytest.raises(gsv.TopologyError, match="has dependencies"):
        h.set_edge("x", "y", gsv.Offset(2.0, 0.1))
    assert g._version_key() == version and h.edges == (a, b)
    c = h.add_edge("z", "w", gsv.Offset(1.0))
    with pytest.raises(gsv.InvalidRelationshipError):
        h.set_edge("z", "w", gsv.Transform.identity())  # the wrong type: add_edge's checks
    assert h.edges == (a, b, c)
    assert h.set_edge("q", "r", gsv.Offset(4.0)).to == "r"  # none yet: added
