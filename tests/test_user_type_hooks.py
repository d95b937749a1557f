"""What gsv does with a user relationship type whose core misbehaves, or is declared wrongly.

The docs promise that gsv checks what a user type's core returns and raises
``gsv.CallbackError`` naming the type and the hook. These tests pin the escapes a review found:
hooks that do not broadcast over batch axes (the numeric Jacobians call them with one more axis),
non-finite Jacobians, a wrong ``difference()``, hooks that write to their inputs, and class
attributes declared wrongly (refused when the class is created, before anything is bound). Each
refused call changes nothing. Last, the bottleneck law of ``gsv.Link`` on exact ties of rates.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from pose2d import Pose2D

import gsv
from gsv.relations._scalar import AdditiveScalar


def _core(name: str = "PlaneCore", shape: tuple[int, ...] = (2,), dof: int = 2,
          **hooks: Callable[..., Any]) -> type[gsv.RelationshipCore]:
    """An additive core (identity 0, @ adds, .inv() negates) with some hooks replaced."""
    body: dict[str, Any] = {
        "param_shape": shape,
        "dof": dof,
        "identity_params": lambda self: np.zeros(shape),
        "compose_params": lambda self, a, b: a + b,
        "inverse_params": lambda self, a: -a,
    }
    body.update(hooks)
    return type(name, (gsv.RelationshipCore,), body)


def _type(name: str = "Plane", **hooks: Callable[..., Any]) -> type[gsv.Relationship]:
    core = _core(name + "Core", **hooks)()
    return type(name, (gsv.Relationship,), {"core": core, "__slots__": ()})


def _snapshot(*values: gsv.Relationship) -> list[tuple[bytes, bytes]]:
    return [(v.params.tobytes(), v.covariance.tobytes()) for v in values]


# ---------------------------------------------------------------------- 1. batch axes
def _one_value_compose(self: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[0] + b[0], a[1] + b[1]])  # indexes the batch axis: not batched


def test_an_unbatched_compose_works_for_plain_values():
    Plane = _type(compose_params=_one_value_compose)
    assert (Plane([1.0, 2.0]) @ Plane([3.0, 4.0])).params.tolist() == [4.0, 6.0]


@pytest.mark.parametrize("with_cov", ["left", "right", "both"])
def test_an_unbatched_compose_under_the_numeric_jacobian_is_a_callback_error(with_cov):
    """Once a covariance is present, the numeric Jacobians call compose_params with a batch
    axis of perturbations: a raw IndexError before; now the hook and the rule are named."""
    Plane = _type(compose_params=_one_value_compose)
    cov = np.eye(2) * 0.01
    a = Plane([1.0, 2.0], cov if with_cov in ("left", "both") else None)
    b = Plane([3.0, 4.0], cov if with_cov in ("right", "both") else None)
    before = _snapshot(a, b)
    with pytest.raises(gsv.CallbackError) as info:
        a @ b
    msg = str(info.value)
    assert "Plane.compose_params() raised IndexError" in msg
    assert "must accept and broadcast over leading batch axes ('...'" in msg
    assert "a[..., 0], not a[0]" in msg
    assert _snapshot(a, b) == before


def test_an_unbatched_compose_on_a_batch_names_the_batch_axes():
    Plane = _type(compose_params=_one_value_compose)
    a = Plane(np.ones((3, 2)))
    with pytest.raises(gsv.CallbackError,
                       match=re.escape("Plane.compose_params() returned shape (2, 2); expected "
                                       "(3, 2)") + ".*broadcast over leading batch axes"):
        a @ a


def test_an_unbatched_inverse_under_the_numeric_jacobian_is_a_callback_error():
    def inverse(self: Any, a: np.ndarray) -> np.ndarray:
        return -np.array([a[0, 0], a[0, 1]]) if a.ndim == 2 else -a  # drops the extra axis

    Plane = _type(inverse_params=inverse)
    a = Plane([1.0, 2.0], np.eye(2))
    with pytest.raises(gsv.CallbackError,
                       match=re.escape("Plane.inverse_params() returned shape (2,) inside gsv's "
                                       "numeric Jacobian; expected (2, 2)")):
        a.inv()


def test_a_user_jacobian_hook_that_raises_is_named():
    def jacobians(self: Any, a: np.ndarray, b: np.ndarray) -> Any:
        return np.eye(2)[a.shape[0]], np.eye(2)  # IndexError for the batch of 3

    Plane = _type(compose_jacobians=jacobians)
    a = Plane(np.ones((3, 2)), np.eye(2))
    with pytest.raises(gsv.CallbackError, match=re.escape(
            "Plane.compose_jacobians() raised IndexError")):
        a @ a


def test_batched_user_hooks_still_compose_with_covariance():
    """The checks cost nothing on hooks that broadcast (Pose2D, the documented example)."""
    rng = np.random.default_rng(3)
    a = Pose2D(rng.normal(size=(4, 3)), np.eye(3) * 0.01)
    b = Pose2D(rng.normal(size=(4, 3)), np.eye(3) * 0.02)
    c = a @ b
    assert c.covariance.shape == (4, 3, 3) and np.all(np.isfinite(c.covariance))
    assert a.inv().covariance.shape == (4, 3, 3)


# ---------------------------------------------------------------------- 2. class declarations
def _declare(core: gsv.RelationshipCore, name: str = "Plane") -> type:
    return type(name, (gsv.Relationship,), {"core": core, "__slots__": ()})


@pytest.mark.parametrize(
    "shape,dof,error,match",
    [
        (3, 3, gsv.ArgumentTypeError,
         "param_shape must be a tuple of positive integers, the shape of one value's "
         "parameters (e.g. (3,) or (4, 4)); got int 3: write param_shape = (3,)"),
        ([3], 3, gsv.ArgumentTypeError, "param_shape must be a tuple of positive integers"),
        ((3.0,), 3, gsv.ArgumentTypeError, "param_shape must be a tuple of positive integers"),
        ((0,), 1, gsv.InvalidArgumentError, "param_shape must be a tuple of positive integers"),
        ((3,), 0, gsv.InvalidArgumentError,
         "dof must be >= 1, the dimension of the tangent space the covariance lives in"),
        ((3,), -1, gsv.InvalidArgumentError, "dof must be >= 1"),
        ((3,), 3.0, gsv.ArgumentTypeError, "dof must be an integer"),
        ((3,), True, gsv.ArgumentTypeError, "dof must be an integer"),
    ],
    ids=["int shape", "list shape", "float entry", "zero entry", "dof 0", "dof negative",
         "dof float", "dof bool"],
)
def test_bad_class_attributes_are_refused_when_the_class_is_created(shape, dof, error, match):
    """Raw TypeError at first construction (param_shape = 3), or a covariance "expected shape
    (..., 0, 0)" later (a forgotten dof) before; now the class statement itself is refused,
    and the core object is left unbound."""
    core = _core("PlaneCore", (3,), 3)()
    type(core).param_shape = shape
    type(core).dof = dof
    with pytest.raises(error, match=re.escape("Plane's core PlaneCore: " + match)):
        _declare(core)
    assert "relation_type" not in vars(core)  # nothing bound


def test_a_forgotten_dof_says_what_to_declare():
    class PlaneCore(gsv.RelationshipCore):
        param_shape = (3,)

        def identity_params(self):
            return np.zeros(3)

        def compose_params(self, a, b):
            return a + b

        def inverse_params(self, a):
            return -a

    with pytest.raises(gsv.InvalidArgumentError, match=re.escape(
            "got 0. Declare it on the core, e.g. dof = 3 for param_shape (3,)")):
        class Plane(gsv.Relationship):
            core = PlaneCore()


def test_a_value_class_without_a_core_is_refused_when_created():
    """It was accepted and made values of batch shape (1,) from one number."""
    with pytest.raises(gsv.ArgumentTypeError) as info:
        class Bare(gsv.Relationship):
            __slots__ = ()
    msg = str(info.value)
    assert msg.startswith("Bare does not define identity_params(), compose_params() or "
                          "inverse_params(): it declares no core.")
    assert "core = BareCore()" in msg and "subclass of gsv.RelationshipCore" in msg

    with pytest.raises(gsv.ArgumentTypeError, match="its core is a bare gsv.RelationshipCore"):
        _declare(gsv.RelationshipCore(), "Bare")


def test_a_core_missing_a_required_hook_is_refused_when_created():
    class HalfCore(gsv.RelationshipCore):
        param_shape = (1,)
        dof = 1

        def identity_params(self):
            return np.zeros(1)

        def compose_params(self, a, b):
            return a + b

    with pytest.raises(gsv.ArgumentTypeError, match=re.escape(
            "Half's core HalfCore does not define inverse_params(), part of the core every "
            "relationship type supplies")):
        _declare(HalfCore(), "Half")


@pytest.mark.parametrize("cls", [gsv.Transform, gsv.Offset, gsv.Gain, gsv.Link,
                                 gsv.Traversability, AdditiveScalar, Pose2D],
                         ids=lambda c: c.__name__)
def test_built_in_and_intermediate_types_keep_working(cls):
    """gsv's own types, its intermediate AdditiveScalar and subclasses without their own core
    (which inherit a copy of the parent's) are still declared and bound."""
    sub = type("Sub" + cls.__name__, (cls,), {"__slots__": ()})
    assert sub.core.relation_type is sub and type(sub.core) is type(cls.core)
    assert (sub.param_shape, sub.dof) == (cls.param_shape, cls.dof)
    assert type(sub.identity((2,))) is sub
    assert cls.core.user_type is (cls is Pose2D)


# ---------------------------------------------------------------------- 3. Jacobians
def _nan_jacobians(self: Any, a: np.ndarray, b: np.ndarray) -> Any:
    return np.full((2, 2), np.nan), np.eye(2)


def _nan_inverse_jacobian(self: Any, a: np.ndarray) -> Any:
    return np.full(a.shape[:-1] + (2, 2), np.nan)


@pytest.mark.parametrize("shape", [(), (1,), (3, 2)], ids=str)
def test_a_nan_user_compose_jacobian_is_a_callback_error_not_an_overflow(shape):
    Plane = _type(compose_jacobians=_nan_jacobians)
    a = Plane(np.ones(shape + (2,)), np.eye(2) * 0.5)
    b = Plane(np.ones(shape + (2,)))
    before = _snapshot(a, b)
    with pytest.raises(gsv.CallbackError) as info:
        a @ b
    msg = str(info.value)
    assert msg.startswith("Plane.compose_jacobians() returned NaN or inf for finite operands")
    assert "overflow" not in msg and "rescale" not in msg
    assert _snapshot(a, b) == before


def test_a_nan_user_inverse_jacobian_is_a_callback_error_not_an_overflow():
    Plane = _type(inverse_jacobian=_nan_inverse_jacobian)
    a = Plane(np.ones((3, 2)), np.eye(2) * 0.5)
    with pytest.raises(gsv.CallbackError, match=re.escape(
            "Plane.inverse_jacobian() returned NaN or inf for a finite value whose inverse is "
            "known (first at batch index (0,))")):
        a.inv()
    with pytest.raises(gsv.CallbackError, match=re.escape("Plane.inverse_jacobian()")):
        a.with_derivative(np.ones(2)).inv()  # a rate alone takes the Jacobian too


def test_nan_jacobians_where_a_value_is_unknown_are_not_errors():
    """NaN where an operand is unknown, or where the inverse is unknown, is the type's word:
    the result is unknown there."""
    Plane = _type(compose_jacobians=_nan_jacobians)
    a = Plane([1.0, 2.0], np.eye(2))
    assert not (a @ Plane.unknown()).is_known

    def inverse(self: Any, a: np.ndarray) -> np.ndarray:
        return np.full(a.shape, np.nan)  # no inverse at all

    OneWay = _type("OneWay", inverse_params=inverse, inverse_jacobian=_nan_inverse_jacobian)
    assert not OneWay([1.0, 2.0], np.eye(2)).inv().is_known


def test_a_numeric_jacobian_through_a_nan_compose_names_the_differentiated_hook():
    def compose(self: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        # finite at whole numbers only: the central differences step off them into NaN
        return np.where(np.abs(a - np.round(a)) > 1e-9, np.nan, a + b)

    Plane = _type(compose_params=compose)
    a = Plane([1.0, 2.0], np.eye(2))
    with pytest.raises(gsv.CallbackError, match=re.escape(
            "Plane.compose_jacobians() (gsv's central differences of Plane.compose_params()) "
            "returned NaN or inf for finite operands")):
        a @ Plane([0.0, 0.0])


def test_a_difference_of_the_wrong_shape_is_a_callback_error():
    """A raw numpy AxisError inside the numeric Jacobian before."""
    def difference(self: Any, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return (q - p)[..., 0]  # forgot the tangent axis

    Plane = _type(difference=difference)
    a = Plane([1.0, 2.0], np.eye(2))
    before = _snapshot(a)
    with pytest.raises(gsv.CallbackError, match=re.escape(
            "Plane.difference() returned shape (2,) inside gsv's numeric Jacobian; expected "
            "(2, 2)")):
        a @ a
    with pytest.raises(gsv.CallbackError, match=re.escape("Plane.difference() returned shape")):
        a.inv()
    assert _snapshot(a) == before


def test_a_difference_that_hides_the_wrong_shape_in_a_batch_is_a_callback_error():
    """With a batch of two the wrong shape would have broadcast into a wrong Jacobian."""
    def difference(self: Any, p: np.ndarray, q: np.ndarray) -> np.ndarray:
        return np.sum(q - p, axis=-2)

    Plane = _type(difference=difference)
    a = Plane(np.ones((2, 2)), np.eye(2))
    with pytest.raises(gsv.CallbackError, match=re.escape("Plane.difference() returned shape")):
        a @ a


def test_a_perturb_that_raises_or_has_the_wrong_shape_is_named():
    def perturb_flat(self: Any, p: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return (p + delta)[..., 0, :]  # drops the perturbations' axis

    def perturb_index(self: Any, p: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return p + delta[:, 5]

    for hook, match in ((perturb_flat, "Plane.perturb() returned shape (2,) inside gsv's "
                         "numeric Jacobian; expected (2, 2)"),
                        (perturb_index, "Plane.perturb() raised IndexError")):
        Plane = _type(perturb=hook)
        with pytest.raises(gsv.CallbackError, match=re.escape(match)):
            Plane([1.0, 2.0], np.eye(2)) @ Plane([1.0, 2.0])


# ---------------------------------------------------------------------- 4. inputs modified
def _compose_in_place(self: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a += b
    return a


def _inverse_in_place(self: Any, a: np.ndarray) -> np.ndarray:
    a *= -1.0
    return a


@pytest.mark.parametrize("cov", [None, np.eye(2)], ids=["plain", "with covariance"])
def test_a_hook_modifying_its_inputs_is_a_callback_error(cov):
    """A raw numpy "output array is read-only" ValueError before."""
    Plane = _type(compose_params=_compose_in_place, inverse_params=_inverse_in_place)
    a, b = Plane([1.0, 2.0], cov), Plane([3.0, 4.0])
    before = _snapshot(a, b)
    with pytest.raises(gsv.CallbackError) as info:
        a @ b
    msg = str(info.value)
    assert msg.startswith("Plane.compose_params() modified one of its input arrays in place")
    assert "hooks must not modify their inputs" in msg and "return new arrays" in msg
    with pytest.raises(gsv.CallbackError, match=re.escape(
            "Plane.inverse_params() modified one of its input arrays in place")):
        a.inv()
    assert _snapshot(a, b) == before


# ---------------------------------------------------------------------- 5. Link ties
def test_the_reported_link_tie():
    x = gsv.Link(5e6, std=1e5, symmetric=True)
    y = gsv.Link(5e6, std=1e6, symmetric=True)
    assert float((x @ y).inv().variance) == float((y.inv() @ x.inv()).variance) == 1e12
    assert float((x @ y).variance) == float((y @ x).variance) == 1e12


rates = st.sampled_from([0.0, 1e3, 5e6, 5e6, 5e6, 2e7])  # ties are common
stds = st.sampled_from([0.0, 1.0, 1e5, 1e6])


@given(r=st.tuples(rates, rates, rates), s=st.tuples(stds, stds, stds))
def test_link_variance_law_on_ties(r, s):
    """(x @ y).inv() == y.inv() @ x.inv() on rate and variance, for any operand order, ties
    included; at a tie the larger variance (conservative), and @ stays associative."""
    x, y, z = (gsv.Link(ri, std=si, symmetric=True) for ri, si in zip(r, s, strict=True))
    left, right = (x @ y).inv(), y.inv() @ x.inv()
    assert float(left.rate) == float(right.rate) == min(r[0], r[1])
    assert float(left.variance) == float(right.variance)
    assert float((x @ y).variance) == float((y @ x).variance)
    tied = [si**2 for ri, si in zip(r[:2], s[:2], strict=True) if ri == min(r[:2])]
    assert float((x @ y).variance) == max(tied)
    assert float(((x @ y) @ z).variance) == float((x @ (y @ z)).variance)
    assert float(((x @ y) @ z).variance) == float((z @ (y @ x)).variance)


def test_link_ties_in_a_batch_and_with_rates():
    """Batched: each tie decides on its own; the time derivative follows the chosen link (on
    a tie of variances too, the one whose rate falls faster)."""
    x = gsv.Link([5e6, 5e6, 1e6, 5e6], std=[1e5, 1e6, 1e6, 1e3], symmetric=True)
    y = gsv.Link([5e6, 5e6, 5e6, 5e6], std=[1e6, 1e5, 1e5, 1e3], symmetric=True)
    assert (x @ y).variance.tolist() == (y @ x).variance.tolist() == [1e12, 1e12, 1e12, 1e6]
    xd = x.with_derivative(np.array([[1.0], [2.0], [3.0], [-4.0]]))
    yd = y.with_derivative(np.array([[10.0], [20.0], [30.0], [40.0]]))
    assert (xd @ yd).derivative[..., 0].tolist() == (yd @ xd).derivative[..., 0].tolist()
    assert (xd @ yd).derivative[..., 0].tolist() == [10.0, 2.0, 3.0, -4.0]
    assert ((xd @ yd).inv().derivative == (yd.inv() @ xd.inv()).derivative).all()


def test_tied_link_variance_is_conservative_against_monte_carlo():
    """The chosen variance (the larger one) bounds the variance of the minimum of two tied
    Gaussian rates, which is (1 - 1/pi) times the mean of their variances."""
    rng = np.random.default_rng(11)
    sx, sy = 1e5, 1e6
    samples = np.minimum(rng.normal(5e6, sx, 200_000), rng.normal(5e6, sy, 200_000))
    exact = (1 - 1 / np.pi) * (sx**2 + sy**2) / 2
    assert np.var(samples) == pytest.approx(exact, rel=0.02)
    x = gsv.Link(5e6, std=sx, symmetric=True)
    y = gsv.Link(5e6, std=sy, symmetric=True)
    assert float((x @ y).variance) >= np.var(samples)


def _nan_interpolation(self, a, b, s):
    return np.full(np.broadcast_shapes(a.shape, s.shape + (1,)), np.nan)


@pytest.mark.parametrize("t", [0.5, np.array([0.2, 0.5])], ids=["one time", "two times"])
def test_an_interpolation_giving_nan_between_known_samples_is_a_callback_error(t):
    """A user interpolate_params returning NaN between finite samples gave a value reported
    known that held NaN; it is a CallbackError, from a timeline and through a derivation."""
    nan_type = _scalar_core(interpolate_params=_nan_interpolation)
    sv = gsv.StateVariable("v", nan_type)
    sv.update_many([0.0, 1.0], nan_type([[0.0], [1.0]]))
    with pytest.raises(gsv.CallbackError, match="interpolation .*returned NaN or inf between"):
        sv.at(t)
    g = gsv.BasisGSV("g", nan_type)
    g.add_edge("a", "b", sv)
    g.add_edge("b", "c", nan_type([1.0]))
    with pytest.raises(gsv.CallbackError, match="returned NaN or inf between finite samples"):
        g.relationship("a", "c", t)


def _law_samples():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    return {
        gsv.Transform: gsv.Transform.from_components(rng.normal(size=(6, 3)),
                                                     Rotation.random(6, random_state=1)),
        gsv.Offset: gsv.Offset(rng.normal(size=6)),
        gsv.Gain: gsv.Gain(rng.uniform(0.1, 10.0, 6)),
        gsv.Link: gsv.Link(rng.uniform(1e3, 1e6, 6), symmetric=[True, False] * 3),
        gsv.Traversability: gsv.Traversability(rng.uniform(0.0, 10.0, 6)),
        Pose2D: Pose2D(rng.normal(size=(6, 3))),
    }


@pytest.mark.parametrize("cls", list(_law_samples()), ids=lambda c: c.__name__)
def test_check_type_passes_every_built_in_type_and_pose2d(cls):
    assert gsv.check_type(cls, _law_samples()[cls]) >= 9


def _scalar_core(**hooks):
    base = {"param_shape": (1,), "dof": 1, "identity_params": lambda self: np.zeros(1),
            "compose_params": lambda self, a, b: a + b, "inverse_params": lambda self, a: -a}
    core = type("LawCore", (gsv.RelationshipCore,), {**base, **hooks})
    return type("Law", (gsv.Relationship,), {"core": core()})


@pytest.mark.parametrize(("hooks", "message"), [
    ({"inverse_params": lambda self, a: a}, r"breaks the law a @ a.inv\(\) == I.*inverse_params"),
    ({"compose_params": lambda self, a, b: a - b},
     r"breaks the law I @ a == a.*identity_params / compose_params"),
    ({"compose_params": lambda self, a, b: a + b + 0.1 * a * a * b,
      "inverse_params": lambda self, a: -a / (1 + 0.1 * a * a)},
     r"law \(a @ b\) @ c == a @ \(b @ c\)"),
    ({"compose_jacobians": lambda self, a, b: (np.full(a.shape[:-1] + (1, 1), 2.0),
                                               np.ones(b.shape[:-1] + (1, 1)))},
     r"compose_jacobians\(\) is not the derivative.*first Jacobian"),
    ({"interpolate_params": lambda self, a, b, s: a},
     r"interpolate_params\(a, b, 1\) == b"),
], ids=["inverse", "identity", "associativity", "jacobian", "interpolation"])
def test_check_type_names_the_law_a_type_breaks(hooks, message):
    cls = _scalar_core(**hooks)
    with pytest.raises(gsv.CallbackError, match=message):
        gsv.check_type(cls, cls(np.array([[1.0], [2.0], [-0.5]])))


def test_check_type_refuses_what_is_not_a_type_and_a_batch_of_it():
    with pytest.raises(gsv.ArgumentTypeError, match="relationship type"):
        gsv.check_type(int, gsv.Offset([1.0, 2.0]))
    with pytest.raises(gsv.ArgumentTypeError, match="batch of Transform"):
        gsv.check_type(gsv.Transform, gsv.Offset([1.0, 2.0]))
    with pytest.raises(gsv.InvalidArgumentError, match="at least two"):
        gsv.check_type(gsv.Offset, gsv.Offset(1.0))


def test_a_hook_writing_its_inputs_in_a_derivation_is_a_callback_error():
    """A compose that writes to its read-only inputs (a += b) inside a graph derivation: a
    CallbackError naming the hook, as on @ (numpy's raw 'output array is read-only' before)."""
    cls = _scalar_core(compose_params=_add_in_place)
    g = gsv.BasisGSV("g", cls)
    g.add_edge("a", "b", cls([1.0]))
    sv = gsv.StateVariable("s", cls)
    sv.update_many([0.0, 1.0], cls(np.array([[1.0], [2.0]])))
    g.add_edge("b", "c", sv)
    with pytest.raises(gsv.CallbackError, match=r"compose_params\(\) modified one of its input"):
        g.relationship("a", "c", 0.5)


def _add_in_place(self, a, b):
    a += b
    return a
