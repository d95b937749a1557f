"""Derivation-path regressions of issue 8: non-finite results are never reported known, user
types' hooks are checked where a derivation calls them directly, and what comes back from a
derivation is read-only at every batch shape."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import BATCH_SHAPES
from pose2d import Pose2D

import gsv

HUGE = 1e308
VAR = 0.8e308  # three of them overflow; two (C + Cᵀ in a constructor's check) do not


def _huge(cls, variance=False):
    """A value of ``cls`` whose composition with itself overflows (its parameters, or with
    ``variance`` its covariance)."""
    if cls is gsv.Transform:
        if variance:
            return gsv.Transform.from_components([0.0, 0, 0], covariance=np.eye(6) * VAR)
        return gsv.Transform.from_components([HUGE, 0.0, 0.0])
    if cls is Pose2D:
        if variance:
            return Pose2D(np.array([0.0, 0.0, 0.0]), np.eye(3) * VAR)
        return Pose2D(np.array([HUGE, 0.0, 0.0]))
    if cls is gsv.Offset:
        return gsv.Offset(1.0, VAR) if variance else gsv.Offset(HUGE)
    return gsv.Traversability(1.0, VAR) if variance else gsv.Traversability(HUGE)


OVERFLOW_TYPES = [gsv.Transform, gsv.Offset, gsv.Traversability, Pose2D]


@pytest.mark.parametrize("cls", OVERFLOW_TYPES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@pytest.mark.parametrize("what", ["parameters", "covariance"])
def test_overflow_is_an_error_not_a_known_value(cls, shape, what):
    g = gsv.BasisGSV("big", cls)
    g.add_edge("a", "b", _huge(cls, what == "covariance"))
    g.add_edge("b", "c", _huge(cls, what == "covariance"))
    g.add_edge("c", "d", _huge(cls, what == "covariance"))
    t = np.zeros(shape) if shape else None
    with pytest.raises(gsv.NonFiniteError, match=f"a→b.*non-finite {what}"):
        d = g.derivation("a", "d", t=t)
        d.evaluate(t)


class _NaNPose(Pose2D):
    """A user type whose composition returns NaN from finite inputs (x far from the origin)."""

    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_params(self, a, b):
            out = Pose2D.core.compose_params(a, b)
            return np.where(np.abs(out[..., :1]) > 5.0, np.nan, out)

    core = _Core()


class _WrongShapePose(Pose2D):
    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def compose_params(self, a, b):
            return Pose2D.core.compose_params(a, b)[..., :2]

    core = _Core()


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_user_type_returning_nan_is_an_error(shape):
    g = gsv.BasisGSV("user", _NaNPose)
    sv = gsv.StateVariable("sv", _NaNPose)
    sv.update(0.0, _NaNPose(np.array([1.0, 0.0, 0.0]), np.eye(3) * 0.01))
    sv.update(10.0, _NaNPose(np.array([9.0, 0.0, 0.0]), np.eye(3) * 0.01))
    g.add_edge("a", "b", _NaNPose(np.array([1.0, 0.0, 0.0]), np.eye(3) * 0.01))
    g.add_edge("b", "c", sv)
    d = g.derivation("a", "c", t=1.0)  # x = 2.1: fine
    assert d.value.is_known
    t = np.full(shape, 8.0) if shape else 8.0  # x = 8.2: the hook returns NaN
    with pytest.raises(gsv.NonFiniteError, match="_NaNPose"):
        d.evaluate(t)


def test_user_type_returning_the_wrong_shape_is_a_callback_error():
    g = gsv.BasisGSV("user", _WrongShapePose)
    g.add_edge("a", "b", _WrongShapePose(np.array([1.0, 0.0, 0.0])))
    g.add_edge("b", "c", _WrongShapePose(np.array([1.0, 0.0, 0.0])))
    with pytest.raises(gsv.CallbackError, match=r"returned parameters of shape \(2,\)"):
        g.relationship("a", "c")


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_unknown_inputs_still_give_unknown_not_errors(shape):
    """NaN from unknown inputs (a one-way link walked backwards has no inverse) stays an
    explicit unknown, never an error, never known. (A Traversability edge, which never has an
    inverse, is walked forward only: there a -> c has no path.)"""
    g = gsv.BasisGSV("links", gsv.Link)
    g.add_edge("a", "b", gsv.Link(2.0, 0.1))
    g.add_edge("c", "b", gsv.Link(1.0, 0.1))
    t = np.zeros(shape) if shape else None
    d = g.derivation("a", "c", t=t)
    v = d.evaluate(t)
    assert v.shape == shape and not np.any(v.known)
    assert np.all(np.isnan(v.params)) and np.all(np.isnan(v.covariance))
