"""A pose covariance nobody can misread: position and attitude readers and constructors of
``Transform``, checked against Monte Carlo samples of the left perturbation T = Exp(xi) T_mean,
at batch shapes (), (1,) and (3, 2)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from helpers import BATCH_SHAPES, random_spd, se3_exp, se3_inv, sobol_normal
from scipy.spatial.transform import Rotation

import gsv

#: Samples per batch element: scrambled Sobol draws (helpers.sobol_normal). Their sampling
#: error in the checks below (max |sample - model| over the block's scale, which `_close` bounds
#: by 0.04), measured offline over 10 scramblings for each of the 13 checks: worst 0.0048, mean
#: at most 0.0028 at 2^12 (the model is within 1e-4 of 2^18 draws). The 40 000 pseudo-random
#: draws used before: worst 0.021, mean up to 0.017 (6 seeds). The checks that must fail are
#: off by 21 and 33. The position-attitude cross block (bound 0.05 of 0.03 x 0.004): worst
#: 0.006 at 2^12, 0.014 with the 40 000 pseudo-random draws (6 seeds, 3 shapes).
N = 1 << 12


def _random_pose(rng: np.random.Generator, shape: tuple[int, ...]) -> gsv.Transform:
    n = int(np.prod(shape)) if shape else 1
    q = Rotation.random(n, rng=rng).as_quat().reshape((*shape, 4))
    t = rng.normal(size=(*shape, 3)) * 3.0  # far from A's origin: the attitude term matters
    cov = random_spd(rng, shape, 6, 1e-3)
    return gsv.Transform.from_components(t, q, cov)


def _samples(rng: np.random.Generator, T: gsv.Transform, n: int = N) -> np.ndarray:
    """n draws of Exp(xi) T_mean with xi ~ N(0, Σ), as 4x4 matrices (n, *shape, 4, 4), in
    numpy (helpers.se3_exp), independently of gsv; one Sobol sequence over all batch elements,
    scrambled by a seed from ``rng``."""
    chol = np.linalg.cholesky(T.covariance + 1e-30 * np.eye(6))
    z = sobol_normal(n, 6 * int(np.prod(T.shape)), int(rng.integers(2**32))).reshape(n, *T.shape, 6)
    xi = np.einsum("...ij,...j->...i", chol, z)
    return se3_exp(xi) @ T.as_matrix()


def _sample_cov(x: np.ndarray) -> np.ndarray:
    d = x - x.mean(axis=0)
    return np.einsum("n...i,n...j->...ij", d, d) / (len(x) - 1)


def _close(mc: np.ndarray, model: np.ndarray, rel: float = 0.04) -> bool:
    scale = np.max(np.abs(np.diagonal(model, 0, -2, -1)), axis=-1)[..., None, None]
    return bool(np.all(np.abs(mc - model) <= rel * scale))


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_position_covariance_against_monte_carlo(shape):
    rng = np.random.default_rng(81)
    T = _random_pose(rng, shape)
    s = _samples(rng, T)
    mc_pos = _sample_cov(s[..., :3, 3])
    pc = T.position_covariance()
    assert pc.shape == (*shape, 3, 3)
    assert _close(mc_pos, pc)
    # the test can fail: the rho block is not the position covariance here
    assert not _close(mc_pos, T.covariance[..., :3, :3])
    # attitude: phi = Log(C Cmeanᵀ), a rotation about A's axes
    c = s[..., :3, :3] @ np.swapaxes(T.as_matrix()[..., :3, :3], -1, -2)
    phi = Rotation.from_matrix(c.reshape(-1, 3, 3)).as_rotvec().reshape((N, *shape, 3))
    ac = T.attitude_covariance()
    assert ac.shape == (*shape, 3, 3)
    assert _close(_sample_cov(phi), ac)
    assert np.allclose(T.position_std(), np.sqrt(np.diagonal(pc, 0, -2, -1)))
    assert np.allclose(T.attitude_std(), np.sqrt(np.diagonal(ac, 0, -2, -1)))
    assert T.position_std().shape == T.attitude_std().shape == (*shape, 3)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_constructor_states_position_and_attitude(shape):
    """``position_std`` / ``attitude_std`` mean what they say: samples of the constructed value
    have those standard deviations, with position and attitude errors uncorrelated."""
    rng = np.random.default_rng(82)
    n = int(np.prod(shape)) if shape else 1
    t = rng.normal(size=(*shape, 3)) * 5.0
    q = Rotation.random(n, rng=rng).as_quat().reshape((*shape, 4))
    ps = np.array([0.01, 0.02, 0.03])
    T = gsv.Transform.from_components(t, q, position_std=ps, attitude_std=0.004)
    s = _samples(rng, T)
    pos_err = s[..., :3, 3] - T.translation
    c = s[..., :3, :3] @ np.swapaxes(T.as_matrix()[..., :3, :3], -1, -2)
    phi = Rotation.from_matrix(c.reshape(-1, 3, 3)).as_rotvec().reshape((N, *shape, 3))
    joint = _sample_cov(np.concatenate([pos_err, phi], axis=-1))
    stated = np.broadcast_to(np.diag(np.concatenate([ps**2, np.full(3, 0.004**2)])),
                             (*shape, 6, 6))
    # per block, relative to that block's own scale
    assert _close(joint[..., :3, :3], stated[..., :3, :3])
    assert _close(joint[..., 3:, 3:], stated[..., 3:, 3:])
    assert np.all(np.abs(joint[..., :3, 3:]) < 0.05 * 0.03 * 0.004)
    assert np.allclose(T.position_std(), np.broadcast_to(ps, (*shape, 3)), rtol=1e-9)
    assert np.allclose(T.attitude_std(), 0.004, rtol=1e-9)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_covariance_keywords_round_trip(shape):
    rng = np.random.default_rng(83)
    T0 = _random_pose(rng, shape)
    p = random_spd(rng, shape, 3, 0.01)
    a = random_spd(rng, shape, 3, 0.001)
    for build in (
        lambda **kw: gsv.Transform.from_components(T0.translation, T0.rotation, **kw),
        lambda **kw: gsv.Transform.from_matrix(T0.as_matrix(), **kw),
    ):
        T = build(position_covariance=p, attitude_covariance=a)
        assert T.shape == shape
        assert np.allclose(T.position_covariance(), p, atol=1e-15)
        assert np.allclose(T.attitude_covariance(), a, atol=1e-15)
        # the same value through covariance=: the conversion is the exact inverse of the reader
        again = gsv.Transform.from_components(T0.translation, T0.rotation, T.covariance)
        assert np.allclose(again.position_covariance(), p, atol=1e-15)
        only_att = build(attitude_std=[0.01, 0.0, 0.02])
        assert np.allclose(only_att.position_covariance(), 0.0, atol=1e-18)
        assert np.allclose(only_att.attitude_std(), [0.01, 0.0, 0.02])


def test_exact_and_unknown_values():
    T = gsv.Transform.from_components([1.0, 2.0, 3.0])
    assert np.all(T.position_covariance() == 0) and np.all(T.attitude_std() == 0)
    assert not gsv.Transform.from_components([1, 2, 3], position_std=0.0).has_covariance
    u = gsv.Transform.unknown((2,))
    assert np.all(np.isnan(u.position_covariance())) and np.all(np.isnan(u.attitude_std()))


def test_readers_follow_inversion_and_composition():
    """After inv() the position is A's origin in B: check it against Monte Carlo too."""
    rng = np.random.default_rng(84)
    T = gsv.Transform.from_components([4.0, -1.0, 2.0], Rotation.random(rng=rng),
                                      position_std=0.02, attitude_std=0.01)
    inv = T.inv()
    s = _samples(rng, T)
    origin_a_in_b = se3_inv(s)[..., :3, 3]
    assert _close(_sample_cov(origin_a_in_b), inv.position_covariance())


def test_the_readers_are_read_only():
    T = gsv.Transform.from_components([1.0, 0, 0], position_std=0.1)
    for arr in (T.position_covariance(), T.attitude_covariance(), T.position_std(),
                T.attitude_std()):
        with pytest.raises(ValueError):
            arr[...] = 0.0


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"covariance": np.eye(6), "position_std": 0.1}, "not both"),
        ({"position_std": 0.1, "position_covariance": np.eye(3)}, "not both"),
        ({"attitude_std": 0.1, "attitude_covariance": np.eye(3)}, "not both"),
        ({"position_std": -0.1}, ">= 0"),
        ({"position_std": [0.1, 0.2]}, "(..., 3)"),
        ({"attitude_covariance": np.eye(6)}, "(..., 3, 3)"),
        ({"attitude_covariance": -np.eye(3)}, "positive semi-definite"),
        ({"position_std": np.nan}, "nan"),
        ({"position_std": "big"}, "array of numbers"),
    ],
)
def test_refusals(kwargs, match):
    with pytest.raises(gsv.GSVError, match=r"(?i)" + re.escape(match)) as info:
        gsv.Transform.from_components([1.0, 0.0, 0.0], **kwargs)
    assert isinstance(info.value, ValueError)


def test_one_pose_with_scalar_stds_builds_what_the_array_path_builds():
    """One pose with plain-number position_std / attitude_std takes a closed-form lane (1.1 ms
    -> 0.05 ms): the same covariance as the array path to rounding, and the same refusals."""
    rng = np.random.default_rng(5)
    T = gsv.Transform.from_components

    def outcome(*args, **kwargs):
        try:
            v = T(*args, **kwargs)
        except Exception as exc:  # the outcomes are compared, whatever they are
            return type(exc).__name__, str(exc), None
        return "made", v.as_matrix(), v._cov

    for _ in range(300):
        t = (rng.normal(size=3) * 10 ** rng.uniform(-3, 6)).tolist()
        q = rng.normal(size=4)
        q = (q / np.linalg.norm(q)).tolist()
        sp = [0.0, 2, float(rng.uniform(0, 5)), -1.0, float("nan"), 1e200, None, True][
            int(rng.integers(8))]
        sa = [0.0, float(rng.uniform(0, 0.1)), -0.1, float("inf"), None, 1e200][
            int(rng.integers(6))]
        fast = outcome(t, q, position_std=sp, attitude_std=sa)
        ref = outcome(np.array(t), np.array(q),
                      position_std=None if sp is None else np.array(sp, dtype=float),
                      attitude_std=None if sa is None else np.array(sa, dtype=float))
        assert fast[0] == ref[0], (sp, sa, fast, ref)
        if fast[0] != "made":
            assert fast[1] == ref[1]
            continue
        np.testing.assert_allclose(fast[1], ref[1], rtol=1e-15, atol=1e-15)
        if ref[2] is None:
            assert fast[2] is None
        else:
            np.testing.assert_allclose(fast[2], ref[2], rtol=1e-13,
                                       atol=1e-15 * np.max(np.abs(ref[2])))
            assert not fast[2].flags.writeable
