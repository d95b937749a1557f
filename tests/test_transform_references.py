"""Transform checked against outside references: SciPy, pytransform3d, Monte Carlo."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import (
    BATCH_SHAPES,
    assert_ulps_close,
    random_spd,
    random_transform,
    se3_exp,
    se3_inv,
    se3_log,
    sobol_mvn,
)
from hypothesis import given
from hypothesis import strategies as st
from pytransform3d import trajectories as ptr
from pytransform3d.transform_manager import TransformManager
from scipy.linalg import expm
from scipy.spatial.transform import RigidTransform, Rotation, Slerp

import gsv
from gsv import covariance as conv

seeds = st.integers(min_value=0, max_value=2**32 - 1)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@given(seed=seeds)
def test_against_scipy(shape, seed):
    rng = np.random.default_rng(seed)
    a = random_transform(rng, shape, cov=False)
    b = random_transform(rng, shape, cov=False)
    ra = RigidTransform.from_matrix(a.as_matrix().reshape(-1, 4, 4))
    rb = RigidTransform.from_matrix(b.as_matrix().reshape(-1, 4, 4))
    assert np.allclose((a @ b).as_matrix().reshape(-1, 4, 4), (ra * rb).as_matrix(), atol=1e-12)
    assert np.allclose(a.inv().as_matrix().reshape(-1, 4, 4), ra.inv().as_matrix(), atol=1e-12)
    pts = rng.normal(size=(*shape, 3))
    assert np.allclose(a.apply(pts).reshape(-1, 3), ra.apply(pts.reshape(-1, 3)), atol=1e-12)
    vec = rng.normal(size=(*shape, 3))
    rot = Rotation.from_matrix(a.as_matrix()[..., :3, :3].reshape(-1, 3, 3))
    assert np.allclose(a.rotate(vec).reshape(-1, 3), rot.apply(vec.reshape(-1, 3)), atol=1e-12)
    # from_components with a SciPy Rotation and with (x, y, z, w) quaternions agree
    q = a.as_quat()
    t2 = gsv.Transform.from_components(a.translation, q)
    assert t2.allclose(a, atol=1e-12)
    assert np.allclose(a.rotation.as_quat(), q)


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@given(seed=seeds)
def test_against_pytransform3d(shape, seed):
    """pytransform3d's A2B maps points in A into B; gsv's T_B_A does the same."""
    rng = np.random.default_rng(seed)
    T_A_B = random_transform(rng, shape, cov=False)
    T_B_C = random_transform(rng, shape, cov=False)
    m_ab = T_A_B.as_matrix().reshape(-1, 4, 4)
    m_bc = T_B_C.as_matrix().reshape(-1, 4, 4)
    got = (T_A_B @ T_B_C).as_matrix().reshape(-1, 4, 4)
    inv = T_A_B.inv().as_matrix().reshape(-1, 4, 4)
    # pytransform3d's batch functions, all elements at once. C2A = concat(C2B, B2A): first C→B
    # (= T_B_C), then B→A (= T_A_B)
    assert np.allclose(got, ptr.concat_many_to_many(m_bc, m_ab), atol=1e-12)
    assert np.allclose(inv, ptr.invert_transforms(m_ab), atol=1e-12)
    pq = ptr.pqs_from_transforms(m_ab)  # (x, y, z, qw, qx, qy, qz)
    t = gsv.Transform.from_components(pq[:, :3], np.c_[pq[:, 4:], pq[:, 3]])
    assert np.allclose(t.as_matrix(), m_ab, atol=1e-12)
    # what pytransform3d's one-transform functions checked of their inputs (check_transform):
    # rotation blocks orthonormal with determinant +1, bottom row (0, 0, 0, 1)
    for m in (m_ab, m_bc):
        r = m[:, :3, :3]
        assert np.allclose(r @ np.swapaxes(r, -1, -2), np.eye(3), atol=1e-12)
        assert np.allclose(np.linalg.det(r), 1.0)
        assert np.array_equal(m[:, 3], np.broadcast_to([0.0, 0.0, 0.0, 1.0], (len(m), 4)))


def test_chain_against_transform_manager():
    rng = np.random.default_rng(11)
    tm = TransformManager()
    g = gsv.BasisGSV("chain", gsv.Transform)
    for i in range(10):
        t = random_transform(rng, (), cov=False)
        # an edge f{i}→f{i+1} holds T_fi_fi+1: maps points in f{i+1} to f{i}: "f{i+1}2f{i}"
        tm.add_transform(f"f{i + 1}", f"f{i}", t.as_matrix())
        if i % 3 == 1:
            g.add_edge(f"f{i + 1}", f"f{i}", t.inv())  # stored backwards, walked inverted
        else:
            g.add_edge(f"f{i}", f"f{i + 1}", t)
    # T_f0_f10 maps f10 points into f0: pytransform3d's "f10" → "f0"
    expected = tm.get_transform("f10", "f0")
    assert np.allclose(g.relationship("f0", "f10").as_matrix(), expected, atol=1e-10)
    assert np.allclose(g.relationship("f10", "f0").as_matrix(), tm.get_transform("f0", "f10"),
                       atol=1e-10)


def test_first_order_covariance_against_monte_carlo():
    """A 3-edge chain with one inverted hop and correlated edges, sub-degree errors: the
    first-order derived covariance matches a quasi-Monte Carlo reference (whitened eigenvalues
    within 3%)."""
    rng = np.random.default_rng(2024)
    means = [random_transform(rng, (), cov=False) for _ in range(3)]
    joint = random_spd(rng, (), 18, 0.004)  # correlated errors of all three edges
    g = gsv.BasisGSV("mc", gsv.Transform)
    edges = [
        g.add_edge("A", "B", means[0].with_covariance(joint[0:6, 0:6])),
        g.add_edge("C", "B", means[1].with_covariance(joint[6:12, 6:12])),  # walked backward
        g.add_edge("C", "D", means[2].with_covariance(joint[12:18, 12:18])),
    ]
    for i in range(3):
        for j in range(i + 1, 3):
            g.set_dependency(edges[i], edges[j], joint[6 * i : 6 * i + 6, 6 * j : 6 * j + 6])
    d = g.derivation("A", "D")
    assert [h.forward for h in d.hops] == [True, False, True]
    # n = 2^14 scrambled Sobol draws. Their error (largest whitened eigenvalue error against
    # the mean of three 2^20-draw runs, measured offline over 10 scramblings): mean 0.0012, worst
    # 0.0022; the 200 000 pseudo-random draws used before: mean 0.0093, worst 0.0113 (6 seeds).
    # gsv's first order is 0.0009 from the 2^20 runs, the bound 0.03
    xi = sobol_mvn(joint, 1 << 14, seed=2024)
    # 4x4 matrices in numpy (helpers.se3_exp/log), independently of gsv
    samples = [se3_exp(xi[:, 6 * i : 6 * i + 6]) @ means[i].as_matrix() for i in range(3)]
    result = samples[0] @ se3_inv(samples[1]) @ samples[2]
    mean = means[0] @ means[1].inv() @ means[2]
    err = se3_log(result @ se3_inv(mean.as_matrix()))  # left perturbation of each sample
    sample_cov = np.cov(err.T)
    predicted = d.value.covariance
    w = np.linalg.inv(np.linalg.cholesky(predicted))
    eig = np.linalg.eigvalsh(w @ sample_cov @ w.T)
    assert np.all(np.abs(eig - 1) < 0.03), eig


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_position_covariance_is_the_ros_position_block(shape):
    """ROS ``PoseWithCovariance`` states the position additively in the parent frame, so its
    first 3x3 block is the position covariance of B in A: ``position_covariance()`` must equal
    it, and the attitude block is the same phi (fixed parent axes) as ``attitude_covariance()``.
    Reference: the ROS conversion and a Monte Carlo of T = Exp(xi) T_mean."""
    rng = np.random.default_rng(31)
    T = random_transform(rng, shape)
    ros = conv.to_ros_pose_covariance(T, T.covariance)
    assert np.allclose(T.position_covariance(), ros[..., :3, :3], atol=1e-14)
    assert np.allclose(T.attitude_covariance(), ros[..., 3:, 3:], atol=1e-14)
    back = gsv.Transform.from_components(
        T.translation, T.rotation, position_covariance=ros[..., :3, :3],
        attitude_covariance=ros[..., 3:, 3:],
    )
    if np.allclose(ros[..., :3, 3:], 0.0):  # independent errors: the constructor is exact
        assert np.allclose(back.covariance, T.covariance, atol=1e-14)
    assert np.allclose(back.position_covariance(), ros[..., :3, :3], atol=1e-14)


# ---------------------------------------------------------------------- the one slerp
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
@given(seed=seeds)
def test_slerp_against_scipy_and_its_rate_against_differences(shape, seed):
    """Transform's one slerp (linear translation, geodesic rotation, as tf2) matches SciPy's
    ``Slerp``; its rate matches central differences; every entry point (interpolate_params,
    interpolate_interval, interpolate_many, interpolation_derivative) gives the same numbers."""
    rng = np.random.default_rng(seed)
    core = gsv.Transform.core
    a = random_transform(rng, shape, cov=False).params
    b = random_transform(rng, shape, cov=False).params
    s = rng.uniform(0.0, 1.0, size=shape)
    dt = rng.uniform(0.5, 2.0, size=shape)
    p = core.interpolate_params(a, b, s)
    fa, fb, fs = a.reshape(-1, 4, 4), b.reshape(-1, 4, 4), s.reshape(-1)
    # one SciPy Slerp over the key rotations a0, b0, a1, b1, ... at times 0, 1, 2, 3, ...: at
    # 2k + s_k it interpolates a_k → b_k, every batch element in one call
    keys = np.stack([fa[:, :3, :3], fb[:, :3, :3]], axis=1).reshape(-1, 3, 3)
    k2 = 2.0 * np.arange(len(fs))
    want = Slerp(np.arange(2.0 * len(fs)), Rotation.from_matrix(keys))(k2 + fs).as_matrix()
    fp = p.reshape(-1, 4, 4)
    assert np.allclose(fp[:, :3, :3], want, atol=1e-12)
    t = fa[:, :3, 3] + fs[:, None] * (fb[:, :3, 3] - fa[:, :3, 3])
    assert np.allclose(fp[:, :3, 3], t, atol=1e-12)
    assert np.allclose(p[..., 3, :], [0.0, 0.0, 0.0, 1.0])
    # the same numbers from every entry point
    data = core.interval_data(a, b)
    p2, rate = core.interpolate_interval(a, b, data, s, dt)
    assert_ulps_close(p, p2, 4, "interpolate_interval")
    r = rate() if callable(rate) else rate
    assert_ulps_close(r, core.interpolation_derivative(a, b, s, dt), 4, "rate")
    # the rate is the derivative in time of the interpolant, in the left chart
    h = 1e-6
    fwd = core.interpolate_params(a, b, s + h)
    bwd = core.interpolate_params(a, b, s - h)
    num = core.difference(bwd, fwd) / (2 * h * dt[..., None])
    assert np.allclose(r, num, atol=1e-6 * (1 + np.abs(r).max()))
    if shape == ():
        parts = [(a, b, None, s, dt), (b, a, data, 1 - s, dt), (a, a, None, s, dt)]
        many = core.interpolate_many(parts)
        for (x, y, d, w, h_), (pm, rm) in zip(parts, many, strict=True):
            pi, ri = core.interpolate_interval(x, y, d, w, h_)
            assert_ulps_close(pm, pi, 4, "interpolate_many")
            assert_ulps_close(rm(), ri(), 4, "interpolate_many rate")


# ---------------------------------------------------------------------- express (quantities)
@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_express_is_apply_rotate_and_conjugation(shape):
    """``gsv.relations.express`` (no graph): points as ``T.apply``, vectors as ``T.rotate``,
    tensors as ``C M Cᵀ``; an exact transform rotates covariances, an uncertain one adds its
    own term (checked by Monte Carlo for a point)."""
    rng = np.random.default_rng(11)
    T_A_B = random_transform(rng, shape, cov=False)
    p_B = rng.normal(size=(*shape, 3))
    s_B = random_spd(rng, shape, 3, 0.5)
    pt_A = gsv.relations.express(gsv.Point("B", p_B, s_B), T_A_B, "A")
    c = T_A_B.params[..., :3, :3]
    assert pt_A.node == "A"
    assert np.allclose(pt_A.coords, T_A_B.apply(p_B), atol=1e-12)
    assert np.allclose(pt_A.covariance, c @ s_B @ np.swapaxes(c, -1, -2), atol=1e-12)
    v_A = gsv.relations.express(gsv.Vector("B", p_B), T_A_B, "A")
    assert np.allclose(v_A.components, T_A_B.rotate(p_B), atol=1e-12) and v_A.covariance is None
    m_B = random_spd(rng, shape, 3, 0.5)
    m_A = gsv.relations.express(gsv.Tensor("B", m_B), T_A_B, "A")
    assert np.allclose(m_A.matrix, c @ m_B @ np.swapaxes(c, -1, -2), atol=1e-12)


def test_express_point_covariance_against_monte_carlo():
    rng = np.random.default_rng(12)
    sigma = random_spd(rng, (), 6, 0.01)
    rot = Rotation.from_rotvec([0.3, 0.1, -0.4])
    T_A_B = gsv.Transform.from_components([1.0, -2.0, 0.5], rot, sigma)
    p_B = np.array([0.7, 0.2, -1.1])
    got = gsv.relations.express(gsv.Point("B", p_B), T_A_B, "A")
    xi = rng.multivariate_normal(np.zeros(6), sigma, size=20_000)
    samples = gsv.Transform.exp(xi) @ gsv.Transform.from_matrix(T_A_B.as_matrix())
    pts = samples.apply(p_B)
    mc = np.cov(pts.T)
    assert np.allclose(got.coords, pts.mean(axis=0), atol=5e-3)
    assert np.allclose(got.covariance, mc, atol=0.05 * np.abs(mc).max())


@pytest.mark.parametrize("shape", BATCH_SHAPES, ids=str)
def test_twists_and_wrenches_against_pytransform3d_and_power(shape):
    """A twist moves by the adjoint, ``V_A = Ad(T_A_B) V_B`` (pytransform3d's
    adjoint_from_transform, its ``(w, v)`` rows swapped to gsv's ``(v, w)``); a wrench by its
    inverse transpose; the power ``F . V`` of a wrench on a twist is the same in every frame;
    an exact transform moves a covariance by the same maps."""
    import pytransform3d.transformations as pt

    rng = np.random.default_rng(13)
    T_A_B = random_transform(rng, shape, cov=False)
    V_B = rng.normal(size=(*shape, 6))
    F_B = rng.normal(size=(*shape, 6))
    S_B = random_spd(rng, shape, 6, 0.5)
    V_A = gsv.relations.express(gsv.Twist("B", V_B, S_B), T_A_B, "A")
    F_A = gsv.relations.express(gsv.Wrench("B", F_B), T_A_B, "A")
    swap = np.r_[3:6, 0:3]
    for idx in np.ndindex(shape):
        ad = pt.adjoint_from_transform(T_A_B.as_matrix()[idx])  # B2A: (w, v) twists of B in A
        assert np.allclose(V_A.components[idx], (ad @ V_B[idx][swap])[swap], atol=1e-12)
    assert np.allclose(np.sum(F_A.components * V_A.components, axis=-1),
                       np.sum(F_B * V_B, axis=-1), atol=1e-10)
    ad = T_A_B.adjoint()
    assert np.allclose(V_A.covariance, ad @ S_B @ np.swapaxes(ad, -1, -2), atol=1e-10)
    c, t = T_A_B.params[..., :3, :3], T_A_B.translation
    f_A = np.einsum("...ij,...j->...i", c, F_B[..., :3])
    assert np.allclose(F_A.components[..., :3], f_A, atol=1e-12)
    assert np.allclose(F_A.components[..., 3:], np.einsum("...ij,...j->...i", c, F_B[..., 3:])
                       + np.cross(t, f_A), atol=1e-12)


@pytest.mark.parametrize("kind", [gsv.Twist, gsv.Wrench])
def test_twist_and_wrench_covariance_is_the_exact_maps_derivative(kind):
    """The uncertain transform's term (``J Σ_T Jᵀ``) against the numerical derivative of the
    exact map ``x_A(Exp(d) T)`` in d (central differences), for a random Σ_T; and the whole
    covariance by Monte Carlo."""
    rng = np.random.default_rng(14)
    sigma = random_spd(rng, (), 6, 0.01)
    T_A_B = gsv.Transform.from_components([1.0, -2.0, 0.5], Rotation.from_rotvec([0.3, 0.1, -0.4]),
                                          sigma)
    x_B = rng.normal(size=6)
    got = gsv.relations.express(kind("B", x_B), T_A_B, "A")
    exact = gsv.Transform.from_matrix(T_A_B.as_matrix())

    def moved(d):
        return gsv.relations.express(kind("B", x_B), gsv.Transform.exp(d) @ exact,
                                     "A").components

    h = 1e-6
    jac = np.stack([(moved(h * e) - moved(-h * e)) / (2 * h) for e in np.eye(6)], axis=-1)
    assert np.allclose(got.covariance, jac @ sigma @ jac.T, atol=1e-8)
    xi = rng.multivariate_normal(np.zeros(6), sigma, size=20_000)
    samples = gsv.Transform.exp(xi) @ exact
    out = gsv.relations.express(kind("B", np.broadcast_to(x_B, (20_000, 6))), samples,
                                "A").components
    mc = np.cov(out.T)
    assert np.allclose(got.covariance, mc, atol=0.05 * np.abs(mc).max())


def test_a_graph_expresses_a_twist_and_refuses_a_bad_one():
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("world", "body", gsv.Transform.from_components([0.0, 1.0, 0.0]))
    V = g.express(gsv.Twist("body", [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]), "world")
    assert isinstance(V, gsv.Twist) and V.node == "world"
    assert np.allclose(V.components, [1.0, 0.0, 0.0, 0.0, 0.0, 1.0])  # t x w = (1, 0, 0)
    with pytest.raises(gsv.ShapeError, match=r"twist \(v, w\)"):
        gsv.Twist("body", [1.0, 2.0, 3.0])
    with pytest.raises(gsv.ArgumentTypeError, match="Twist or Wrench"):
        g.express(np.zeros(6), "world")


@pytest.mark.parametrize("scale", [1e-9, 1e-4, 1e-3, 0.02, 0.7])
def test_monte_carlo_sampler_helpers_against_scipy(scale):
    """The numpy SE(3) the Monte Carlo references sample with (helpers.se3_exp, se3_log,
    se3_inv) against SciPy's matrix exponential of the twist, and gsv's exp/log; across the
    small-angle switch at 1e-3 rad."""
    rng = np.random.default_rng(41)
    xi = rng.normal(size=(40, 6)) * scale
    m = se3_exp(xi)
    twist = np.zeros((40, 4, 4))
    twist[:, :3, :3] = np.cross(np.eye(3)[None, :, :], xi[:, None, 3:])  # [phi]x
    twist[:, :3, 3] = xi[:, :3]
    ref = expm(twist)  # SciPy's expm, batched over the 40 twists
    assert np.allclose(m, ref, rtol=0, atol=1e-14)
    assert np.allclose(m, gsv.Transform.exp(xi).params, rtol=0, atol=1e-14)
    assert np.allclose(se3_log(m), xi, rtol=1e-9, atol=1e-15)
    assert np.allclose(se3_log(m), gsv.Transform.from_matrix(m).log(), rtol=1e-9, atol=1e-15)
    assert np.allclose(se3_inv(m) @ m, np.eye(4), rtol=0, atol=1e-14)


def _read_only(a):
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def test_read_only_arrays_are_taken_back():
    """gsv's values hand out read-only arrays and users pass them on, to gsv and to SciPy.
    SciPy's Rotation.from_rotvec refuses read-only buffers ("buffer source array is
    read-only"; 1.17.0 and 1.17.1), so gsv's exp hands it a copy; from_quat refused them in
    1.17.0, which is why gsv's floor is SciPy 1.17.1 (`make test-min` found both)."""
    T = gsv.Transform.from_components([1.0, 2.0, 3.0], [0.0, 0.0, 0.6, 0.8],
                                      covariance=np.eye(6) * 1e-4)
    xi = _read_only(T.log())
    np.testing.assert_allclose(gsv.Transform.exp(xi).as_matrix(), T.as_matrix(), atol=1e-15)
    q = _read_only(T.as_quat())
    same = gsv.Transform.from_components(_read_only(T.translation), q,
                                         covariance=_read_only(T.covariance))
    np.testing.assert_allclose(same.as_matrix(), T.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), T.as_matrix()[:3, :3],
                               atol=1e-15)
    batch = _read_only(np.stack([T.log(), 2 * T.log()]))  # a batch, and a view of one
    np.testing.assert_allclose(gsv.Transform.exp(batch).as_matrix()[0], T.as_matrix(),
                               atol=1e-15)
    np.testing.assert_allclose(gsv.Transform.exp(batch[1]).as_matrix(),
                               (T @ T).as_matrix(), atol=1e-14)


# Exp((rho, phi)) translations J_l(phi) rho for rho = (1e6, -2e6, 3e6), phi = (p, p, p), from
# mpmath at 50 digits
_EXP_REFERENCE = [
    (5.767729189204361e-06, [1000014.4193174285, -2000005.7676848336, 2999991.348367405]),
    (5.779276194588155e-06, [1000014.4481849197, -2000005.7792316612, 2999991.3310467415]),
    (5.7735026918962585e-05, [1000144.3370116216, -2000057.7305824263, 2999913.393570805]),
    (0.017320508075688773, [1043248.0249413358, -2016919.227076168, 2973671.2021348323]),
    (0.028809778432562327, [1071871.185521948, -2027697.2675375151, 2955826.0820155675]),
    (0.02892524848640025, [1072158.5694260432, -2027803.7787656398, 2955645.209339597]),
    (0.17320508075688773, [1424797.285617352, -2132089.5482760305, 2707292.2626586785]),
]


@pytest.mark.parametrize(("p", "want"), _EXP_REFERENCE, ids=lambda x: f"{x}"[:8])
def test_exp_is_accurate_at_every_angle(p, want):
    """J_l's coefficients cancel in closed form at small angles: just above the old series
    switch (1e-5 rad) Exp's translation was off by 4.3e-6 m at 3e6 m (5000 ulp); now within a
    few ulp at every angle."""
    got = gsv.Transform.exp(np.array([1e6, -2e6, 3e6, p, p, p])).translation
    assert np.max(np.abs(got - np.array(want))) <= 2e-9
    # and J_l⁻¹ undoes it: log(exp(xi)) == xi
    back = gsv.Transform.exp(np.array([1e6, -2e6, 3e6, p, p, p])).log()
    np.testing.assert_allclose(back[:3], [1e6, -2e6, 3e6], rtol=1e-15, atol=2e-9)


def test_exp_of_a_rotation_too_large_to_exponentiate_is_refused():
    """Exp of a 1e300 rad rotation gave a value reported known, every entry NaN."""
    with pytest.raises(gsv.NonFiniteError, match="too large to exponentiate"):
        gsv.Transform.exp([0.0, 0.0, 0.0, 0.0, 0.0, 1e300])


@given(st.integers(0, 2**31), st.sampled_from([(), (1,), (4,), (2, 3)]))
def test_cross_products_equal_numpys(seed, shape):
    """The cross products of the rate and adjoint code (component arithmetic, and one pair in
    Python floats) equal np.cross, which costs 30x more for one pair; a velocity given with an
    angular velocity comes back (the rate stores v - w x t)."""
    from gsv.relations._se3 import cross

    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=shape + (3,)) * 1e3, rng.normal(size=shape + (3,))
    np.testing.assert_allclose(cross(a, b), np.cross(a, b), rtol=1e-15, atol=1e-12)
    assert cross(a, b).shape == np.cross(a, b).shape
    t = gsv.Transform.from_components(a, velocity=b, angular_velocity=b[..., ::-1])
    np.testing.assert_allclose(t.velocity, b, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(t._rate[..., :3], b - np.cross(b[..., ::-1], a), rtol=1e-14,
                               atol=1e-11)
