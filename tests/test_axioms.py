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
