"""The bad-input catalogue, relations part: relationship values, their algebra and the covariance
conversions (see ``catalogue.py``). Every row raises a specific gsv error that is also the
builtin a Python programmer expects, with a message saying what was expected and what was given.
"""

from __future__ import annotations

import numpy as np
import pytest
from catalogue import Row, check, rows_params
from scipy.spatial.transform import Rotation

import gsv
from gsv import covariance as conv

T = gsv.Transform.from_components
I6 = np.eye(6)


def _batch(n: int = 2) -> gsv.Transform:
    return T(np.zeros((n, 3)))


def _hook_on_value_class() -> type:
    """The old spelling: a hook on the value class (built with type() so that the call-site
    rewrite script does not move it into a core)."""
    hook = classmethod(lambda cls, a, b: a + b)
    return type("Bad", (gsv.Relationship,), {"compose_params": hook, "__slots__": ()})


def _core_not_a_core() -> type:
    class Bad(gsv.Relationship):
        core = "additive"  # type: ignore[assignment]

    return Bad


def _core_class_not_instance() -> type:
    class Bad(gsv.Relationship):
        core = gsv.RelationshipCore  # type: ignore[assignment]

    return Bad


def _no_core() -> gsv.Relationship:
    class Bare(gsv.Relationship):
        __slots__ = ()

    return Bare.identity()


ROWS: list[Row] = [
    # ---------------------------------------------------------------- numbers
    Row("an int beyond float64", lambda w: gsv.Offset(10**400), gsv.NonFiniteError,
        "too large for float64", ValueError),
    Row("Gain below the float range keeps its sign", lambda w: gsv.Gain(1e-320),
        gsv.InvalidValueError, "-3200 dB is beyond the float range", ValueError),
    Row("ROS covariance not PSD",
        lambda w: conv.from_ros_pose_covariance(gsv.Transform.identity(), -np.eye(6)),
        gsv.CovarianceError, "ROS covariance is not positive semi-definite", ValueError),
    Row("express through an unknown pose",
        lambda w: gsv.relations.express(gsv.Point("D", [0.0, 0.0, 0.0]),
                                        gsv.Transform.unknown(), "W"),
        gsv.InvalidRelationshipError, "the pose of 'D' in 'W' is unknown", ValueError),
    # ---------------------------------------------------------------- Transform constructors
    Row("translation wrong shape", lambda w: T([1.0, 2.0]), gsv.ShapeError,
        "expected shape (..., 3), got (2,)", ValueError),
    Row("translation strings", lambda w: T(["a", "b", "c"]), gsv.ShapeError,
        "must be an array of numbers", ValueError),
    Row("translation NaN", lambda w: T([np.nan, 0.0, 0.0]), gsv.NonFiniteError,
        "contains NaN or inf", ValueError),
    Row("quaternion not unit", lambda w: T([0, 0, 0], [0, 0, 0, 2.0]), gsv.NotOnManifoldError,
        "not unit", ValueError),
    Row("quaternion rounded (a ROS message's)",
        lambda w: T([0, 0, 0], [0, 0, 0.7071, 0.7071]), gsv.NotOnManifoldError,
        "one to normalize: q / np.linalg.norm(q, axis=-1, keepdims=True)", ValueError),
    Row("quaternion zero", lambda w: T([0, 0, 0], [0, 0, 0, 0.0]), gsv.NotOnManifoldError,
        "not unit", ValueError),
    Row("quaternion wrong shape", lambda w: T([0, 0, 0], [0, 0, 1.0]), gsv.ShapeError,
        "expected shape (..., 4)", ValueError),
    Row("rotation of another kind", lambda w: T([0, 0, 0], {"yaw": 1.0}), gsv.ShapeError,
        "must be an array of numbers; got dict", ValueError),
    Row("translation and rotation batches", lambda w: T(np.zeros((2, 3)), Rotation.random(3)),
        gsv.BatchShapeError, "do not broadcast", ValueError),
    Row("covariance wrong shape", lambda w: T([0, 0, 0], covariance=np.eye(5)), gsv.ShapeError,
        "expected shape (..., 6, 6), got (5, 5)", ValueError),
    Row("covariance not PSD", lambda w: T([0, 0, 0], covariance=-I6), gsv.CovarianceError,
        "not positive semi-definite", ValueError),
    Row("covariance not symmetric", lambda w: T([0, 0, 0], covariance=I6 + np.triu(I6 + 1, 1)),
        gsv.CovarianceError, "not symmetric", ValueError),
    Row("covariance NaN", lambda w: T([0, 0, 0], covariance=np.full((6, 6), np.nan)),
        gsv.NonFiniteError, "NaN or inf", ValueError),
    Row("covariance batch mismatch", lambda w: T(np.zeros((2, 3)), covariance=np.stack([I6] * 3)),
        gsv.BatchShapeError, "does not match the value's batch shape (2,)", ValueError),
    Row("covariance a string", lambda w: T([0, 0, 0], covariance="big"), gsv.ShapeError,
        "must be an array of numbers", ValueError),
    Row("velocity batch mismatch", lambda w: T(np.zeros((2, 3)), velocity=np.zeros((3, 3))),
        gsv.BatchShapeError, "velocity", ValueError),
    Row("velocity wrong shape", lambda w: T([0, 0, 0], velocity=[1.0, 2.0]), gsv.ShapeError,
        "velocity: expected shape (..., 3)", ValueError),
    Row("covariance and position_std", lambda w: T([0, 0, 0], covariance=I6, position_std=0.1),
        gsv.InvalidArgumentError, "not both", ValueError),
    Row("position_std and position_covariance",
        lambda w: T([0, 0, 0], position_std=0.1, position_covariance=np.eye(3)),
        gsv.InvalidArgumentError, "position_std= or position_covariance=", ValueError),
    Row("position_std negative", lambda w: T([0, 0, 0], position_std=-0.1),
        gsv.InvalidArgumentError, "position_std must be >= 0", ValueError),
    Row("attitude_std wrong shape", lambda w: T([0, 0, 0], attitude_std=[0.1, 0.2]),
        gsv.ShapeError, "attitude_std", ValueError),
    Row("attitude_covariance not PSD", lambda w: T([0, 0, 0], attitude_covariance=-np.eye(3)),
        gsv.CovarianceError, "attitude_covariance is not positive semi-definite", ValueError),
    Row("position_std overflows", lambda w: T([0, 0, 0], position_std=1e200),
        gsv.NonFiniteError, "position_std squared", ValueError),
    Row("from_matrix not rigid", lambda w: gsv.Transform.from_matrix(np.diag([2.0, 1, 1, 1])),
        gsv.NotOnManifoldError, "not orthonormal", ValueError),
    Row("from_matrix reflection", lambda w: gsv.Transform.from_matrix(np.diag([-1.0, 1, 1, 1])),
        gsv.NotOnManifoldError, "reflection", ValueError),
    Row("from_matrix last row", lambda w: gsv.Transform.from_matrix(np.eye(4) + np.eye(4, k=-3)),
        gsv.NotOnManifoldError, "last row", ValueError),
    Row("from_matrix 3x3", lambda w: gsv.Transform.from_matrix(np.eye(3)), gsv.ShapeError,
        "expected shape (..., 4, 4), got (3, 3)", ValueError),
    Row("exp wrong shape", lambda w: gsv.Transform.exp([1.0, 2.0, 3.0]), gsv.ShapeError,
        "expected shape (..., 6)", ValueError),
    # ---------------------------------------------------------------- Transform use
    Row("apply wrong shape", lambda w: w.sv.latest().apply([1.0, 2.0]), gsv.ShapeError,
        "points: expected shape (..., 3), got (2,)", ValueError),
    Row("apply NaN point", lambda w: w.sv.latest().apply([np.nan, 0, 0]), gsv.NonFiniteError,
        "points contains NaN", ValueError),
    Row("apply batch mismatch", lambda w: _batch(2).apply(np.zeros((3, 3))), gsv.BatchShapeError,
        "do not broadcast", ValueError),
    Row("rotate wrong shape", lambda w: w.sv.latest().rotate([1.0, 2.0]), gsv.ShapeError,
        "vectors: expected shape (..., 3)", ValueError),
    Row("as_state without rate", lambda w: T([1.0, 0, 0]).as_state(),
        gsv.InvalidRelationshipError, "does not carry a rate", ValueError),
    Row("Transform @ Offset", lambda w: w.sv.latest() @ gsv.Offset(1.0),
        gsv.InvalidRelationshipError, "cannot compose a Transform with an Offset", ValueError),
    Row("Link @ Gain", lambda w: gsv.Link(1.0) @ gsv.Gain(2.0), gsv.InvalidRelationshipError,
        "Link with a Gain", ValueError),
    Row("batches that do not broadcast", lambda w: gsv.Offset([1.0, 2]) @ gsv.Offset([1.0, 2, 3]),
        gsv.BatchShapeError, "(2,) and (3,) do not broadcast", ValueError),
    Row("composition overflow", lambda w: T([1e308, 0, 0]) @ T([1e308, 0, 0]),
        gsv.NonFiniteError, "overflowed", ValueError),
    Row("variance overflow", lambda w: gsv.Offset(1.0, 1e308) @ gsv.Offset(1.0, 1e308),
        gsv.NonFiniteError, "covariance is not finite", ValueError),
    Row("inverse covariance overflow", lambda w: T([1e200, 0, 0], covariance=I6 * 1e200).inv(),
        gsv.NonFiniteError, "Transform.inv() overflowed", ValueError),
    # ---------------------------------------------------------------- batches
    Row("stack empty", lambda w: gsv.Relationship.stack([]), gsv.InvalidArgumentError,
        "at least one value", ValueError),
    Row("stack mixed types", lambda w: gsv.Transform.stack([w.sv.latest(), gsv.Offset(1.0)]),
        gsv.InvalidRelationshipError, "item 1 is an Offset", ValueError),
    Row("stack a number", lambda w: gsv.Transform.stack([w.sv.latest(), 3]),
        gsv.ArgumentTypeError, "item 1 is an int", TypeError),
    Row("stack shapes differ", lambda w: gsv.Offset.stack([gsv.Offset([1.0, 2]), gsv.Offset(1.0)]),
        gsv.BatchShapeError, "same batch shape", ValueError),
    Row("index a single value", lambda w: w.sv.latest()[0], gsv.ArgumentTypeError,
        "cannot be indexed", TypeError),
    Row("index out of range", lambda w: w.sv.at(np.array([1.0, 2.0]))[5], gsv.InvalidArgumentError,
        "does not fit the batch shape (2,)", IndexError),
    Row("index into parameters", lambda w: _batch(2)[0, 0], gsv.InvalidArgumentError,
        "too many indices", IndexError),
    Row("len of a single value", lambda w: len(gsv.Offset(1.0)), gsv.ArgumentTypeError,
        "has no len()", TypeError),
    Row("identity negative shape", lambda w: gsv.Transform.identity((-1,)),
        gsv.InvalidArgumentError, "non-negative integers", ValueError),
    Row("unknown float shape", lambda w: gsv.Offset.unknown((2.5,)), gsv.ArgumentTypeError,
        "non-negative integers", TypeError),
    Row("broadcast_to incompatible", lambda w: gsv.Offset([1.0, 2.0]).broadcast_to((3,)),
        gsv.BatchShapeError, "cannot be broadcast to (3,)", ValueError),
    Row("with_covariance wrong shape", lambda w: w.sv.latest().with_covariance(np.eye(3)),
        gsv.ShapeError, "expected shape (..., 6, 6)", ValueError),
    Row("allclose atol a string", lambda w: gsv.Offset(1.0).allclose(gsv.Offset(1.0), atol="x"),
        gsv.ArgumentTypeError, "atol must be a number", TypeError),
    # ---------------------------------------------------------------- scalar types
    Row("Gain negative", lambda w: gsv.Gain(-1.0), gsv.InvalidValueError, "must be > 0",
        ValueError),
    Row("Gain zero", lambda w: gsv.Gain(0.0), gsv.InvalidValueError, "must be > 0", ValueError),
    Row("Gain variance keyword", lambda w: gsv.Gain(2.0, variance=0.1), gsv.InvalidArgumentError,
        "log_variance=", ValueError),
    Row("Gain both log_variance and db_std", lambda w: gsv.Gain(2.0, 0.1, db_std=0.5),
        gsv.InvalidArgumentError, "not both", ValueError),
    Row("Gain beyond float range", lambda w: gsv.Gain.from_db(1e308), gsv.InvalidValueError,
        "beyond the float range", ValueError),
    Row("Gain product overflows", lambda w: gsv.Gain(1e308) @ gsv.Gain(1e308),
        gsv.NonFiniteError, "overflowed", ValueError),
    Row("Gain negative db_std", lambda w: gsv.Gain.from_db(3.0, -1.0), gsv.CovarianceError,
        "db_std must be >= 0", ValueError),
    Row("Link negative rate", lambda w: gsv.Link(rate=-1.0), gsv.InvalidValueError,
        "rate must be >= 0", ValueError),
    Row("Link infinite rate", lambda w: gsv.Link(np.inf), gsv.NonFiniteError, "NaN or inf",
        ValueError),
    Row("Link symmetric a string", lambda w: gsv.Link(1.0, symmetric="yes"),
        gsv.ArgumentTypeError, "True or False", TypeError),
    Row("Link negative std", lambda w: gsv.Link(1.0, std=-2.0), gsv.CovarianceError,
        "std must be >= 0", ValueError),
    Row("Offset variance and std", lambda w: gsv.Offset(1.0, variance=0.1, std=0.3),
        gsv.InvalidArgumentError, "not both", ValueError),
    Row("Offset negative variance", lambda w: gsv.Offset(1.0, -1.0), gsv.CovarianceError,
        "must be >= 0", ValueError),
    Row("Offset complex array", lambda w: gsv.Offset(np.array([1 + 2j])), gsv.ShapeError,
        "real numbers", ValueError),
    Row("Offset value a string", lambda w: gsv.Offset("x"), gsv.ShapeError,
        "array of numbers", ValueError),
    Row("Offset derivative batch", lambda w: gsv.Offset([1.0, 2.0], derivative=[1.0, 2, 3]),
        gsv.BatchShapeError, "derivative", ValueError),
    Row("Traversability negative", lambda w: gsv.Traversability(-1.0), gsv.InvalidValueError,
        "cost must be >= 0", ValueError),
    Row("Traversability variance and std", lambda w: gsv.Traversability(1.0, 0.1, std=0.1),
        gsv.InvalidArgumentError, "not both", ValueError),
    Row("Link hermite through the base", lambda w: gsv.RelationshipCore.hermite_params(
        gsv.Link.core, np.zeros(2), np.zeros(2), np.zeros(1), np.zeros(1), np.zeros(()),
        np.ones(())),
        gsv.InvalidArgumentError, "does not support Hermite", ValueError),
    # ---------------------------------------------------------------- covariance conversions
    Row("conversion wrong covariance shape", lambda w: conv.to_gtsam(w.sv.latest(), np.eye(3)),
        gsv.ShapeError, "expected shape (..., 6, 6)", ValueError),
    Row("conversion mean not a Transform", lambda w: conv.to_gtsam(gsv.Offset(1.0), I6),
        gsv.ArgumentTypeError, "to_gtsam: the first argument must be the gsv.Transform",
        TypeError),
    Row("conversion mean missing", lambda w: conv.to_ros_pose_covariance(None, I6),
        gsv.ArgumentTypeError, "got NoneType", TypeError),
    Row("conversion NaN covariance", lambda w: conv.from_manif(w.sv.latest(), I6 * np.nan),
        gsv.NonFiniteError, "NaN or inf", ValueError),
    Row("conversion batch mismatch", lambda w: conv.from_gtsam(_batch(2), np.stack([I6] * 3)),
        gsv.BatchShapeError, "(2,) and the covariance's (3,)", ValueError),
    Row("ROS covariance 35 values", lambda w: conv.from_ros_pose_covariance(w.sv.latest(),
                                                                            np.zeros(35)),
        gsv.ShapeError, "expected 36 values", ValueError),
    # ---------------------------------------------------------------- relationship cores
    Row("hook defined on the value class", lambda w: _hook_on_value_class(),
        gsv.ArgumentTypeError, "define them in a subclass of gsv.RelationshipCore", TypeError),
    Row("default on a built-in's subclass", lambda w: type(
        "Held", (gsv.Offset,), {"default_interpolation": "hold", "__slots__": ()}),
        gsv.ArgumentTypeError, "subclass of type(gsv.Offset.core)", TypeError),
    Row("core not a RelationshipCore", lambda w: _core_not_a_core(), gsv.ArgumentTypeError,
        "Bad.core must be a gsv.RelationshipCore instance", TypeError),
    Row("core a class, not an instance", lambda w: _core_class_not_instance(),
        gsv.ArgumentTypeError, "got the class RelationshipCore: write core = RelationshipCore()",
        TypeError),
    Row("type without a core", lambda w: _no_core(), gsv.ArgumentTypeError,
        "Bare does not define identity_params()", TypeError),
    # ---------------------------------------------------------------- express (quantities)
    Row("express a non-quantity", lambda w: gsv.relations.express([1.0, 2.0, 3.0], T(),
                                                                  "A"),
        gsv.ArgumentTypeError, "Point, Vector, Tensor, Twist or Wrench", TypeError),
    Row("express with an Offset", lambda w: gsv.relations.express(gsv.Point("B", [0, 0, 0]),
                                                                  gsv.Offset(1.0), "A"),
        gsv.ArgumentTypeError, "needs a gsv.Transform T_A_B; got Offset", TypeError),
    Row("express into a non-str node", lambda w: gsv.relations.express(
        gsv.Vector("B", [1.0, 0, 0]), T(), 3), gsv.ArgumentTypeError, "node name (str)",
        TypeError),
    Row("pytransform3d covariance shape", lambda w: conv.to_pytransform3d(w.sv.latest(),
                                                                          np.eye(5)),
        gsv.ShapeError, "(5, 5)", ValueError),
    Row("express batches that do not broadcast", lambda w: gsv.relations.express(
        gsv.Point("B", np.zeros((3, 3))), T(np.zeros((5, 3))), "A"), gsv.BatchShapeError,
        "the Point's batch shape (3,) and the transform's (5,)", ValueError),
    Row("express a tensor batch that does not broadcast", lambda w: gsv.relations.express(
        gsv.Tensor("B", np.tile(np.eye(3), (2, 1, 1))), T(np.zeros((5, 3))), "A"),
        gsv.BatchShapeError, "Tensor's batch shape (2,)", ValueError),
    Row("a rotation matrix where quaternions belong", lambda w: T([1.0, 0.0, 0.0], np.eye(3)),
        gsv.ShapeError, "pass Rotation.from_matrix(m)", ValueError),
    Row("a 4x4 homogeneous matrix where quaternions belong (read as four of them)",
        lambda w: T([1.0, 0.0, 0.0], np.eye(4)), gsv.ShapeError,
        "homogeneous transform matrix, not four quaternions", ValueError),
    Row("an Offset given as text (a column read as strings)", lambda w: gsv.Offset("1.5"),
        gsv.ShapeError, "not text ('1.5'): convert it first", ValueError),
    Row("a translation holding text", lambda w: T(["1", "2", "3"]), gsv.ShapeError,
        "translation must be an array of numbers, not text", ValueError),
    Row("a numpy array of strings", lambda w: gsv.Traversability(np.array(["2"])),
        gsv.ShapeError, "not text", ValueError),
    Row("point with NaN", lambda w: gsv.Point("A", [0.0, np.nan, 0.0]), gsv.NonFiniteError,
        "every number must be finite.", ValueError),
    Row("conversion of a covariance that is not PSD", lambda w: conv.from_gtsam(
        T(), -np.eye(6)), gsv.CovarianceError, "not positive semi-definite", ValueError),
    Row("conversion of an asymmetric covariance", lambda w: conv.to_ros_pose_covariance(
        T(), np.eye(6) + np.triu(np.ones((6, 6)), 1)), gsv.CovarianceError, "not symmetric",
        ValueError),
]


@rows_params(ROWS)
def test_bad_input(row: Row) -> None:
    check(row)


def test_catalogue_is_large_enough() -> None:
    assert len(ROWS) >= 35


# ---------------------------------------------------------------- the covariance check's fast path
def _spd_cases() -> list[np.ndarray]:
    """Covariances on both sides of every decision of ``check_spd``: positive definite,
    singular PSD, negative eigenvalues just inside and outside the tolerance, asymmetric,
    zero, tiny and huge scales, NaN and inf, 1x1 signs, empty batches."""
    rng = np.random.default_rng(41)
    out = []
    for d in (1, 2, 3, 6):
        for shape in ((), (1,), (3, 2)):
            a = rng.normal(size=(*shape, d, d))
            spd = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(d)
            out += [spd, spd * 1e-300, spd * 1e300, spd * 5e-324 * 1e3, np.zeros_like(spd)]
            if d > 1:
                u = np.linalg.qr(rng.normal(size=(*shape, d, d)))[0]
                for lo in (0.0, -1e-12, -0.5e-9, -0.99e-9, -1.01e-9, -2e-9, -1e-6, -1.0):
                    lam = np.concatenate([np.full((*shape, 1), lo), np.ones((*shape, d - 1))],
                                         axis=-1)
                    c = (u * lam[..., None, :]) @ np.swapaxes(u, -1, -2)
                    out += [c, 0.5 * c + 0.5 * np.swapaxes(c, -1, -2)]
                skew = spd.copy()
                skew[..., 0, 1] += np.abs(spd[..., 0, 1]) * 1e-12 + 1e-12
                out += [skew, skew + 0 * np.eye(d)]
                big = spd.copy()
                big[..., 0, 1] += 1.0
                out.append(big)
            for bad in (np.nan, np.inf, -np.inf):
                c = spd.copy()
                c[(0,) * (len(shape) + 2)] = bad
                out.append(c)
        out += [np.full((2, d, d), -0.0), np.zeros((0, d, d))]
    out += [np.array([[-1e-320]]), np.array([[-5.0]]), np.array([[[3.0]], [[-3.0]]]),
            np.array([[1e308]]), np.eye(6) * 1.7e308]
    return out


def test_covariance_fast_path_decides_like_the_eigenvalue_check(monkeypatch) -> None:
    """``check_spd`` accepts most covariances after one Cholesky factorization (or a sign test
    for 1x1); it must accept and reject exactly what the eigenvalue check alone does, with the
    same messages."""
    from gsv.relations import _checks

    def outcome(c: np.ndarray) -> tuple[str, str]:
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                _checks.check_spd(c, "cov")
        except Exception as exc:  # the outcomes are compared, whatever they are
            return type(exc).__name__, str(exc)
        return "accepted", ""

    cases = _spd_cases()
    fast = [outcome(c) for c in cases]
    monkeypatch.setattr(_checks, "_certainly_spd", lambda c: False)
    full = [outcome(c) for c in cases]
    assert fast == full
    kinds = {f[0] for f in full}
    assert {"accepted", "CovarianceError"} <= kinds, kinds  # both decisions are exercised
    assert sum(f[0] == "accepted" for f in full) >= 60


# ---------------------------------------------------------------- the scalar types' one-number lane
_NUMBERS = [0.0, 1.0, 2, 7.5, -1.0, -3, 0.5e-300, 1e308, 10**400, -(10**400), float("nan"),
            float("inf"), -float("inf"), True, False, np.float64(2.5), np.float64(-2.5)]


def _made(make, *args, **kwargs) -> tuple[str, object]:
    try:
        v = make(*args, **kwargs)
    except Exception as exc:  # the outcomes are compared, whatever they are
        return type(exc).__name__, str(exc)
    return "made", (v.shape, v.params.tolist(), None if v.covariance is None else
                    v.covariance.tolist(), v.params.flags.writeable)


def test_one_plain_number_builds_what_its_array_builds() -> None:
    """Traversability, Gain, Offset and Link build one plain Python number without the array
    checks (75 -> 5 µs, 500 -> 3 µs for a Link; implicit graphs build one per move). Each
    number, good or bad, with each variance or std, gives the value or the error that the same
    number as a 0-d array gives."""
    def arr(x):
        try:
            return np.asarray(x, dtype=np.float64) if not isinstance(x, int) or abs(x) < 2**63 \
                else x
        except OverflowError:
            return x

    cases = 0
    for x in _NUMBERS:
        for spread in ({}, {"variance": 0.25}, {"std": 0.5}, {"variance": -1.0}, {"std": -1.0},
                       {"std": 1e200}, {"variance": float("nan")}, {"std": 3}):
            for make in (gsv.Traversability, gsv.Offset,
                         lambda v, **k: gsv.Link(v, symmetric=True, **k),
                         lambda v, **k: gsv.Link(v, symmetric=False, **k)):
                plain = _made(make, x, **spread)
                spread_arr = {k: np.asarray(v, dtype=np.float64) for k, v in spread.items()}
                assert plain == _made(make, arr(x), **spread_arr), (x, spread, make)
                cases += 1
        for spread in ({}, {"log_variance": 0.1}, {"db_std": 0.5}, {"log_variance": -1.0}):
            plain = _made(gsv.Gain, x, **spread)
            spread_arr = {k: np.asarray(v, dtype=np.float64) for k, v in spread.items()}
            assert plain == _made(gsv.Gain, arr(x), **spread_arr), (x, spread)
            cases += 1
    assert cases > 500
    assert gsv.Gain(1e-300).params.tolist() == [float(np.log(1e-300))]


@pytest.mark.parametrize("other", [np.eye(4), [[1.0]], np.float64(1.0), (1.0, 2.0)])
def test_composing_with_a_plain_array_says_how_to_wrap_it(other):
    """T @ np.eye(4) raised numpy's "operand 'Transform' does not support ufuncs", a plain
    TypeError naming neither gsv nor from_matrix (a pytransform3d habit); now an
    ArgumentTypeError (a TypeError too) on either side, saying how to wrap it. (A Python
    number stays with the operator protocol: NotImplemented, Python's TypeError.)"""
    T = gsv.Transform.identity()
    with pytest.raises(gsv.ArgumentTypeError, match=r"Transform\.from_matrix\(m\)"):
        T @ other
    with pytest.raises(gsv.ArgumentTypeError, match="left operand"):
        other @ T
    with pytest.raises(TypeError, match=r"wrap parameters as Offset\(\.\.\.\)"):
        gsv.Offset(1.0) @ other
