"""The algebraic laws, for every relationship type (Traversability and the user type Pose2D too),
batch shapes (), (1,) and (3, 2), generic and near-identity samples; interpolated values; checks
of user types' results; per-type domain defaults."""

from __future__ import annotations

import io
import re
import tokenize

import numpy as np
import pytest
from helpers import ALL_TYPES, BATCH_SHAPES, GROUP_TYPES, MAKERS
from hypothesis import given, settings
from hypothesis import strategies as st
from pose2d import Pose2D

import gsv
from gsv.relations._base import _numeric_jacobian
from gsv.relations._core import AUTHOR_MEMBERS

seeds = st.integers(min_value=0, max_value=2**32 - 1)
#: Which half of the batch (below) the example's values of the exact batch shape come from:
#: generic, or near the identity (tiny rotations, offsets, log-gains...), where small-angle
#: series and cancellations live.
near = st.booleans()

#: Batched examples. The laws below cost ~5 ms of per-call overhead (validation, dispatch) and
#: ~2.5 ms of Hypothesis per example whatever the batch size, so each example checks a whole
#: batch at once: values of shape (2, HALF, *shape), [0] generic and [1] near the identity, and
#: then the same law once more on one slice of the exact shape under test (the scalar path for
#: shape ()). With 1/EXAMPLE_DIVISOR of the profile's examples (4 of 40; 40 of 400 with
#: HYPOTHESIS_PROFILE=thorough) each test checks 4 * (2 * 16 + 1) = 132 values per element of
#: the batch shape instead of 40 (64 generic and 64 near ones instead of ~20 of each), in ~1/4
#: of the CPU time.
HALF = 16
EXAMPLE_DIVISOR = 10
batched = settings(max_examples=max(2, settings.default.max_examples // EXAMPLE_DIVISOR))

#: Every type: the built-ins, Traversability (no inverse) and the user type Pose2D.
AXIOM_TYPES = [*ALL_TYPES, gsv.Traversability]
INVERTIBLE = [c for c in AXIOM_TYPES if c is not gsv.Traversability]


def _ids(x):
    return x.__name__ if isinstance(x, type) else str(x)


type_shape = pytest.mark.parametrize(
    "cls,shape", [(c, s) for c in AXIOM_TYPES for s in BATCH_SHAPES], ids=_ids
)
invertible_shape = pytest.mark.parametrize(
    "cls,shape", [(c, s) for c in INVERTIBLE for s in BATCH_SHAPES], ids=_ids
)
group_shape = pytest.mark.parametrize(
    "cls,shape", [(c, s) for c in GROUP_TYPES for s in BATCH_SHAPES], ids=_ids
)


def _random_traversability(rng, shape, cov=True):
    c = rng.uniform(0.0, 9.0, size=shape)
    return gsv.Traversability(c, rng.uniform(0.01, 1.0, size=shape) if cov else None)


def _near_identity(cls, rng, shape, cov=True):
    """A value within ~1e-6 of the identity (the covariance keeps its ordinary size)."""
    from helpers import random_transform

    if cls is gsv.Transform:
        return random_transform(rng, shape, cov=cov, near_identity=True)
    if cls is gsv.Link:  # the identity's rate is inf: no finite link is near it
        return MAKERS[cls](rng, shape, cov=cov)
    base = MAKERS[cls](rng, shape, cov=cov) if cls in MAKERS else _random_traversability(
        rng, shape, cov)
    tiny = cls.core.identity_params() + 1e-6 * rng.normal(size=(*shape, *cls.param_shape))
    if cls is gsv.Traversability:
        tiny = np.abs(tiny)
    return cls.from_params(tiny, base.covariance if cov else None)


def make(cls, rng, shape, cov=True, near_identity=False):
    if near_identity:
        return _near_identity(cls, rng, shape, cov)
    if cls is gsv.Traversability:
        return _random_traversability(rng, shape, cov)
    return MAKERS[cls](rng, shape, cov=cov)


def batch_of(cls, rng, shape, cov=True):
    """Values of shape (2, HALF, *shape): [0] generic, [1] near the identity."""
    return cls.stack([make(cls, rng, (HALF, *shape), cov),
                      make(cls, rng, (HALF, *shape), cov, near_identity=True)])


def cases(cls, rng, shape, near, n, cov=True):
    """``n`` batches of :func:`batch_of` with their batch shape, then their slices of the exact
    batch shape ``shape`` (generic or near the identity, as ``near`` says): each law is checked
    on both."""
    vals = [batch_of(cls, rng, shape, cov) for _ in range(n)]
    k = int(near)
    return [(vals, (2, HALF, *shape)), ([v[k, 0] for v in vals], shape)]


@type_shape
@batched
@given(seed=seeds, near=near)
def test_closure(cls, shape, seed, near):
    rng = np.random.default_rng(seed)
    for (a, b), shp in cases(cls, rng, shape, near, 2):
        c = a @ b
        assert type(c) is cls
        assert c.shape == shp
        assert c.covariance.shape == (*shp, cls.dof, cls.dof)
        # The result satisfies the type's invariants: re-validating it through the public path
        # passes.
        again = cls.from_params(c.params, c.covariance)
        assert again.allclose(c, atol=1e-9)
        assert type(a.inv()) is cls and a.inv().shape == shp


@type_shape
@batched
@given(seed=seeds, near=near)
def test_identity(cls, shape, seed, near):
    rng = np.random.default_rng(seed)
    ident = cls.identity()
    for (a,), shp in cases(cls, rng, shape, near, 1):
        assert (ident @ a).allclose(a, atol=1e-9)
        assert (a @ ident).allclose(a, atol=1e-9)
        assert cls.identity(shp).shape == shp
    assert not cls.identity().has_covariance


@group_shape
@batched
@given(seed=seeds, near=near)
def test_inverse_group(cls, shape, seed, near):
    rng = np.random.default_rng(seed)
    for (a,), shp in cases(cls, rng, shape, near, 1, cov=False):
        assert (a @ a.inv()).allclose(cls.identity(shp), atol=1e-10)
        assert (a.inv() @ a).allclose(cls.identity(shp), atol=1e-10)


@invertible_shape
@batched
@given(seed=seeds, near=near)
def test_inverse_laws(cls, shape, seed, near):
    rng = np.random.default_rng(seed)
    for (a, b), _ in cases(cls, rng, shape, near, 2):
        assert a.inv().inv().allclose(a, atol=1e-9)
        assert (a @ b).inv().allclose(b.inv() @ a.inv(), atol=1e-8)


@type_shape
@batched
@given(seed=seeds, near=near)
def test_associativity(cls, shape, seed, near):
    rng = np.random.default_rng(seed)
    for (a, b, c), _ in cases(cls, rng, shape, near, 3):
        left = (a @ b) @ c
        right = a @ (b @ c)
        assert np.allclose(left.params, right.params, atol=1e-10)
        assert np.allclose(left.covariance, right.covariance, atol=1e-7)


@type_shape
@batched
@given(seed=seeds, near=near)
def test_compose_covariance_against_numeric_jacobian(cls, shape, seed, near):
    """Σ(a@b) = Ja Σa Jaᵀ + Jb Σb Jbᵀ with Ja, Jb from central differences in the type's chart."""
    rng = np.random.default_rng(seed)
    for (a, b), _ in cases(cls, rng, shape, near, 2):
        ja = _numeric_jacobian(cls, cls.core.compose_params, a.params, b.params)
        jb = _numeric_jacobian(cls, lambda x, y: cls.core.compose_params(y, x), b.params,
                               a.params)
        expected = ja @ a.covariance @ np.swapaxes(ja, -1, -2) + jb @ b.covariance @ np.swapaxes(
            jb, -1, -2
        )
        assert np.allclose((a @ b).covariance, expected, atol=1e-7)
        if cls not in INVERTIBLE:
            assert not np.any(a.inv().known)
            continue
        ji = _numeric_jacobian(cls, cls.core.inverse_params, a.params)
        assert np.allclose(a.inv().covariance, ji @ a.covariance @ np.swapaxes(ji, -1, -2),
                           atol=1e-7)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@batched
@given(seed=seeds)
def test_transform_exp_log(shape, seed):
    """Batched like the laws above: 2 * HALF generic values per example, then one slice of the
    exact shape."""
    rng = np.random.default_rng(seed)
    tb = make(gsv.Transform, rng, (2 * HALF, *shape))
    xb = rng.normal(size=(2 * HALF, *shape, 6)) * 0.5
    for t, xi in ((tb, xb), (tb[0], xb[0])):
        assert gsv.Transform.exp(t.log()).allclose(t.with_covariance(None), atol=1e-10)
        assert np.allclose(gsv.Transform.exp(xi).log(), xi, atol=1e-10)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@batched
@given(seed=seeds)
def test_transform_near_identity(shape, seed):
    """Tiny rotations (1e-4 rad) exercise the small-angle series of exp, log and Jacobians.
    Batched like the laws above: 2 * HALF values per example, then one slice of the exact
    shape."""
    from helpers import random_transform

    rng = np.random.default_rng(seed)
    ab = random_transform(rng, (2 * HALF, *shape), near_identity=True)
    bb = random_transform(rng, (2 * HALF, *shape), near_identity=True)
    for a, b in ((ab, bb), (ab[0], bb[0])):
        assert np.allclose(gsv.Transform.exp(a.log()).params, a.params, atol=1e-12)
        num = _numeric_jacobian(gsv.Transform, gsv.Transform.core.inverse_params, a.params)
        assert np.allclose(num, gsv.Transform.core.inverse_jacobian(a.params), atol=1e-7)
        assert (a @ b).inv().allclose(b.inv() @ a.inv(), atol=1e-9)


BUILT_IN = [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link, gsv.Traversability]


@pytest.mark.parametrize("near_identity", [False, True], ids=["generic", "near identity"])
@pytest.mark.parametrize("cls", BUILT_IN, ids=_ids)
def test_analytic_jacobians_match_numeric_fallback(cls, near_identity):
    """Built-in Jacobians agree with the base class's numeric fallback, also next to the
    identity (small-angle series). Traversability has no inverse (unknown): compose only."""
    rng = np.random.default_rng(7)
    a = make(cls, rng, (4,), near_identity=near_identity)
    b = make(cls, rng, (4,), near_identity=near_identity)
    ja, jb = cls.core.compose_jacobians(a.params, b.params)
    na, nb = gsv.RelationshipCore.compose_jacobians(cls.core, a.params, b.params)
    assert np.allclose(ja, na, atol=1e-7), cls
    assert np.allclose(jb, nb, atol=1e-7), cls
    if cls not in INVERTIBLE:
        assert not np.any(a.inv().known)
        return
    ji = cls.core.inverse_jacobian(a.params)
    ni = gsv.RelationshipCore.inverse_jacobian(cls.core, a.params)
    assert np.allclose(ji, ni, atol=1e-7), cls


def test_transform_inverse_jacobian_sign():
    """Σ(T⁻¹) = Ad(T⁻¹) Σ Ad(T⁻¹)ᵀ and the Jacobian is -Ad(T⁻¹) (CONVENTIONS.md)."""
    rng = np.random.default_rng(3)
    t = make(gsv.Transform, rng, ())
    ad = t.inv().adjoint()
    assert np.allclose(gsv.Transform.core.inverse_jacobian(t.params), -ad)
    assert np.allclose(t.inv().covariance, ad @ t.covariance @ ad.T)


def test_unknown_propagates():
    for cls in AXIOM_TYPES:
        rng = np.random.default_rng(1)
        a = make(cls, rng, (3,))
        u = cls.unknown((3,))
        for r in (a @ u, u @ a, u.inv()):
            assert not np.any(r.known)
            assert np.all(np.isnan(r.covariance))
            assert not r.is_known
        assert np.all(np.isfinite(a.covariance))
    # a partly unknown batch stays unknown only where it was unknown
    mixed = gsv.Link(np.array([5.0, 7.0]), symmetric=np.array([True, False])).inv()
    assert mixed.known.tolist() == [True, False]
    assert (mixed @ gsv.Link(3.0)).known.tolist() == [True, False]
    assert np.isnan(mixed.covariance[1]).all() and not np.isnan(mixed.covariance[0]).any()


def test_link_semantics():
    fast, slow = gsv.Link(100.0, 4.0), gsv.Link(10.0, 1.0, symmetric=True)
    both = fast @ slow
    assert float(both.rate) == 10.0 and float(both.variance) == 1.0
    assert not bool(both.symmetric)
    assert bool((fast @ gsv.Link.disconnected()).connected) is False
    assert not fast.inv().is_known  # one-way: no inverse
    assert slow.inv().allclose(slow)
    assert float(gsv.Link.identity().rate) == np.inf
    assert not bool(fast.inv().connected)


def test_offset_semantics():
    a, b = gsv.Offset(2.5, 0.01), gsv.Offset(1200.0, 4.0)
    assert float((a @ b).value) == 1202.5
    assert float((a @ b).variance) == pytest.approx(4.01)
    assert float(a.inv().value) == -2.5 and float(a.inv().variance) == pytest.approx(0.01)
    assert gsv.Offset([1.0, 2.0], [0.1, 0.2]).variance.tolist() == [0.1, 0.2]


def test_values_are_immutable():
    t = gsv.Transform.from_components([1, 2, 3], [0, 0, 0, 1], np.eye(6) * 0.01)
    with pytest.raises(ValueError):
        t.translation[0] = 5.0
    with pytest.raises(ValueError):
        t.covariance[0, 0] = 5.0
    m = t.as_matrix()
    m[0, 3] = 9.0  # a copy
    assert t.translation[0] == 1.0
    o = gsv.Offset(1.0)
    with pytest.raises(ValueError):
        o.value[...] = 2.0


def test_foreign_operands():
    """Another relationship type: InvalidRelationshipError naming both; anything else:
    NotImplemented, so Python raises its TypeError (the operator protocol)."""
    with pytest.raises(gsv.InvalidRelationshipError, match="Transform with an Offset"):
        gsv.Transform.identity() @ gsv.Offset(1.0)
    with pytest.raises(TypeError):
        gsv.Transform.identity() @ 3
    assert gsv.Transform.identity().__matmul__(3) is NotImplemented


# ---------------------------------------------------------------------- per-type domain defaults
SCALAR_STD_TYPES = [gsv.Offset, gsv.Link, gsv.Traversability]


@pytest.mark.parametrize("cls", SCALAR_STD_TYPES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_std_and_variance_keywords_agree(cls, shape):
    rng = np.random.default_rng(11)
    x = rng.uniform(1.0, 5.0, size=shape)
    s = rng.uniform(0.1, 2.0, size=shape)
    by_std = cls(x, std=s)
    by_var = cls(x, variance=s**2)
    assert by_std.shape == shape
    assert np.allclose(by_std.covariance, by_var.covariance, rtol=1e-14, atol=0)
    assert np.allclose(cls(x, s**2).covariance, by_var.covariance, rtol=0, atol=0)  # positional
    assert not cls(x).has_covariance
    with pytest.raises(gsv.InvalidArgumentError, match="not both"):
        cls(x, variance=s**2, std=s)
    with pytest.raises(gsv.CovarianceError, match=">= 0"):
        cls(x, std=-s - 1.0)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_gain_uncertainty_is_named_as_log(shape):
    rng = np.random.default_rng(12)
    g = rng.uniform(0.1, 10.0, size=shape)
    sd = rng.uniform(0.1, 2.0, size=shape)
    a = gsv.Gain(g, db_std=sd)
    b = gsv.Gain(g, log_variance=(sd * np.log(10) / 10) ** 2)
    c = gsv.Gain.from_db(10 * np.log10(g), sd)
    assert np.allclose(a.db_std, sd) and np.allclose(b.db_std, sd) and np.allclose(c.db_std, sd)
    assert np.allclose(c.linear, g)
    for kw in ({"variance": 0.1}, {"std": 0.1}, {"log_variance": 0.1, "db_std": 0.1}):
        with pytest.raises(gsv.InvalidArgumentError):
            gsv.Gain(g, **kw)


def _value_of(cls, rng, shape):
    if cls is gsv.Traversability:
        return gsv.Traversability(rng.uniform(0.0, 9.0, size=shape), rng.uniform(0.1, 1, shape))
    return make(cls, rng, shape)


@pytest.mark.parametrize("cls", [*ALL_TYPES, gsv.Traversability], ids=lambda c: c.__name__)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_default_utility_per_type(cls, shape):
    """Link: the data rate; Traversability: minus the cost; the others: minus the covariance
    trace. Always per time (the batch shape), and -inf where unknown."""
    rng = np.random.default_rng(13)
    v = _value_of(cls, rng, shape)
    u = cls.core.default_utility(v)
    assert np.shape(u) == shape
    if cls is gsv.Link:
        expected = v.rate
    elif cls is gsv.Traversability:
        expected = -v.cost
    else:
        expected = -np.trace(v.covariance, axis1=-2, axis2=-1)
    assert np.allclose(u, expected, rtol=1e-15, atol=0)
    assert np.all(cls.core.default_utility(cls.unknown(shape)) == -np.inf)
    assert isinstance(cls.core.default_utility_doc, str) and cls.core.default_utility_doc


def test_link_prefers_the_fast_relay_over_an_exact_slow_direct_link():
    direct = gsv.Link(8e3, symmetric=True)
    relay = gsv.Link(1e6, symmetric=True) @ gsv.Link(2e6, symmetric=True)
    assert gsv.Link.core.default_utility(relay) > gsv.Link.core.default_utility(direct)
    cheap = gsv.Traversability(3.0) @ gsv.Traversability(4.0)
    assert gsv.Traversability.core.default_utility(cheap) > gsv.Traversability.core.default_utility(
        gsv.Traversability(9.0)
    )


def test_default_interpolation_per_type():
    assert gsv.Link.core.default_interpolation == "hold"
    for cls in (gsv.Transform, gsv.Offset, gsv.Gain, gsv.Traversability, gsv.Relationship):
        assert cls.core.default_interpolation == "linear"


@pytest.mark.parametrize("cls", [*ALL_TYPES, gsv.Traversability], ids=lambda c: c.__name__)
def test_uncertainty_terms_in_the_types_units(cls):
    rng = np.random.default_rng(14)
    v = _value_of(cls, rng, ())
    terms = cls.core.uncertainty_terms(v.params, v.covariance)
    assert all(isinstance(q, str) and isinstance(s, float) and isinstance(u, str)
               for q, s, u in terms)
    units = {gsv.Transform: ["m", "rad"], gsv.Offset: ["V"], gsv.Gain: ["dB"],
             gsv.Link: ["bit/s"], gsv.Traversability: [""], Pose2D: ["m", "m", "rad"]}
    if cls in units:
        assert [u for _, _, u in terms] == units[cls]
    if cls is gsv.Transform:
        assert terms[0][1] == pytest.approx(float(np.sqrt(np.trace(v.position_covariance()))))
        assert terms[1][1] == pytest.approx(float(np.sqrt(np.trace(v.attitude_covariance()))))
    elif cls is gsv.Gain:
        assert terms[0][1] == pytest.approx(float(v.db_std))
    elif cls.dof == 1:
        assert terms[0][1] == pytest.approx(float(np.sqrt(v.covariance[0, 0])))
    else:
        assert len(terms) == cls.dof
    exact = cls.identity()
    assert all(s == 0.0 for _, s, _ in cls.core.uncertainty_terms(exact.params, exact.covariance))


def test_offset_time_derivative_is_named_derivative():
    o = gsv.Offset([1.0, 2.0], 0.1, derivative=[0.5, -0.5])
    assert o.derivative.shape == (2, 1)
    assert np.allclose(o.derivative[..., 0], [0.5, -0.5])
    assert not hasattr(o, "rate")  # Link.rate is a data rate; Offset has no .rate
    assert np.allclose((o @ o).derivative[..., 0], [1.0, -1.0])


# ---------------------------------------------------------------------- interpolated values
def _interp_pair(a, b, rng):
    if type(a) is gsv.Link:  # mixed flags: one-way and symmetric samples next to each other
        a = gsv.Link(a.rate, a.variance, symmetric=rng.uniform(size=a.shape) < 0.5)
        b = gsv.Link(b.rate, b.variance, symmetric=rng.uniform(size=b.shape) < 0.5)
    return a, b


def _assert_invariants(cls, params, cov=None, rate=None):
    """Re-validate through the public constructor (shape, finiteness, the type's check_params,
    PSD covariance), plus the exact invariants the tolerance of the constructor would hide."""
    v = cls.from_params(params, cov, rate)
    if cls is gsv.Transform:
        c = params[..., :3, :3]
        assert np.allclose(np.swapaxes(c, -1, -2) @ c, np.eye(3), atol=1e-12)
        assert np.allclose(np.linalg.norm(v.as_quat(), axis=-1), 1.0, atol=1e-12)
        assert np.allclose(np.linalg.det(c), 1.0, atol=1e-12)
    if cls is gsv.Link:
        assert np.all(np.isin(params[..., 1], (0.0, 1.0)))
    return v


@type_shape
@batched
@given(seed=seeds, near=near)
def test_interpolated_values_keep_the_types_invariants(cls, shape, seed, near):
    """interpolate_params, interpolate_interval and hermite_params give valid values of the
    type for every fraction s in [0, 1] (unit quaternions, Link flags 0 or 1, cost >= 0, PSD
    covariance), and reproduce the samples at s = 0 and s = 1."""
    rng = np.random.default_rng(seed)
    for (a, b), shp in cases(cls, rng, shape, near, 2):
        a, b = _interp_pair(a, b, rng)
        s = rng.uniform(0.0, 1.0, size=shp)
        dt = rng.uniform(0.1, 10.0, size=shp)
        p = cls.core.interpolate_params(a.params, b.params, s)
        w = s[..., None, None]
        cov = (1 - w) * a.covariance + w * b.covariance  # timelines blend covariances linearly
        v = _assert_invariants(cls, p, cov)
        assert v.shape == shp
        data = cls.core.interval_data(a.params, b.params)
        p2, rate = cls.core.interpolate_interval(a.params, b.params, data, s, dt)
        rate = rate() if callable(rate) else rate
        _assert_invariants(cls, p2, None, rate)
        assert np.allclose(p2, p, atol=1e-12)
        for end, want in ((0.0, a), (1.0, b)):
            pe = cls.core.interpolate_params(a.params, b.params, np.full(shp, end))
            assert np.allclose(pe, want.params, atol=1e-12)
        ra = rng.normal(size=(*shp, cls.dof))
        rb = rng.normal(size=(*shp, cls.dof))
        ph, rh = cls.core.hermite_params(a.params, b.params, ra, rb, s, dt)
        _assert_invariants(cls, ph, None, rh)


def test_link_interpolation_holds_the_earlier_sample():
    """The 0.25 symmetric flag of issue 8: a one-way and a symmetric link a quarter apart."""
    a = gsv.Link(8e3).params
    b = gsv.Link(1e6, symmetric=True).params
    s = np.array([0.0, 0.25, 0.999, 1.0])
    p = gsv.Link.core.interpolate_params(a, b, s)
    assert p.tolist() == [[8e3, 0.0]] * 3 + [[1e6, 1.0]]
    assert np.all(gsv.Link.core.interpolation_derivative(a, b, s, np.ones(4)) == 0.0)


# ---------------------------------------------------------------------- user types checked
class _WrongShape(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_params(self, a, b):
            return super().compose_params(a, b)[..., :2]

    core = _Core()


class _NaNCompose(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_params(self, a, b):
            return super().compose_params(a, b) * np.nan

    core = _Core()


class _InfInverse(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def inverse_params(self, a):
            return np.full(a.shape, np.inf)

    core = _Core()


class _NaNInverse(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def inverse_params(self, a):
            return np.full(a.shape, np.nan)  # the type says: no inverse (unknown)

    core = _Core()


class _BadIdentity(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def identity_params(self):
            return np.zeros(2)

    core = _Core()


class _NaNIdentity(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def identity_params(self):
            return np.full(3, np.nan)

    core = _Core()


class _TextCompose(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_params(self, a, b):
            return "oops"

    core = _Core()


class _BadJacobians(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_jacobians(self, a, b):
            return np.eye(2), np.eye(2)

    core = _Core()


class _Volts(gsv.Offset):
    """A built-in subclass that changes no core hook stays on the fast path."""

    __slots__ = ()
    unit = "mV"


def test_user_types_are_marked():
    for cls in (gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link, gsv.Traversability, _Volts):
        assert cls.core.user_type is False, cls
    for cls in (Pose2D, _WrongShape, _NaNCompose, _InfInverse, _BadIdentity, _BadJacobians):
        assert cls.core.user_type is True, cls


# ---------------------------------------------------------------------- cores
_HOOKS = AUTHOR_MEMBERS - {"param_shape", "dof"}
_EVERY_TYPE = [*ALL_TYPES, gsv.Traversability, _Volts, _NaNCompose]


@pytest.mark.parametrize("cls", _EVERY_TYPE, ids=lambda c: c.__name__)
def test_each_value_class_has_its_own_bound_core_and_no_hooks(cls):
    """The type-author protocol lives in ``cls.core`` (one object per value class, bound to
    it); the value class's namespace (tab completion) holds the user API only."""
    core = cls.core
    assert isinstance(core, gsv.RelationshipCore)
    assert core.relation_type is cls
    assert (cls.param_shape, cls.dof) == (core.param_shape, core.dof)
    assert not _HOOKS & set(dir(cls)), sorted(_HOOKS & set(dir(cls)))
    assert not {n for n in dir(cls) if n.startswith("_checked")}
    for hook in _HOOKS:
        assert hasattr(core, hook), hook
    # the unchecked constructor makes this class's values, read-only, sharing the arrays
    p = np.array(np.broadcast_to(core.identity_params(), (2, *cls.param_shape)))
    v = core.new(p, None)
    assert type(v) is cls and v.params is p and not p.flags.writeable
    assert v.allclose(cls.identity((2,)))
    # the internal protocol's fields (gsv.relations.ValueFields) are on every value
    for field in ("_params", "_cov", "_known", "_rate_src", "_rate", "_has_rate"):
        assert hasattr(v, field), field
    assert v._known and v._cov is None and v._rate is None and not v._has_rate
    gone = core.mark_unknown(v, np.array([False, True]))
    assert type(gone) is cls and gone.known.tolist() == [True, False]


def test_inherited_cores_are_copies_bound_to_the_subclass():
    """A subclass without its own core gets a copy of its parent's: its values are its own
    class, its reports use its own unit, the parent's core is unchanged."""
    assert _Volts.core is not gsv.Offset.core
    assert type(_Volts.core) is type(gsv.Offset.core)
    assert gsv.Offset.core.relation_type is gsv.Offset
    assert type(_Volts(1.0) @ _Volts(2.0)) is _Volts
    assert type(_Volts(1.0).inv()) is _Volts and type(_Volts.identity()) is _Volts
    assert _Volts.core.uncertainty_terms(np.zeros(1), np.eye(1) * 4.0) == [("value", 2.0, "mV")]
    assert gsv.Offset.core.uncertainty_terms(np.zeros(1), np.eye(1))[0][2] == "V"


def test_a_core_object_shared_by_two_classes_is_copied():
    shared = type(Pose2D.core)()

    class A(gsv.Relationship):
        core = shared
        __slots__ = ()

    class B(gsv.Relationship):
        core = shared
        __slots__ = ()

    assert A.core.relation_type is A and B.core.relation_type is B
    assert type(A.core.new(np.zeros(3), None)) is A
    assert type(B.core.new(np.zeros(3), None)) is B


def test_user_cores_are_checked_and_builtin_cores_are_not():
    """Built-in cores expose the hooks themselves as the checked_* names (no check layer);
    a user core's checked_* validate."""
    core = gsv.Transform.core
    assert core.checked_compose == core.compose_params
    assert core.checked_inverse_jacobian == core.inverse_jacobian
    assert _NaNCompose.core.checked_compose != _NaNCompose.core.compose_params
    with pytest.raises(gsv.CallbackError, match=r"_NaNCompose\.compose_params\(\) returned NaN"):
        _NaNCompose.core.checked_compose(np.zeros(3), np.ones(3))


_INTERNALS = (r"\._new\(|\._mark_unknown\(|\._checked_(?:identity|compose|inverse)\w*\("
              r"|\._require_finite\(|\._user_type{b}|\._param_bound{b}")
_HOOK_ON_CLASS = (
    r"{lb}(?:cls|rt|kind|relation_type|(?:gsv\.)?(?:Transform|Offset|Gain|Link|"
    r"Traversability|Relationship))\.(?:" + "|".join(sorted(_HOOKS, key=len, reverse=True))
    + r"){b}"
)
_VALUE_INTERNALS = re.compile(_INTERNALS.format(b=r"\b"))
_HOOK_ON_VALUE_CLASS = re.compile(_HOOK_ON_CLASS.format(lb=r"(?<![\w.])", b=r"\b"))
#: The same patterns without their look-arounds (\b, the look-behind), over a whole file: every
#: match of the two above in code with strings and comments blanked is a run of unblanked
#: characters, so it matches this one in the raw text. Files without such a match need no
#: tokenizing (55 of 56 files today: tokenizing them all took ~1 s).
_ANYWHERE = re.compile(_INTERNALS.format(b="") + "|" + _HOOK_ON_CLASS.format(lb="", b=""))


def _code_only(text):
    """``text`` with string literals and comments blanked (line numbers kept)."""
    lines = text.splitlines(keepends=True)
    for tok in tokenize.generate_tokens(io.StringIO(text).readline):
        if tok.type not in (tokenize.STRING, tokenize.COMMENT):
            continue
        (r0, c0), (r1, c1) = tok.start, tok.end
        for r in range(r0, r1 + 1):
            ln = lines[r - 1]
            a = c0 if r == r0 else 0
            b = c1 if r == r1 else len(ln.rstrip("\n"))
            lines[r - 1] = ln[:a] + " " * (b - a) + ln[b:]
    return "".join(lines)


def test_no_layer_reaches_into_values_past_the_core():
    """Above ``gsv.relations`` every access to a type's algebra goes through ``R.core`` (hooks,
    ``new``, ``mark_unknown``, ``checked_*``) and the ``ValueFields`` fields."""
    from pathlib import Path

    root = Path(gsv.__file__).parent
    bad = []
    for path in sorted(root.rglob("*.py")):
        if "relations" in path.relative_to(root).parts:
            continue
        text = path.read_text(encoding="utf-8")
        if not _ANYWHERE.search(text):
            continue
        for k, line in enumerate(_code_only(text).splitlines(), 1):
            if _VALUE_INTERNALS.search(line) or _HOOK_ON_VALUE_CLASS.search(line):
                bad.append(f"{path.relative_to(root)}:{k}: {line.strip()}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@pytest.mark.parametrize(
    "cls,call,match",
    [
        (_WrongShape, lambda a, b: a @ b, "_WrongShape.compose_params() returned shape"),
        (_NaNCompose, lambda a, b: a @ b, "_NaNCompose.compose_params() returned NaN"),
        (_TextCompose, lambda a, b: a @ b, "must return an array of numbers"),
        (_InfInverse, lambda a, b: a.inv(), "_InfInverse.inverse_params() returned inf"),
        (_BadJacobians, lambda a, b: a @ b, "_BadJacobians.compose_jacobians() returned shape"),
        (_BadIdentity, lambda a, b: type(a).identity(a.shape), "identity_params() returned shape"),
        (_NaNIdentity, lambda a, b: type(a).identity(a.shape), "identity must be known"),
        (_WrongShape, lambda a, b: type(a).core.checked_compose(a.params, b.params),
         "returned shape"),
    ],
    ids=lambda x: x.__name__ if isinstance(x, type) else None,
)
def test_user_type_results_are_validated(cls, call, match, shape):
    rng = np.random.default_rng(5)
    a = cls(rng.normal(size=(*shape, 3)), np.eye(3) * 0.01)
    b = cls(rng.normal(size=(*shape, 3)))
    with pytest.raises(gsv.CallbackError, match=re.escape(match)):
        call(a, b)


def test_user_type_nan_inverse_means_unknown():
    a = _NaNInverse([1.0, 2.0, 0.3], np.eye(3) * 0.01)
    inv = a.inv()
    assert not inv.is_known and np.all(np.isnan(inv.covariance))
    assert not (inv @ a).is_known  # unknown composed with known: unknown, not an error


# ---------------------------------------------------------------------- non-finite results
def _huge(cls, shape, where):
    """A batch of finite values of ``cls`` whose composition with itself overflows at batch
    index ``where`` only (its parameters there are near the float range)."""
    rng = np.random.default_rng(21)
    v = make(cls, rng, shape, cov=False)
    p = np.array(v.params)
    if cls is gsv.Transform:  # no rotation there, so the translations add
        p[where] = np.eye(4)
        p[where + (0, 3)] = 1e308
    elif cls is Pose2D:
        p[where] = [1e308, 0.0, 0.0]
    elif cls is gsv.Gain:
        p[where + (0,)] = 0.9 * gsv.Gain.core.param_bound
    else:  # Offset, Traversability, Pose2D: the first parameter adds under composition
        p[where + (0,)] = 1e308
    return cls.from_params(p)


OVERFLOW_TYPES = [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Traversability, Pose2D]


@pytest.mark.parametrize("cls", OVERFLOW_TYPES, ids=_ids)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_overflow_is_an_error_never_a_known_inf(cls, shape):
    """Composition overflow: an error naming the operation (a user type's hook: CallbackError),
    never inf reported as known. Link cannot overflow (its composition is a minimum)."""
    where = tuple(s - 1 for s in shape)
    big = _huge(cls, shape, where)
    with pytest.raises((gsv.NonFiniteError, gsv.CallbackError), match="finite") as info:
        big @ big
    assert isinstance(info.value, ValueError)
    # elsewhere in the batch, and with unknown operands, nothing is raised
    if shape:
        ok = np.ones(shape, dtype=bool)
        ok[where] = False
        assert np.all(np.isfinite((big[ok] @ big[ok]).params))
    u = cls.unknown(shape)
    assert not np.any((big @ u).known)


@pytest.mark.parametrize("cls", [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link,
                                 gsv.Traversability], ids=_ids)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_covariance_overflow_is_an_error(cls, shape):
    rng = np.random.default_rng(22)
    v = make(cls, rng, shape, cov=False)
    huge = np.broadcast_to(np.eye(cls.dof) * 7e307, (*shape, cls.dof, cls.dof))
    if cls is gsv.Link:  # the bottleneck takes one variance: no sum to overflow
        w = v.with_covariance(huge)
        assert np.all(np.isfinite((w @ w).covariance))
        return
    if cls is gsv.Transform:  # Ad(T) Σ Ad(T)ᵀ with a far translation overflows
        p = np.array(v.params)
        p[..., 0, 3] = 1e200
        v = gsv.Transform.from_params(p)
        huge = huge * 1e-108
    w = v.with_covariance(huge)
    with pytest.raises(gsv.NonFiniteError, match="covariance is not finite"):
        w @ w @ w


def test_inverse_overflow_and_require_finite_hook():
    # values at the edge of the float range are valid and build without numpy warnings
    assert gsv.Transform.identity().with_covariance(np.eye(6) * 1.7e308).has_covariance
    assert float(gsv.Offset(1e308, 1.7e308).variance) == 1.7e308
    t = gsv.Transform.from_components([1e200, 0.0, 0.0], covariance=np.eye(6) * 1e200)
    with pytest.raises(gsv.NonFiniteError, match=r"Transform.inv\(\) overflowed"):
        t.inv()
    ok = gsv.Offset(1.0)
    gsv.Offset.core.require_finite(np.array([2.0]), None, ok, ok)  # finite: no error
    with pytest.raises(gsv.NonFiniteError, match="derivation A→B"):
        gsv.Offset.core.require_finite(np.array([np.inf]), None, ok, ok, op="derivation A→B")
    # NaN from an unknown operand is unknown, not an error
    gsv.Offset.core.require_finite(np.array([np.nan]), None, ok, gsv.Offset.unknown())


# ---------------------------------------------------------------------- indexing batches
@pytest.mark.parametrize("cls", AXIOM_TYPES, ids=_ids)
def test_indexing_selects_batch_axes_only(cls):
    rng = np.random.default_rng(23)
    v = make(cls, rng, (3, 2))
    k = len(cls.param_shape)
    for index, batch in ((0, (2,)), ((1, 1), ()), ((..., 0), (3,)), (slice(1, None), (2, 2)),
                         ((None, 0), (1, 2)), (np.array([True, False, True]), (2, 2))):
        w = v[index]
        assert w.shape == batch, index
        full = np.arange(6).reshape(3, 2)[index]
        flat = v.params.reshape((6, *cls.param_shape))
        assert np.array_equal(w.params, flat[full]), index
        assert np.array_equal(w.covariance, v.covariance.reshape(6, cls.dof, cls.dof)[full])
    assert len(list(v)) == 3 and all(x.shape == (2,) for x in v)  # iteration stops
    with pytest.raises(gsv.InvalidArgumentError) as info:
        v[(0, 0) + (0,) * k]
    assert isinstance(info.value, IndexError)
