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


# ---------------------------------------------------------------- what user code returns
BATCHES = [(), (1,), (3, 2)]


def _times(shape):
    return 2.0 + np.arange(int(np.prod(shape)), dtype=float).reshape(shape) * 0.5 if shape else 2.5


@pytest.mark.parametrize("shape", BATCHES)
@pytest.mark.parametrize("bad", [float("nan"), None, "yes", 0.5, 2, np.array([True, False])],
                         ids=["nan", "none", "str", "half", "two", "array"])
def test_accept_must_return_a_bool(triangle, shape, bad):
    g, _ = triangle
    with pytest.raises(gsv.CallbackError, match="accept must return True or False"):
        g.relationship("A", "C", t=_times(shape), accept=lambda d: bad)


@pytest.mark.parametrize("good", [True, np.True_, 1, np.array(True), np.array([True])])
def test_accept_bool_likes_are_accepted(triangle, good):
    g, _ = triangle
    assert float(g.relationship("A", "C", accept=lambda d: good).value) == pytest.approx(2.9)


@pytest.mark.parametrize("shape", BATCHES)
@pytest.mark.parametrize("bad,match", [(None, "must return a number"),
                                       (float("nan"), "NaN"),
                                       ("high", "must return a number"),
                                       (np.array([1.0, 2.0]), "one number")],
                         ids=["none", "nan", "str", "array"])
def test_utility_must_return_a_number(triangle, shape, bad, match):
    g, _ = triangle
    with pytest.raises(gsv.CallbackError, match=match):
        g.relationship("A", "C", t=_times(shape), utility=lambda d: bad)


def _mixed():
    """V_A_B: a constant, uncertain edge (var 0.5) and a precise sensor with data on [2, 6]
    only (var 0.01); V_B_C constant."""
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 0.5))
    sv = gsv.StateVariable("sensor", gsv.Offset)
    sv.update_many(np.array([2.0, 6.0]), gsv.Offset(np.array([1.2, 1.6]), 0.01))
    g.add_edge("A", "B", sv)
    g.add_edge("B", "C", gsv.Offset(0.25))
    return g


def _oracle(t):
    """V_A_C per time: the sensor (linear 1.2 -> 1.6) where it has data, else the constant."""
    t = np.asarray(t, dtype=float)
    inside = (t >= 2.0) & (t <= 6.0)
    sensor = 1.2 + 0.1 * (t - 2.0)
    return np.where(inside, sensor, 1.0) + 0.25, np.where(inside, 0.01, 0.5)


@pytest.mark.parametrize("shape", [(1,), (4,), (3, 2), (0,)])
def test_per_time_mixes_constant_and_sampled_candidates(shape):
    g = _mixed()
    t = np.linspace(0.0, 8.0, int(np.prod(shape))).reshape(shape)
    v = g.relationship("A", "C", t=t, per_time=True)
    value, var = _oracle(t)
    assert v.shape == shape
    np.testing.assert_allclose(v.value, value, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v.variance, var, rtol=0, atol=1e-12)
    # a per-time utility that prefers the constant edge everywhere
    def constant_first(d):
        return np.zeros(d.value.shape) if d.edges[0].is_constant else np.full(d.value.shape, -1.0)

    u = g.relationship("A", "C", t=t, per_time=True, utility=constant_first)
    np.testing.assert_allclose(u.value, np.full(shape, 1.25), atol=1e-12)


def test_per_time_callbacks_are_checked():
    g = _mixed()
    t = np.array([1.0, 3.0, 5.0])
    with pytest.raises(gsv.CallbackError, match="shape"):
        g.relationship("A", "C", t=t, per_time=True, accept=lambda d: np.ones(7, dtype=bool))
    with pytest.raises(gsv.CallbackError, match="True or False"):
        g.relationship("A", "C", t=t, per_time=True, accept=lambda d: np.nan)
    with pytest.raises(gsv.CallbackError, match="NaN"):
        g.relationship("A", "C", t=t, per_time=True,
                       utility=lambda d: np.full(d.value.shape, np.nan))
    with pytest.raises(gsv.CallbackError):
        g.relationship("A", "C", t=t, per_time=True, utility=lambda d: None)


def test_zero_times_give_an_empty_batch():
    """An empty array of times is a batch of zero times: each derivation's value has batch
    shape (0,), the default utility ties (fewest hops wins), per_time merges nothing."""
    g = _mixed()
    empty = np.array([])
    ds = g.derivations("A", "C", t=empty, n=2)
    sampled = [d for d in ds if not d.edges[0].is_constant]
    assert len(ds) == 2 and sampled[0].value.shape == (0,)
    # (a path of constant edges answers with batch shape () until evaluate_hops gives it the
    # times' axis; arbitration copes with both)
    assert all(np.size(d.value.params) <= 1 for d in ds)
    assert sampled[0].utility == 0.0  # no times: nothing to average, no NaN
    assert g.relationship("A", "C", t=empty).shape == (0,)
    assert g.relationship("A", "C", t=empty, per_time=True).shape == (0,)


class _Search:
    def __init__(self, make):
        self.make = make

    def paths(self, g, frm, to, t=None, screen=None, priority=None):
        yield self.make(g)


def test_search_paths_are_checked(triangle):
    g, _ = triangle
    other = gsv.BasisGSV("other", gsv.Offset)
    foreign = other.add_edge("A", "C", gsv.Offset(9.0))
    by_name = {(e.frm, e.to): e for e in g.edges}
    ab, bc = by_name[("A", "B")], by_name[("B", "C")]
    cases = [
        (lambda g: (gsv.Hop(ab, True),), "ends at 'B'"),
        (lambda g: (gsv.Hop(bc, True), gsv.Hop(ab, True)), "not consecutive"),
        (lambda g: (gsv.Hop(foreign, True),), "hop 0"),
        (lambda g: ("A", "C"), "hop 0"),
        (lambda g: (), "empty path"),
        (lambda g: 42, "tuples of hops"),
    ]
    for make, match in cases:
        with pytest.raises(gsv.CallbackError, match=match):
            g.relationship("A", "C", search=_Search(make))
    ok = g.relationship("A", "C", search=_Search(lambda g: ((ab, True), (bc, True))))
    assert float(ok.value) == pytest.approx(3.1)
    with pytest.raises(gsv.ArgumentTypeError, match="paths"):
        g.relationship("A", "C", search=object())


# ---------------------------------------------------------------- per-type default utilities
class RateLink(gsv.Link):
    """A Link whose default arbitration prefers the highest rate (what gsv.Link declares)."""

    class _Core(type(gsv.Link.core)):
        default_utility_doc = "highest rate"

        def default_utility(self, value):
            return np.where(value.known, value.params[..., 0], -np.inf)

    core = _Core()


def _network(kind):
    g = gsv.BasisGSV("net", kind)
    g.add_edge("ground", "relay", kind(1e6, symmetric=True))
    g.add_edge("relay", "rover", kind(2e6, symmetric=True))
    g.add_edge("ground", "rover", kind(8e3, symmetric=True), name="direct")
    return g


def test_arbitration_uses_the_types_default_utility():
    g = _network(RateLink)
    best = g.derivation("ground", "rover")
    assert best.path == ("ground", "relay", "rover")
    assert best.utility == pytest.approx(1e6)
    assert float(g.relationship("ground", "rover").rate) == pytest.approx(1e6)
    ds = g.derivations("ground", "rover", n=2)
    assert [d.utility for d in ds] == pytest.approx([1e6, 8e3])
    assert "utility: highest rate (default)" in ds.explain()
    # a user utility still overrides the default
    assert g.derivation("ground", "rover", utility=lambda d: -len(d)).path == ("ground", "rover")


def test_default_utility_is_averaged_over_times_and_applied_per_time():
    g = gsv.BasisGSV("net", RateLink)
    g.add_edge("a", "b", RateLink(5e5, symmetric=True))  # always there
    sv = gsv.StateVariable("pass", RateLink, interpolation="hold")
    sv.update_many(np.array([0.0, 10.0, 20.0]),
                   RateLink(np.array([2e6, 1e5, 2e6]), symmetric=True))
    g.add_edge("a", "b", sv)
    t = np.array([1.0, 12.0, 15.0])  # the pass gives 2e6, 1e5, 1e5: mean 7e5 > 5e5
    d = g.derivation("a", "b", t=t)
    assert d.edges[0] is not g.edges[0]
    assert d.utility == pytest.approx(np.mean([2e6, 1e5, 1e5]))
    per = g.relationship("a", "b", t=t, per_time=True)  # the best link at each time
    np.testing.assert_allclose(per.rate, [2e6, 5e5, 5e5])


def test_most_certain_keeps_its_meaning():
    g = _network(gsv.Link)
    d = g.derivation("ground", "rover", utility=gsv.most_certain)
    # exact links: most certain ties at 0, fewest hops wins (the 8 kbps direct link)
    assert d.path == ("ground", "rover") and d.utility == 0.0


def test_links_prefer_the_highest_rate_by_default():
    g = _network(gsv.Link)
    assert g.derivation("ground", "rover").path == ("ground", "relay", "rover")
    assert float(g.relationship("ground", "rover").rate) == pytest.approx(1e6)


def test_numpy_integers_are_valid_counts(triangle):
    g, _ = triangle
    ds = g.derivations("A", "C", n=np.int64(2), max_paths=np.int64(8))
    assert len(ds) == 2 and ds.tried == 3
    assert float(g.relationship("A", "C", max_paths=np.int32(1)).value) == pytest.approx(3.0)
    assert len(g.derivations("A", "C", avoid=["D"], search_budget=np.int64(50), n=3)) == 2


def test_a_batch_no_single_derivation_covers_says_per_time_would():
    """A batch of times that no one candidate has data for, but the candidates together do (a
    frame that changed parent): the range error says per_time=True chooses one per time (it
    named one candidate's coverage only); a batch some time of which nothing covers says
    nothing of it."""
    g = gsv.BasisGSV("reparent", gsv.Offset)
    old = gsv.StateVariable("old", gsv.Offset)
    old.update_many([0.0, 5.0], gsv.Offset([1.0, 1.0]))
    new = gsv.StateVariable("new", gsv.Offset)
    new.update_many([5.0, 10.0], gsv.Offset([2.0, 2.0]))
    g.add_edge("arm", "tool", old)
    g.add_edge("arm", "base", gsv.Offset(0.5))
    g.add_edge("base", "tool", new)
    with pytest.raises(gsv.TimelineRangeError, match=r"the 2 candidates together cover them "
                       r"all: relationship\(\.\.\., per_time=True\)") as info:
        g.relationship("arm", "tool", [1.0, 7.0])
    assert info.value.timeline is not None
    np.testing.assert_allclose(g.relationship("arm", "tool", [1.0, 7.0], per_time=True).value,
                               [1.0, 2.5])
    with pytest.raises(gsv.TimelineRangeError) as info:
        g.relationship("arm", "tool", [1.0, 12.0])
    assert "per_time" not in str(info.value)


def test_parallel_derivations_are_told_apart_by_their_hops():
    """Two navigators of one frame pair (parallel edges in two GSVs) printed as the same path
    twice in explain() and gsv query; they now name their hops."""
    g1, g2 = gsv.BasisGSV("nav1", gsv.Offset), gsv.BasisGSV("nav2", gsv.Offset)
    g1.add_edge("MCI", "B", gsv.Offset(1.0, 1.0), name="primary")
    g2.add_edge("MCI", "B", gsv.Offset(1.0, 4.0), name="backup")
    g1.add_edge("B", "CAM", gsv.Offset(0.1))
    c = gsv.CompositeGSV("c", [g1, g2])
    text = c.derivations("MCI", "CAM", n=2).explain()
    assert "MCI → B → CAM via MCI→B 'primary' [nav1], B→CAM [nav1]" in text
    assert "via MCI→B 'backup' [nav2]" in text
    alone = gsv.BasisGSV("one", gsv.Offset)
    alone.add_edge("a", "b", gsv.Offset(1.0))
    assert "via" not in alone.derivations("a", "b").explain()


def test_t_none_answers_from_a_path_of_constants_beside_time_varying_ones():
    """CONVENTIONS: t=None is allowed where every edge on the path is constant. One
    time-varying alternative made every t=None query of the pair raise TimeRequiredError (a
    frame re-parented live gives such loops: map -> table, a static edge, then failed); now
    the candidates that need a time are passed over, and TimeRequiredError remains when no
    candidate is all constant."""
    sv = gsv.StateVariable("sv", gsv.Transform)
    sv.update_many([0.0, 1.0], gsv.Transform.from_components(np.zeros((2, 3))))
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("A", "B", gsv.Transform.from_components([1.0, 0, 0],
                                                       covariance=np.eye(6) * 1e-6))
    g.add_edge("A", "C", sv)
    g.add_edge("C", "B", gsv.Transform.from_components([2.0, 0, 0]))
    assert g.relationship("A", "B").translation.tolist() == [1.0, 0.0, 0.0]
    assert g.can_relate("A", "B") and g.can_relate("A", "C")  # A -> B -> C: constants
    assert g.relationship("A", "B", t=0.5).translation.tolist() == [2.0, 0.0, 0.0]  # exact
    found = g.derivations("A", "B", n=5)
    assert [c.status for c in found.candidates] == ["accepted", "time-varying (no t)"]
    h = gsv.BasisGSV("h", gsv.Transform)
    h.add_edge("A", "C", sv)
    h.add_edge("C", "B", gsv.Transform.identity())
    with pytest.raises(gsv.TimeRequiredError, match="time-varying"):
        h.relationship("A", "B")


def test_the_latest_value_ranks_a_path_of_constants_as_a_query_at_a_time_does():
    """Among derivations of equal utility (no covariances, as tf data), the latest-data query
    preferred any path with data over a path of constants (valid at every time), so it
    answered unlike a query at a time (fewest hops first)."""
    sv = gsv.StateVariable("sv", gsv.Transform)
    sv.update_many([0.0, 1.0], gsv.Transform.from_components(np.zeros((2, 3))))
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("A", "B", gsv.Transform.from_components([1.0, 0, 0]))
    g.add_edge("A", "C", sv)
    g.add_edge("C", "B", gsv.Transform.from_components([2.0, 0, 0]))
    value, t = g.relationship_latest("A", "B")
    assert value.translation.tolist() == [1.0, 0.0, 0.0] and t is None
    assert g.relationship("A", "B", t=0.5).translation.tolist() == [1.0, 0.0, 0.0]


def test_no_data_at_one_time_names_what_the_other_candidates_cover():
    """All candidates without data at t: the error named only the first one's coverage (it
    read as if no data were near: a frame's old parent, while a new one held data later)."""
    g = gsv.BasisGSV("g", gsv.Offset)
    old = gsv.StateVariable("old", gsv.Offset)
    old.update_many([0.0, 2.0], gsv.Offset([1.0, 1.0]))
    new = gsv.StateVariable("new", gsv.Offset)
    new.update_many([3.0, 5.0], gsv.Offset([2.0, 2.0]))
    g.add_edge("a", "obj", old)
    g.add_edge("a", "b", gsv.Offset(0.5))
    g.add_edge("b", "obj", new)
    with pytest.raises(gsv.TimelineRangeError, match=r"coverage \[0.0, 2.0\].*the 1 other "
                       r"candidate derivation has no data there either.*a → b → obj "
                       r"\[3.0, 5.0\]"):
        g.relationship("a", "obj", t=8.0)
