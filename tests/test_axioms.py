"""The algebraic laws, for every relationship type and batch shape (), (1,) and (3, 2)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import ALL_TYPES, BATCH_SHAPES, GROUP_TYPES, MAKERS
from hypothesis import given
from hypothesis import strategies as st

import gsv
from gsv.relations._base import _numeric_jacobian

seeds = st.integers(min_value=0, max_value=2**32 - 1)

type_shape = pytest.mark.parametrize(
    "cls,shape",
    [(c, s) for c in ALL_TYPES for s in BATCH_SHAPES],
    ids=lambda x: x.__name__ if isinstance(x, type) else str(x),
)
group_shape = pytest.mark.parametrize(
    "cls,shape",
    [(c, s) for c in GROUP_TYPES for s in BATCH_SHAPES],
    ids=lambda x: x.__name__ if isinstance(x, type) else str(x),
)


def make(cls, rng, shape, cov=True):
    return MAKERS[cls](rng, shape, cov=cov)


@type_shape
@given(seed=seeds)
def test_closure(cls, shape, seed):
    rng = np.random.default_rng(seed)
    a, b = make(cls, rng, shape), make(cls, rng, shape)
    c = a @ b
    assert type(c) is cls
    assert c.shape == shape
    assert c.covariance.shape == (*shape, cls.dof, cls.dof)
    # The result satisfies the type's invariants: re-validating it through the public path passes.
    again = cls.from_params(c.params, c.covariance)
    assert again.allclose(c, atol=1e-9)
    assert type(a.inv()) is cls and a.inv().shape == shape


@type_shape
@given(seed=seeds)
def test_identity(cls, shape, seed):
    rng = np.random.default_rng(seed)
    a = make(cls, rng, shape)
    ident = cls.identity()
    assert (ident @ a).allclose(a, atol=1e-9)
    assert (a @ ident).allclose(a, atol=1e-9)
    assert cls.identity(shape).shape == shape
    assert not cls.identity().has_covariance


@group_shape
@given(seed=seeds)
def test_inverse_group(cls, shape, seed):
    rng = np.random.default_rng(seed)
    a = make(cls, rng, shape, cov=False)
    assert (a @ a.inv()).allclose(cls.identity(shape), atol=1e-10)
    assert (a.inv() @ a).allclose(cls.identity(shape), atol=1e-10)


@type_shape
@given(seed=seeds)
def test_inverse_laws(cls, shape, seed):
    rng = np.random.default_rng(seed)
    a, b = make(cls, rng, shape), make(cls, rng, shape)
    assert a.inv().inv().allclose(a, atol=1e-9)
    assert (a @ b).inv().allclose(b.inv() @ a.inv(), atol=1e-8)


@type_shape
@given(seed=seeds)
def test_associativity(cls, shape, seed):
    rng = np.random.default_rng(seed)
    a, b, c = (make(cls, rng, shape) for _ in range(3))
    left = (a @ b) @ c
    right = a @ (b @ c)
    assert np.allclose(left.params, right.params, atol=1e-10)
    assert np.allclose(left.covariance, right.covariance, atol=1e-7)


@type_shape
@given(seed=seeds)
def test_compose_covariance_against_numeric_jacobian(cls, shape, seed):
    """Σ(a@b) = Ja Σa Jaᵀ + Jb Σb Jbᵀ with Ja, Jb from central differences in the type's chart."""
    rng = np.random.default_rng(seed)
    a, b = make(cls, rng, shape), make(cls, rng, shape)
    ja = _numeric_jacobian(cls, cls.compose_params, a.params, b.params)
    jb = _numeric_jacobian(cls, lambda x, y: cls.compose_params(y, x), b.params, a.params)
    expected = ja @ a.covariance @ np.swapaxes(ja, -1, -2) + jb @ b.covariance @ np.swapaxes(
        jb, -1, -2
    )
    assert np.allclose((a @ b).covariance, expected, atol=1e-7)
    ji = _numeric_jacobian(cls, cls.inverse_params, a.params)
    assert np.allclose(a.inv().covariance, ji @ a.covariance @ np.swapaxes(ji, -1, -2), atol=1e-7)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@given(seed=seeds)
def test_transform_exp_log(shape, seed):
    rng = np.random.default_rng(seed)
    t = make(gsv.Transform, rng, shape)
    assert gsv.Transform.exp(t.log()).allclose(t.with_covariance(None), atol=1e-10)
    xi = rng.normal(size=(*shape, 6)) * 0.5
    assert np.allclose(gsv.Transform.exp(xi).log(), xi, atol=1e-10)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@given(seed=seeds)
def test_transform_near_identity(shape, seed):
    """Tiny rotations (1e-4 rad) exercise the small-angle series of exp, log and Jacobians."""
    from helpers import random_transform

    rng = np.random.default_rng(seed)
    a = random_transform(rng, shape, near_identity=True)
    b = random_transform(rng, shape, near_identity=True)
    assert np.allclose(gsv.Transform.exp(a.log()).params, a.params, atol=1e-12)
    num = _numeric_jacobian(gsv.Transform, gsv.Transform.inverse_params, a.params)
    assert np.allclose(num, gsv.Transform.inverse_jacobian(a.params), atol=1e-7)
    assert (a @ b).inv().allclose(b.inv() @ a.inv(), atol=1e-9)


def test_analytic_jacobians_match_numeric_fallback():
    """Built-in analytic Jacobians agree with the base class's numeric fallback."""
    rng = np.random.default_rng(7)
    for cls in (gsv.Transform, gsv.Offset, gsv.Link):
        a, b = make(cls, rng, (4,)), make(cls, rng, (4,))
        ja, jb = cls.compose_jacobians(a.params, b.params)
        na, nb = gsv.Relationship.compose_jacobians.__func__(cls, a.params, b.params)
        assert np.allclose(ja, na, atol=1e-7), cls
        assert np.allclose(jb, nb, atol=1e-7), cls
        ji = cls.inverse_jacobian(a.params)
        ni = gsv.Relationship.inverse_jacobian.__func__(cls, a.params)
        assert np.allclose(ji, ni, atol=1e-7), cls


def test_transform_inverse_jacobian_sign():
    """Σ(T⁻¹) = Ad(T⁻¹) Σ Ad(T⁻¹)ᵀ and the Jacobian is -Ad(T⁻¹) (CONVENTIONS.md)."""
    rng = np.random.default_rng(3)
    t = make(gsv.Transform, rng, ())
    ad = t.inv().adjoint()
    assert np.allclose(gsv.Transform.inverse_jacobian(t.params), -ad)
    assert np.allclose(t.inv().covariance, ad @ t.covariance @ ad.T)


def test_unknown_propagates():
    for cls in ALL_TYPES:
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


def test_foreign_operands_not_implemented():
    with pytest.raises(TypeError):
        gsv.Transform.identity() @ gsv.Offset(1.0)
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
    u = cls.default_utility(v)
    assert np.shape(u) == shape
    if cls is gsv.Link:
        expected = v.rate
    elif cls is gsv.Traversability:
        expected = -v.cost
    else:
        expected = -np.trace(v.covariance, axis1=-2, axis2=-1)
    assert np.allclose(u, expected, rtol=1e-15, atol=0)
    assert np.all(cls.default_utility(cls.unknown(shape)) == -np.inf)
    assert isinstance(cls.default_utility_doc, str) and cls.default_utility_doc


def test_link_prefers_the_fast_relay_over_an_exact_slow_direct_link():
    direct = gsv.Link(8e3, symmetric=True)
    relay = gsv.Link(1e6, symmetric=True) @ gsv.Link(2e6, symmetric=True)
    assert gsv.Link.default_utility(relay) > gsv.Link.default_utility(direct)
    cheap = gsv.Traversability(3.0) @ gsv.Traversability(4.0)
    assert gsv.Traversability.default_utility(cheap) > gsv.Traversability.default_utility(
        gsv.Traversability(9.0)
    )


def test_default_interpolation_per_type():
    assert gsv.Link.default_interpolation == "hold"
    for cls in (gsv.Transform, gsv.Offset, gsv.Gain, gsv.Traversability, gsv.Relationship):
        assert cls.default_interpolation == "linear"


@pytest.mark.parametrize("cls", [*ALL_TYPES, gsv.Traversability], ids=lambda c: c.__name__)
def test_uncertainty_terms_in_the_types_units(cls):
    rng = np.random.default_rng(14)
    v = _value_of(cls, rng, ())
    terms = cls.uncertainty_terms(v.params, v.covariance)
    assert all(isinstance(q, str) and isinstance(s, float) and isinstance(u, str)
               for q, s, u in terms)
    units = {gsv.Transform: ["m", "rad"], gsv.Offset: ["V"], gsv.Gain: ["dB"],
             gsv.Link: ["bit/s"], gsv.Traversability: [""]}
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
    assert all(s == 0.0 for _, s, _ in cls.uncertainty_terms(exact.params, exact.covariance))


def test_offset_time_derivative_is_named_derivative():
    o = gsv.Offset([1.0, 2.0], 0.1, derivative=[0.5, -0.5])
    assert o.derivative.shape == (2, 1)
    assert np.allclose(o.derivative[..., 0], [0.5, -0.5])
    assert not hasattr(o, "rate")  # Link.rate is a data rate; Offset has no .rate
    assert np.allclose((o @ o).derivative[..., 0], [1.0, -1.0])
