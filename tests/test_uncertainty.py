"""Uncertainty and dependencies: Monte Carlo references, higher-order propagation, conversions,
budgets, fusion, loop consistency, points of reference."""

from __future__ import annotations

import functools

import lander_torque as lt
import numpy as np
import pytest
import rover_arm
from helpers import (
    ALL_TYPES,
    MAKERS,
    random_spd,
    random_transform,
    se3_exp,
    se3_inv,
    se3_log,
    sobol_mvn,
)
from pose2d import Pose2D
from pytransform3d.uncertainty import concat_globally_uncertain_transforms
from scipy.spatial.transform import Rotation

import gsv
import gsv.covariance as gc
from gsv.derive._methods import compound_fourth_order

DEG = np.pi / 180


def whitened_error(predicted: np.ndarray, sample: np.ndarray) -> float:
    """Largest |eigenvalue - 1| of the sample covariance whitened by the predicted one."""
    w = np.linalg.inv(np.linalg.cholesky(predicted))
    return float(np.max(np.abs(np.linalg.eigvalsh(w @ sample @ w.T) - 1.0)))


# ---------------------------------------------------------------------- Monte Carlo references


def correlated_chain(seed: int = 11, n: int = 5, inverted: int = 2, scale: float = 0.002):
    """A 5-edge Transform chain, one edge stored backwards, all edge errors correlated."""
    rng = np.random.default_rng(seed)
    means = [random_transform(rng, (), cov=False) for _ in range(n)]
    joint = random_spd(rng, (), 6 * n, scale)  # sub-degree: rotation sigmas ~0.5°
    g = gsv.BasisGSV("chain", gsv.Transform)
    edges = []
    for i, m in enumerate(means):
        c = joint[6 * i : 6 * i + 6, 6 * i : 6 * i + 6]
        if i == inverted:
            edges.append(g.add_edge(f"n{i + 1}", f"n{i}", m.with_covariance(c)))
        else:
            edges.append(g.add_edge(f"n{i}", f"n{i + 1}", m.with_covariance(c)))
    g.set_dependencies({(edges[i], edges[j]): joint[6 * i : 6 * i + 6, 6 * j : 6 * j + 6]
                        for i in range(n) for j in range(i + 1, n)})
    return g, means, joint, edges


def mc_chain(means, joint, inverted, n_samples, seed=5):
    """Covariance of the chain's left perturbation over ``n_samples`` (a power of two) scrambled
    Sobol draws of the edges' joint error (helpers.sobol_mvn), composed in numpy
    (helpers.se3_exp/log)."""
    xi = sobol_mvn(joint, n_samples, seed)
    result = mean = None
    for i, m in enumerate(means):
        s = se3_exp(xi[:, 6 * i : 6 * i + 6]) @ m.as_matrix()
        f, fm = (se3_inv(s), m.inv().as_matrix()) if i == inverted else (s, m.as_matrix())
        result = f if result is None else result @ f
        mean = fm if mean is None else mean @ fm
    err = se3_log(result @ se3_inv(mean))
    return np.cov(err.T)


@functools.cache
def chain_reference() -> np.ndarray:
    """The quasi-Monte Carlo reference of :func:`correlated_chain`, shared by the tests below.

    n = 2^15 scrambled Sobol draws. Its error, measured offline as the largest whitened
    eigenvalue error against the mean of four 2^20-draw runs: over 10 scramblings 0.0015 mean,
    0.0023 worst (2^14: 0.0022, 0.0032; 2^16: 0.0004, 0.0007). The pseudo-random reference it
    replaces (400 000 draws) had 0.0068 mean and 0.0115 at the 99.9 % point of the Wishart
    distribution: this one is 4x closer to the truth for 1/12 of the draws. (The first-order
    covariance is 0.0008 from the 2^20 reference: the bound 0.02 is all margin for noise.)"""
    _, means, joint, _ = correlated_chain()
    return mc_chain(means, joint, 2, 1 << 15)


def test_transform_chain_against_monte_carlo_within_2_percent():
    g, _, joint, _ = correlated_chain()
    sample = chain_reference()
    d = g.derivation("n0", "n5")
    assert [h.forward for h in d.hops] == [True, True, False, True, True]
    rot_sigma = np.sqrt(np.diag(joint)[3::6])
    assert np.all(rot_sigma < 1 * DEG)  # sub-degree
    assert whitened_error(d.value.covariance, sample) < 0.02
    # the Monte Carlo method of gsv itself (pseudo-random draws) agrees with the same
    # reference. n: its whitened error at 300 000 draws is below 0.0133 in 99.9 % of Wishart
    # draws; with the reference's 0.0023 that is 0.0156, no more than the 0.0159 (99.9 %) of the
    # two independent 400 000-draw estimates this test compared before
    mc = d.evaluate(method="monte_carlo", samples=300_000, seed=1).covariance
    assert whitened_error(mc, sample) < 0.02


def test_the_checks_can_fail():
    """Dropping the dependencies, or +Ad for the inverted hop, misses the same reference."""
    g, _, joint, edges = correlated_chain()
    sample = chain_reference()
    independent = gsv.BasisGSV("independent", gsv.Transform)
    for e in edges:
        independent.add_edge(e.frm, e.to, e.source)
    no_deps = independent.derivation("n0", "n5").value.covariance
    assert whitened_error(no_deps, sample) > 0.1
    # +Ad instead of -Ad for the inverted hop: J_i = +Ad(P_i)
    d = g.derivation("n0", "n5")
    prefix = np.eye(4)
    jac = []
    for h in d.hops:
        v = h.edge.source
        f = v.params if h.forward else v.inv().params
        before = prefix
        prefix = prefix @ f
        jac.append(gsv.Transform.core.new(before if h.forward else prefix, None).adjoint())
    order = [edges.index(h.edge) for h in d.hops]
    J = np.concatenate([jac[order.index(k)] for k in range(5)], axis=1)
    wrong = J @ joint @ J.T
    assert whitened_error(wrong, sample) > 0.1
    jac[2] = -jac[2]
    J = np.concatenate([jac[order.index(k)] for k in range(5)], axis=1)
    assert whitened_error(J @ joint @ J.T, sample) < 0.02  # with the minus sign it matches


def test_paper_scalar_example_against_monte_carlo():
    """A • B = A - B: σ² = σA² + σB² - 2 cov(A, B)."""
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("ref", "A", gsv.Offset(5.0, 0.04))
    b = g.add_edge("ref", "B", gsv.Offset(3.0, 0.09))
    g.set_dependency(a, b, 0.05)
    r = g.relationship("B", "A")
    # 2^14 scrambled Sobol draws: relative variance error over 10 scramblings (offline) mean
    # 1.1e-4, worst 1.9e-4; the 1 000 000 pseudo-random draws used before: mean 8.5e-4, worst
    # 2.3e-3 (6 seeds)
    s = np.array([5.0, 3.0]) + sobol_mvn(np.array([[0.04, 0.05], [0.05, 0.09]]), 1 << 14, seed=3)
    mc = np.var(s[:, 0] - s[:, 1])
    assert abs(float(r.variance) / mc - 1) < 0.02
    assert float(r.variance) == pytest.approx(0.04 + 0.09 - 0.1)
    # without the dependency the variance is 0.13: far outside
    g.remove_dependency(a, b)
    assert abs(float(g.relationship("B", "A").variance) / mc - 1) > 0.5


def test_voltage_chain_three_correlations_against_monte_carlo():
    g = gsv.BasisGSV("v", gsv.Offset)
    e1 = g.add_edge("ground", "bus", gsv.Offset(28.0, 0.05))
    e2 = g.add_edge("chassis", "bus", gsv.Offset(27.5, 0.04))  # walked backwards
    e3 = g.add_edge("chassis", "grid", gsv.Offset(1200.0, 0.2))
    cov = np.array([[0.05, 0.02, 0.05], [0.02, 0.04, -0.03], [0.05, -0.03, 0.2]])
    g.set_dependencies({(e1, e2): cov[0, 1], (e1, e3): cov[0, 2], (e2, e3): cov[1, 2]})
    d = g.derivation("ground", "grid")
    assert [h.forward for h in d.hops] == [True, False, True]
    # 2^14 scrambled Sobol draws: relative variance error over 10 scramblings (offline) mean
    # 1.0e-4, worst 2.6e-4; the 1 000 000 pseudo-random draws used before: mean 2.0e-3, worst
    # 3.5e-3 (6 seeds)
    s = np.array([28.0, 27.5, 1200.0]) + sobol_mvn(cov, 1 << 14, seed=8)
    derived = s[:, 0] - s[:, 1] + s[:, 2]
    assert abs(float(d.value.variance) / np.var(derived) - 1) < 0.02
    assert float(d.value.value) == pytest.approx(1200.5)
    mc = d.evaluate(method="monte_carlo", samples=200_000, seed=2)
    assert abs(float(mc.variance) / np.var(derived) - 1) < 0.02
    # the same check fails without the dependencies, or with +1 for the inverted hop
    no_deps = 0.05 + 0.04 + 0.2
    assert abs(no_deps / np.var(derived) - 1) > 0.05
    j_wrong = np.array([1.0, 1.0, 1.0])  # +J for the backward hop
    assert abs(j_wrong @ cov @ j_wrong / np.var(derived) - 1) > 0.05
    j_right = np.array([1.0, -1.0, 1.0])
    assert abs(j_right @ cov @ j_right / float(d.value.variance) - 1) < 1e-12


# ---------------------------------------------------------------------- higher order


def test_fourth_order_matches_pytransform3d():
    rng = np.random.default_rng(4)
    for _ in range(5):
        t1 = random_transform(rng, ())
        t2 = random_transform(rng, ())
        c1 = random_spd(rng, (), 6, 0.1)
        c2 = random_spd(rng, (), 6, 0.1)
        m, c = compound_fourth_order(t1.params, c1, t2.params, c2)
        # pytransform3d's A2B is gsv's T_B_A: T_1_2 is its "2 → 1", and B2C is left-multiplied
        m_pt, c_pt = concat_globally_uncertain_transforms(
            t2.params, gc.to_pytransform3d(t2, c2), t1.params, gc.to_pytransform3d(t1, c1))
        assert np.allclose(m, m_pt)
        assert np.allclose(c, gc.from_pytransform3d(t1 @ t2, c_pt), atol=1e-14)


def test_fourth_order_closer_to_monte_carlo_at_ten_degrees():
    big = np.diag([0.1**2] * 3 + [(10 * DEG) ** 2] * 3)
    g = gsv.BasisGSV("g", gsv.Transform)
    g.add_edge("A", "B", gsv.Transform.from_components(
        [1.0, 2.0, 0.0], Rotation.from_euler("z", 40, degrees=True), big))
    g.add_edge("C", "B", gsv.Transform.from_components(
        [0.5, -1.0, 2.0], Rotation.from_euler("x", 30, degrees=True), big * 1.5))
    g.add_edge("C", "D", gsv.Transform.from_components(
        [2.0, 0.0, 1.0], Rotation.from_euler("y", -20, degrees=True), big))
    d = g.derivation("A", "D")
    # n: the first-order error is ~0.27 and the fourth-order one ~0.01 at any n; 50 000 samples
    # of 6 dof put the sampling noise of a whitened eigenvalue below 0.035 (99.9 % of Wishart
    # draws), far inside the gap between them and far from the 0.02 bound on the first order
    mc = d.evaluate(method="monte_carlo", samples=50_000, seed=3).covariance
    first = whitened_error(d.value.covariance, mc)
    fourth = whitened_error(d.evaluate(method="fourth").covariance, mc)
    assert fourth < first
    assert first > 0.02  # first order is visibly off at 10°
    with pytest.raises(gsv.InvalidRelationshipError, match="independent edges"):
        g.set_dependency(g.edges[0], g.edges[1], np.eye(6) * 1e-4)
        d.evaluate(method="fourth")
    volts = gsv.BasisGSV("v", gsv.Offset)
    volts.add_edge("a", "b", gsv.Offset(1.0, 1.0))
    with pytest.raises(gsv.InvalidRelationshipError, match="SE\\(3\\)"):
        volts.derivation("a", "b").evaluate(method="fourth")
    with pytest.raises(ValueError, match="method must be"):
        volts.derivation("a", "b").evaluate(method="second")


# ---------------------------------------------------------------------- conversions


def test_right_perturbation_conversion_by_sampling():
    rng = np.random.default_rng(6)
    T = random_transform(rng, (), cov=False)
    c_right = random_spd(rng, (), 6, 0.01)
    # n = 2^13 scrambled Sobol draws: largest whitened eigenvalue error against two 2^20-draw
    # runs, over 10 scramblings (offline), mean 0.0012, worst 0.0022; the 200 000 pseudo-random
    # draws used before: mean 0.0104, worst 0.0134 (6 seeds); the conversion is exact (4e-6)
    xi_r = sobol_mvn(c_right, 1 << 13, seed=6)
    samples = T.as_matrix() @ se3_exp(xi_r)  # T Exp(xi_r), in numpy (helpers)
    left = se3_log(samples @ se3_inv(T.as_matrix()))
    assert whitened_error(gc.from_right(T, c_right), np.cov(left.T)) < 0.02
    c_left = gc.from_right(T, c_right)
    assert np.allclose(gc.to_right(T, c_left), c_right)
    assert np.allclose(gc.from_gtsam(T, gc.to_gtsam(T, c_left)), c_left)
    assert np.allclose(gc.from_manif(T, gc.to_manif(T, c_left)), c_left)
    assert np.allclose(gc.swap_order(gc.swap_order(c_left)), c_left)
    assert np.allclose(gc.to_gtsam(T, c_left)[:3, :3], c_right[3:, 3:])  # (omega, v) first


def test_ros_pose_covariance_by_sampling():
    """ROS: position additive in the parent frame, rotation about the fixed axes."""
    rng = np.random.default_rng(7)
    T = random_transform(rng, (), cov=False)
    c = random_spd(rng, (), 6, 0.01)
    # n = 2^13 scrambled Sobol draws: error against two 2^20-draw runs over 10 scramblings
    # (offline) mean 0.0013, worst 0.0021; the 200 000 pseudo-random draws used before: mean
    # 0.0108, worst 0.0135 (6 seeds). The first-order conversion itself is 0.0139 off, bound 0.03
    xi = sobol_mvn(c, 1 << 13, seed=7)
    s = se3_exp(xi) @ T.as_matrix()  # in numpy (helpers)
    dpos = s[:, :3, 3] - T.translation
    drot = Rotation.from_matrix(s[:, :3, :3] @ T.rotation.inv().as_matrix()).as_rotvec()
    ros = gc.to_ros_pose_covariance(T, c)
    assert whitened_error(ros, np.cov(np.hstack([dpos, drot]).T)) < 0.03
    assert np.allclose(gc.from_ros_pose_covariance(T, ros.ravel()), c)


# ---------------------------------------------------------------------- Gain


def test_gain_is_exact_in_log_form():
    amp = gsv.Gain.from_db(30.0, 0.5)
    cable = gsv.Gain.from_db(-2.0, 0.2)
    chain = amp @ cable
    assert float(chain.db) == pytest.approx(28.0)
    assert float(chain.db_std) == pytest.approx(np.hypot(0.5, 0.2))
    assert float(chain.linear) == pytest.approx(10 ** 2.8)
    assert float(amp.inv().db) == pytest.approx(-30.0)
    # exact, not first order: the log-normal product's median and spread
    rng = np.random.default_rng(1)
    la = rng.normal(np.log(10**3), amp.db_std / (10 / np.log(10)), 1_000_000)
    lc = rng.normal(np.log(10**-0.2), cable.db_std / (10 / np.log(10)), 1_000_000)
    assert np.median(np.exp(la + lc)) == pytest.approx(float(chain.linear), rel=2e-3)
    with pytest.raises(gsv.InvalidValueError, match="> 0"):
        gsv.Gain(-1.0)


# ---------------------------------------------------------------------- using uncertainty


def test_arbitration_by_certainty_with_correlated_arm_joints():
    """A common A-to-D bias correlates the arm joints; the chain's uncertainty grows, so the
    proximity sensor wins at a sigma where it lost without the bias."""
    base = rover_arm.build(proximity_sigma=0.0244)
    biased = rover_arm.build(proximity_sigma=0.0244, adc_bias=np.radians(2.0))
    assert base.frames.derivation("D", "E").path == ("D", "C", "B", "A", "E")
    assert biased.frames.derivation("D", "E").path == ("D", "E")
    chain = biased.frames.derivation("D", "E", accept=lambda d: len(d) == 4)
    indep = gsv.CompositeGSV("indep", [biased.pgsv1, biased.bgsv2, biased.bgsv3])
    arm = gsv.BasisGSV("arm, no dependencies", gsv.Transform)
    for e in biased.arm_edges:
        arm.add_edge(e.frm, e.to, e.source)
    indep.add_constituent(arm)
    no_dep = indep.derivation("D", "E", accept=lambda d: len(d) == 4)
    # the correlated bias adds up along the chain: more than the independent sum
    assert np.trace(chain.value.covariance) > np.trace(no_dep.value.covariance)


def test_budget_adds_up():
    g, *_ = correlated_chain()
    d = g.derivation("n0", "n5")
    b = d.budget()
    total = sum(t.covariance for t in b.terms)
    assert np.allclose(total, d.value.covariance, atol=1e-12)
    assert sum(t.fraction for t in b.terms) == pytest.approx(1.0)
    assert len([t for t in b.terms if t.kind == "edge"]) == 5
    assert len([t for t in b.terms if t.kind == "dependency"]) == 10
    assert "uncertainty budget" in str(b)


def test_budget_names_the_estimate_to_improve():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("a", "b", gsv.Offset(1.0, 0.01))
    big = g.add_edge("b", "c", gsv.Offset(1.0, 0.5))
    g.add_edge("c", "d", gsv.Offset(1.0, 0.02))
    b = g.derivation("a", "d").budget()
    assert b.terms[0].edges == (big,)
    assert b.terms[0].fraction == pytest.approx(0.5 / 0.53)


def test_fusion_known_answers():
    g = gsv.BasisGSV("v", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 0.2))
    g.add_edge("A", "B", gsv.Offset(1.4, 0.2))
    f = g.fuse("A", "B")
    assert float(f.value.variance) == pytest.approx(0.1)  # half of each
    assert float(f.value.value) == pytest.approx(1.2)
    # a shared edge is not double counted: A→B (var 2) then two equal B→C branches (var 1)
    h = gsv.BasisGSV("h", gsv.Offset)
    h.add_edge("A", "B", gsv.Offset(1.0, 2.0))
    h.add_edge("B", "C", gsv.Offset(1.0, 1.0))
    h.add_edge("B", "C", gsv.Offset(1.0, 1.0))
    assert float(h.fuse("A", "C").value.variance) == pytest.approx(2.5)
    # Transform: two independent equal measurements of one pose
    t = gsv.BasisGSV("t", gsv.Transform)
    c = np.diag([1e-4] * 3 + [1e-5] * 3)
    t.add_edge("a", "b", gsv.Transform.from_components([1.0, 0.0, 0.0], covariance=c))
    t.add_edge("a", "b", gsv.Transform.from_components([1.002, 0.0, 0.0], covariance=c))
    ft = t.fuse("a", "b")
    assert np.allclose(ft.value.covariance, c / 2, rtol=1e-6)
    assert np.allclose(ft.value.translation, [1.001, 0, 0], atol=1e-9)
    assert 0.0 < float(ft.p_value) <= 1.0


def grid_graph(k=3, corrupt=None, seed=0):
    rng = np.random.default_rng(seed)
    g = gsv.BasisGSV("grid", gsv.Transform)
    pos = {}
    for i in range(k):
        for j in range(k):
            pos[(i, j)] = np.array([i * 2.0, j * 2.0, 0.0])
    cov = np.diag([1e-4] * 3 + [1e-6] * 3)
    target = None
    for i in range(k):
        for j in range(k):
            for di, dj in ((1, 0), (0, 1)):
                if i + di < k and j + dj < k:
                    a, b = (i, j), (i + di, j + dj)
                    off = pos[b] - pos[a] + rng.normal(size=3) * 1e-3
                    if (a, b) == corrupt:
                        off = off + np.array([0.3, 0.0, 0.0])
                    e = g.add_edge(f"{a}", f"{b}",
                                   gsv.Transform.from_components(off, covariance=cov))
                    if (a, b) == corrupt:
                        target = e
    return g, target


def test_loop_consistency_ranks_the_corrupted_edge_first():
    clean, _ = grid_graph()
    report = clean.consistency_report()
    assert len(report.cycles) == 4 and not report.inconsistent
    bad, target = grid_graph(corrupt=((1, 1), (2, 1)))
    report = bad.consistency_report()
    assert len(report.inconsistent) >= 1
    assert report.suspects[0][0] is target
    assert "edges most likely at fault" in str(report)


def test_compare_two_derivations():
    arm = rover_arm.build(proximity_sigma=0.001)
    ds = arm.frames.derivations("D", "E", n=2)
    r = gsv.compare(ds[0], ds[1])
    assert r.dof == 6 and bool(r.consistent())
    # the residual is the loop D→E→A→B→C→D: the proximity bias shows up in it
    assert np.linalg.norm(r.residual[:3]) == pytest.approx(0.003, rel=0.2)
    # shared edges cancel: a derivation compared with itself is exactly consistent
    same = gsv.compare(ds[1], ds[1])
    assert np.allclose(same.residual, 0) and float(same.mahalanobis2) == pytest.approx(0, abs=1e-9)


def test_points_vectors_tensors_of_reference():
    g = gsv.BasisGSV("frames", gsv.Transform)
    T = gsv.Transform.from_components([1.0, 2.0, 3.0], Rotation.from_euler("z", 30, degrees=True),
                                      np.diag([1e-4] * 3 + [1e-4] * 3))
    g.add_edge("A", "B", T)
    p = g.express(gsv.Point("B", [1.0, 0.0, 0.0], np.eye(3) * 1e-4), "A")
    assert np.allclose(p.coords, T.apply([1.0, 0.0, 0.0]))
    v = g.express(gsv.Vector("B", [0.0, 1.0, 0.0]), "A")
    assert np.allclose(v.components, T.rotate([0.0, 1.0, 0.0]))
    inertia = np.diag([10.0, 20.0, 30.0])
    ten = g.express(gsv.Tensor("B", inertia), "A")
    r = T.rotation.as_matrix()
    assert np.allclose(ten.matrix, r @ inertia @ r.T)
    # quasi-Monte Carlo check of the point's covariance: 2^13 scrambled Sobol draws of the pose
    # error and the point's error together. Their error against two 2^20-draw runs, over 10
    # scramblings (offline): whitened 0.0009 mean, 0.0015 worst, vector covariance 5e-8 and 1e-7;
    # the 200 000 pseudo-random draws used before: 0.0066 and 0.0082, 2.6e-7 and 3.6e-7
    joint = np.zeros((9, 9))
    joint[:6, :6], joint[6:, 6:] = T.covariance, np.eye(3) * 1e-4
    x = sobol_mvn(joint, 1 << 13, seed=9)
    xi, pb = x[:, :6], np.array([1.0, 0.0, 0.0]) + x[:, 6:]
    Ts = se3_exp(xi) @ T.as_matrix()  # in numpy (helpers)
    moved = np.einsum("nij,nj->ni", Ts[:, :3, :3], pb) + Ts[:, :3, 3]
    assert whitened_error(p.covariance, np.cov(moved.T)) < 0.02
    vs = Ts[:, :3, 1]  # C (0, 1, 0)
    assert np.allclose(np.cov(vs.T), v.covariance, atol=3e-6)
    with pytest.raises(gsv.InvalidRelationshipError):
        gsv.BasisGSV("v", gsv.Offset).express(gsv.Point("a", [0, 0, 0]), "a")


def test_lander_torque_example():
    lander = lt.build()
    levels = np.array([1.0, 0.0, 1.0, 0.0])
    for t in (0.0, 60.0, 120.0):
        tau = lt.torques(lander, t, levels)
        assert np.allclose(tau.sum(axis=0), [0.0, 0.0, 2 * lt.THRUST * lt.RADIUS], atol=1e-9)
        # RT1 by hand: COM from the masses, the thruster from its calibration
        m = float(lander.propellant.at(t).value)
        com = (lt.DRY_MASS * lt.DRY_COM + m * lt.TANK) / (lt.DRY_MASS + m)
        rt1 = lander.frames.relationship("SC", "RT1")
        arm = rt1.translation - com
        force = rt1.rotate([0.0, 0.0, 1.0])
        assert np.allclose(tau[0], np.cross(arm, force) * lt.THRUST, atol=1e-12)
    # a single thruster: its torque has a yaw component and the COM lever arm changes with fuel
    one = np.array([1.0, 0.0, 0.0, 0.0])
    t0, t1 = lt.torques(lander, 0.0, one)[0], lt.torques(lander, 120.0, one)[0]
    assert not np.allclose(t0, t1)
    assert np.linalg.norm(t0[:2]) > 1.0  # the thruster sits above the COM: pitch/roll too
    arm = lander.frames.express(gsv.Point("RT1", [0, 0, 0]), "COM", t=0.0)
    assert np.all(np.sqrt(np.diag(arm.covariance)) < 0.005)


def test_dependency_validation():
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("r", "a", gsv.Offset(1.0, 1.0))
    b = g.add_edge("a", "b", gsv.Offset(1.0, 1.0))
    c = g.add_edge("b", "c", gsv.Offset(1.0, 1.0))
    with pytest.raises(gsv.CovarianceError, match="joint covariance of r→a"):
        g.set_dependency(a, b, 1.5)
    # each pair is valid, the three together are not (correlations 0.9, 0.9, -0.9)
    with pytest.raises(gsv.CovarianceError, match="3 correlated edges indefinite"):
        g.set_dependencies({(a, b): 0.9, (a, c): 0.9, (b, c): -0.9})
    assert g.dependency(a, b) is None  # all or nothing
    g.set_dependency(a, b, 0.9)
    g.set_dependency(a, c, 0.9)
    g.set_dependency(b, c, -0.9)  # accepted pair by pair ...
    assert float(g.relationship("r", "b").variance) == pytest.approx(2 + 2 * 0.9)
    with pytest.raises(gsv.CovarianceError, match="not positive semi-definite .* a→b"):
        g.relationship("r", "c")  # ... and refused when a derivation assembles all three
    g.remove_dependency(b, c)
    with pytest.raises(gsv.CovarianceError, match="removing any one of these restores it"):
        g.relationship("r", "c")  # 0.9 and 0.9 with b, c uncorrelated: still impossible
    g.remove_dependency(a, c)
    assert float(g.relationship("r", "c").variance) == pytest.approx(3 + 2 * 0.9)


def test_time_varying_dependency():
    g = gsv.BasisGSV("v", gsv.Offset)
    a = g.add_edge("r", "a", gsv.Offset(1.0, 1.0))
    b = g.add_edge("r", "b", gsv.Offset(1.0, 1.0))
    g.set_dependency(a, b, gsv.MatrixTimeline([0.0, 10.0], [[[0.0]], [[0.8]]]))
    v = g.relationship("a", "b", t=np.array([0.0, 5.0, 10.0]))
    assert np.allclose(v.variance, [2.0, 1.2, 0.4])
    with pytest.raises(gsv.TimeRequiredError, match="time-varying"):
        g.relationship("a", "b")


def _mixed_fourth_graph(scale):
    """constant (with covariance) → sampled (with covariance) → constant stored backwards."""
    rng = np.random.default_rng(21)
    g = gsv.BasisGSV("mixed", gsv.Transform)
    g.add_edge("A", "B", random_transform(rng, ()).with_covariance(random_spd(rng, (), 6, scale)))
    sv = gsv.StateVariable("B.C", gsv.Transform)
    times = np.arange(0.0, 11.0)
    vals = random_transform(rng, (11,), cov=False)
    sv.update_many(times, vals.with_covariance(random_spd(rng, (11,), 6, scale)))
    g.add_edge("B", "C", sv)
    g.add_edge("D", "C", random_transform(rng, ()).with_covariance(random_spd(rng, (), 6, scale)))
    return g


@pytest.mark.parametrize("shape", [(), (1,), (3,), (3, 2)])
def test_fourth_order_on_mixed_constant_and_sampled_paths(shape):
    """A constant edge before a sampled one at a batch of times (a raw numpy error before): the
    batch equals each time alone, pytransform3d's compounding of the same factors, and the
    first-order result at small σ."""
    g = _mixed_fourth_graph(0.01)
    times = np.linspace(0.5, 9.5, int(np.prod(shape))).reshape(shape) if shape else 4.25
    d = g.derivation("A", "D", t=times)
    fourth = d.evaluate(times, method="fourth").covariance
    assert fourth.shape == shape + (6, 6)
    first = d.value.covariance
    assert np.max(np.abs(fourth - first)) < 0.01 * np.max(np.abs(first))
    flat_t = np.ravel(times)
    flat_c = fourth.reshape(-1, 6, 6)
    for k, t in enumerate(flat_t):
        alone = d.evaluate(float(t), method="fourth").covariance
        assert np.allclose(flat_c[k], alone, rtol=1e-10, atol=1e-16)
        # pytransform3d, hop by hop (its A2B is gsv's T_B_A, so the later factor comes first)
        factors = [h.edge.value_at(float(t), inverted=not h.forward) for h in d.hops]
        mean, cov = factors[0].with_covariance(None), factors[0].covariance
        for f in factors[1:]:
            m_pt, c_pt = concat_globally_uncertain_transforms(
                f.params, gc.to_pytransform3d(f, f.covariance),
                mean.params, gc.to_pytransform3d(mean, cov))
            mean = mean @ f.with_covariance(None)
            assert np.allclose(m_pt, mean.params)
            cov = gc.from_pytransform3d(mean, c_pt)
        assert np.allclose(flat_c[k], cov, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize("shape", [(3000,), (60, 50)])
def test_fourth_order_over_many_times_is_chunked(monkeypatch, shape):
    """method='fourth' at more times than a chunk (shrunk here to 64 times) gives each time's
    own result, in the batch's shape, and its working memory is that of a chunk (at once it took
    kilobytes per time and hop: gigabytes for a million times)."""
    import tracemalloc

    import gsv.derive._plan as plan

    monkeypatch.setattr(plan, "FOURTH_CHUNK", 64)
    g = _mixed_fourth_graph(0.01)
    times = np.linspace(0.5, 9.5, int(np.prod(shape))).reshape(shape)
    d = g.derivation("A", "D", t=4.25)
    tracemalloc.start()
    try:
        v = d.evaluate(times, method="fourth")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert v.covariance.shape == shape + (6, 6) and v.translation.shape == shape + (3,)
    # the results (about 1 KB per time) and one chunk's work (at once: 5 KB per time here)
    assert peak < 2_000 * times.size + 500_000
    flat = v.covariance.reshape(-1, 6, 6)
    for k in (0, 63, 64, 1500, times.size - 1):
        alone = d.evaluate(float(times.flat[k]), method="fourth")
        assert np.allclose(flat[k], alone.covariance, rtol=1e-12, atol=1e-18)
        assert np.allclose(v.as_matrix().reshape(-1, 4, 4)[k], alone.as_matrix(), rtol=1e-12)


def test_fourth_order_differs_from_first_at_large_sigma_on_mixed_paths():
    """The check above can fail: at 0.3 (rad, m) scale the two methods part."""
    g = _mixed_fourth_graph(0.3)
    times = np.array([1.0, 2.0])
    d = g.derivation("A", "D", t=times)
    fourth = d.evaluate(times, method="fourth").covariance
    assert np.max(np.abs(fourth - d.value.covariance)) > 0.01 * np.max(np.abs(d.value.covariance))


@pytest.mark.parametrize("shape", [(), (1,), (3, 2)])
def test_points_vectors_tensors_copy_and_freeze_their_inputs(shape):
    rng = np.random.default_rng(2)
    coords = rng.normal(size=(*shape, 3))
    cov3 = random_spd(rng, shape, 3, 0.01)
    mat = rng.normal(size=(*shape, 3, 3))
    cov9 = random_spd(rng, shape, 9, 0.01)
    made = [gsv.Point("B", coords, cov3), gsv.Vector("B", coords, cov3),
            gsv.Tensor("B", mat, cov9)]
    keep = [x.copy() for x in (coords, cov3, mat, cov9)]
    g = gsv.BasisGSV("frames", gsv.Transform)
    g.add_edge("A", "B", random_transform(rng, ()))
    before = [g.express(q, "A") for q in made]
    for x in (coords, cov3, mat, cov9):
        x[...] = 7.0  # the caller's arrays change ...
    for q, (a, c) in zip(made, [(keep[0], keep[1]), (keep[0], keep[1]), (keep[2], keep[3])],
                         strict=True):
        arrays = [getattr(q, n) for n in ("coords", "components", "matrix") if hasattr(q, n)]
        assert np.array_equal(arrays[0], a) and np.array_equal(q.covariance, c)  # ... not these
        for arr in (arrays[0], q.covariance):
            assert not arr.flags.writeable
            with pytest.raises(ValueError, match="read-only"):
                arr[...] = 0.0
    after = [g.express(q, "A") for q in made]
    for b, a in zip(before, after, strict=True):
        assert np.array_equal(b.covariance, a.covariance)
        out = next(getattr(a, n) for n in ("coords", "components", "matrix") if hasattr(a, n))
        assert not out.flags.writeable and not a.covariance.flags.writeable


# ---------------------------------------------------------------------- printouts in units


class _UnitPose(Pose2D):
    """A user type stating its uncertainty in its own units."""

    __slots__ = ()

    class _Core(type(Pose2D.core)):
        def uncertainty_terms(self, params, covariance):
            var = np.clip(np.diagonal(covariance), 0.0, None)
            return [("x", float(np.sqrt(var[0])), "m"), ("y", float(np.sqrt(var[1])), "m"),
                    ("heading", float(np.degrees(np.sqrt(var[2]))), "deg")]

    core = _Core()


def _unit_chain(cls):
    g = gsv.BasisGSV("plan", cls)
    a = g.add_edge("map", "robot", cls(np.array([2.0, 1.0, 0.3]), np.diag([0.04, 0.0, 0.0])))
    b = g.add_edge("robot", "lidar", cls(np.array([0.2, 0.0, 0.0]),
                                         np.diag([0.0, 0.0, 1e-4])))
    tiny = g.add_edge("lidar", "beam", cls(np.array([1.0, 0.0, 0.0]), np.eye(3) * 1e-40))
    return g, a, b, tiny


def test_budget_prints_in_the_types_units_and_hides_zero_terms():
    g, *_ = _unit_chain(_UnitPose)
    d = g.derivation("map", "beam")
    text = str(d.budget())
    lines = text.splitlines()
    line_a = next(x for x in lines if "map→robot" in x)
    line_b = next(x for x in lines if "robot→lidar" in x)
    # map→robot is uncertain in x only: its y and heading terms are zero and not printed
    assert "x 0.2 m" in line_a and "y " not in line_a and "heading" not in line_a
    # robot→lidar: a heading of 0.573° and, moved by the map→robot heading, some x and y
    assert f"heading {np.degrees(0.01):.4g} deg" in line_b
    assert not any("lidar→beam" in x for x in lines)  # 1e-40: numerically zero
    assert "1 term numerically zero, not shown" in text
    assert "xi[" not in text
    # the total in the header, in units: σ of the derived value
    v = d.value
    heading = np.degrees(np.sqrt(v.covariance[2, 2]))
    assert f"heading {heading:.4g} deg" in lines[0]


class _BarePose(Pose2D):
    """Pose2D without its own uncertainty_terms: the base's per-coordinate report."""

    class _Core(type(Pose2D.core)):
        uncertainty_terms = gsv.RelationshipCore.uncertainty_terms

    core = _Core()


def test_budget_base_terms_are_per_coordinate():
    assert _BarePose.core.uncertainty_terms(np.zeros(3), np.eye(3))[0] == ("xi[0]", 1.0, "")
    g, *_ = _unit_chain(_BarePose)
    text = str(g.derivation("map", "beam").budget())
    assert "xi[0] 0.2" in text and "xi[2] 0.01" in text
    assert "1 term numerically zero" in text


@pytest.mark.parametrize("cls", ALL_TYPES, ids=lambda c: c.__name__)
@pytest.mark.parametrize("shape", [(), (3, 2)])
def test_printouts_use_each_types_uncertainty_terms(cls, shape):
    """Budget, fusion and consistency printouts name each quantity of the type's own
    uncertainty_terms (whatever units the type chooses) and nothing else."""
    rng = np.random.default_rng(8)
    g = gsv.BasisGSV("g", cls)
    sv = gsv.StateVariable("sv", cls)
    for t in (0.0, 10.0):
        sv.update(t, MAKERS[cls](rng, ()))
    g.add_edge("a", "b", MAKERS[cls](rng, ()))
    g.add_edge("b", "c", sv)
    g.add_edge("a", "c", MAKERS[cls](rng, ()))
    times = np.linspace(1.0, 9.0, int(np.prod(shape))).reshape(shape) if shape else 5.0
    d = g.derivation("a", "c", t=times, accept=lambda d: len(d) == 2)
    v = d.value
    flat_p = v.params.reshape((-1,) + cls.param_shape)
    flat_c = v.covariance.reshape((-1, cls.dof, cls.dof))
    terms = cls.core.uncertainty_terms(flat_p[0], flat_c[0])
    names = [q for q, std, _ in terms if std > 0]
    text = str(d.budget())
    head = text.splitlines()[0]
    for q, _, unit in terms:
        if q in names:
            assert q in head and (unit in head)
    if not cls.core.paths_agree:  # route qualities: each path its own route, never fused
        for call in (lambda: g.fuse("a", "c", t=times),
                     lambda: g.consistency_report(t=times)):
            with pytest.raises(gsv.InvalidArgumentError, match="route qualities"):
                call()
        return
    fused = str(g.fuse("a", "c", t=times))
    assert fused.startswith("fusion of 2 derivations of a → c")
    for q in names:
        assert q in fused
    report = str(g.consistency_report(t=times, alpha=0.9999999))  # every cycle inconsistent
    line = next(x for x in report.splitlines() if "inconsistent:" in x)
    ident = np.broadcast_to(cls.core.identity_params(), flat_c.shape[:1] + cls.param_shape)
    cycle = g.consistency_report(t=times, alpha=0.9999999).cycles[0]
    rc = cycle.covariance.reshape((-1, cls.dof, cls.dof))
    for q, std, _ in cls.core.uncertainty_terms(ident[0], rc[0]):
        assert (q in line) == (std > 0)


# ---------------------------------------------------------------------- fourth order stays PSD


def _ill_conditioned(rng, lo, hi):
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    c = q @ np.diag(10 ** rng.uniform(lo, hi, 6)) @ q.T
    return 0.5 * (c + c.T)


def _fourth_chain(rng, covs):
    g = gsv.BasisGSV("g", gsv.Transform)
    for i, c in enumerate(covs):
        g.add_edge(f"n{i}", f"n{i + 1}", random_transform(rng, (), cov=False).with_covariance(c))
    return g.derivation("n0", f"n{len(covs)}")


def test_fourth_order_covariances_are_psd_or_refused():
    """200 seeded cases with eigenvalues spanning 1e-20..1 (19 indefinite results before): each
    result is PSD (Cholesky succeeds) or refused with CovarianceError naming the remedy."""
    rng = np.random.default_rng(0)
    ok = refused = 0
    for _ in range(200):
        d = _fourth_chain(rng, [_ill_conditioned(rng, -20, 0) for _ in range(3)])
        try:
            c = d.evaluate(method="fourth").covariance
        except gsv.CovarianceError as e:
            assert "not positive semi-definite" in str(e) and "monte_carlo" in str(e)
            refused += 1
            continue
        assert np.linalg.eigvalsh(c)[0] >= 0.0
        np.linalg.cholesky(c)
        ok += 1
    assert refused >= 5 and ok >= 150  # both branches run


def test_fourth_order_round_off_is_clipped():
    """Rank-deficient inputs at small σ: round-off makes some results slightly indefinite
    (-1e-16 of the largest eigenvalue); they are clipped, changing nothing that matters."""
    rng = np.random.default_rng(3)
    clipped = 0
    for _ in range(120):
        covs = []
        for _ in range(2):
            v = rng.normal(size=(6, 2)) * 10 ** rng.uniform(-8, -3)
            covs.append(v @ v.T)
        d = _fourth_chain(rng, covs)
        factors = [h.edge.source for h in d.hops]
        _, raw = compound_fourth_order(factors[0].params, factors[0].covariance,
                                       factors[1].params, factors[1].covariance)
        c = d.evaluate(method="fourth").covariance
        if np.linalg.eigvalsh(raw)[0] < 0:
            clipped += 1
        assert np.linalg.eigvalsh(c)[0] >= 0.0
        assert np.max(np.abs(c - raw)) <= 1e-12 * np.max(np.abs(raw))
    assert clipped >= 3


@pytest.mark.parametrize("shape", [(), (1,), (3, 2)])
def test_project_psd(shape):
    from gsv.derive._methods import project_psd

    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    w = np.array([1.0, 0.5, 1e-3, 1e-8, 0.0, -1e-13])
    c = np.broadcast_to(q @ np.diag(w) @ q.T, (*shape, 6, 6))
    p = project_psd(c, "test")
    assert p.shape == c.shape
    assert np.all(np.linalg.eigvalsh(p)[..., 0] >= 0.0)
    assert np.max(np.abs(p - c)) < 1e-12
    good = random_spd(rng, shape, 6, 0.1)
    assert np.array_equal(project_psd(good, "test"), 0.5 * (good + np.swapaxes(good, -1, -2)))
    w[-1] = -1e-6
    with pytest.raises(gsv.CovarianceError, match=r"smallest eigenvalue -\d(\.\d+)?e-06 of the "
                       r"largest, scaled to unit diagonal"):
        project_psd(np.broadcast_to(q @ np.diag(w) @ q.T, (*shape, 6, 6)), "test")


@pytest.mark.parametrize("shape", [(), (1,), (3, 2)])
def test_fusion_of_exact_estimates(shape):
    """Two exactly known estimates that disagree: chi² = inf, p = 0, inconsistent (it was 0).
    Exact estimates that agree: chi² = 0. Disagreement in an exactly known direction only
    (Transform: exact rotation, uncertain translation) is caught too."""
    times = np.linspace(0.0, 1.0, int(np.prod(shape))).reshape(shape) if shape else 0.5

    def two(first, second, cls=gsv.Offset):
        g = gsv.BasisGSV("g", cls)
        g.add_edge("A", "B", first)
        g.add_edge("A", "B", second)
        g.add_edge("A", "C", first)  # a time-free third node keeps the paths constant
        return g.fuse("A", "B", t=times)

    bad = two(gsv.Offset(1.0), gsv.Offset(1.5))
    assert np.shape(bad.chi2) == shape
    assert np.all(np.isinf(bad.chi2)) and np.all(bad.p_value == 0.0)
    assert not np.any(bad.consistent())
    good = two(gsv.Offset(1.0), gsv.Offset(1.0))
    assert np.all(good.chi2 == 0.0) and np.all(good.consistent())
    # exact in rotation, uncertain in translation: rotations that disagree
    c = np.diag([1e-4] * 3 + [0.0] * 3)
    T = gsv.Transform.from_components
    rot = two(T([1.0, 0, 0], covariance=c),
              T([1.0, 0, 0], Rotation.from_euler("z", 1, degrees=True), covariance=c),
              gsv.Transform)
    assert np.all(np.isinf(rot.chi2))
    # ... and translations that differ within their uncertainty are fine
    ok = two(T([1.0, 0, 0], covariance=c), T([1.01, 0, 0], covariance=c), gsv.Transform)
    assert np.all(np.isfinite(ok.chi2)) and np.allclose(ok.chi2, 0.01**2 / 2e-4)
    assert "χ² = inf" in str(bad)


def test_a_budget_ranks_terms_by_the_quantities_it_prints():
    """Two edges of equal covariance, the first rotated 40°: by position variance the first
    gives 76 %, by attitude each 50 %; the budget ranks it first with 63 % (the mean of its
    shares), printed per quantity (by the trace over ξ it came second, at 38 %: ρ leaves out
    the lever arm)."""
    g = gsv.BasisGSV("b", gsv.Transform)
    c = np.diag([1e-4] * 3 + [1e-3] * 3)
    g.add_edge("A", "B", gsv.Transform.from_components(
        [1.0, 0.0, 0.0], Rotation.from_euler("z", 40, degrees=True), covariance=c))
    g.add_edge("B", "C", gsv.Transform.from_components([1.0, 0.0, 0.0], covariance=c))
    d = g.derivation("A", "C")
    b = d.budget()
    first, second = b.terms
    assert first.label == "A→B [b]"
    pos = [np.trace(gsv.Transform.from_components(
        d.value.translation, covariance=t.covariance).position_covariance()) for t in b.terms]
    assert first.shares["position"] == pytest.approx(pos[0] / sum(pos), rel=1e-9)
    assert first.shares["attitude"] == pytest.approx(0.5, rel=1e-9)
    assert first.fraction == pytest.approx((first.shares["position"] + 0.5) / 2)
    assert first.fraction + second.fraction == pytest.approx(1.0)
    assert "(76%), attitude" in str(b)


def _far_fixes(bias=0.0):
    """Two fixes of a lander 1 737 km from the Moon's centre (25 m / 0.005° and 20 m / 0.02°),
    in two GSVs joined by a composite: (ρ, φ) covariances with condition numbers near 1e14."""
    t = np.array([1.4e6, 0.8e6, -0.6e6])
    q = Rotation.from_euler("xyz", [10, 20, 30], degrees=True)
    a = gsv.Transform.from_components(t, q, position_std=25.0, attitude_std=np.radians(0.005))
    b = gsv.Transform.from_components(t + [bias, 0.0, 0.0], q, position_std=20.0,
                                      attitude_std=np.radians(0.02))
    g1, g2 = gsv.BasisGSV("g1", gsv.Transform), gsv.BasisGSV("g2", gsv.Transform)
    g1.add_edge("MCI", "B", a)
    g2.add_edge("MCI", "B", b)
    return gsv.CompositeGSV("c", [g1, g2]), a


def test_fusion_and_consistency_far_from_the_frames_origin():
    """Far from its frame's origin a pose's (ρ, φ) covariance is ill-conditioned (1e14);
    pseudo-inverses and ranks with default tolerances lost whole directions: the two fixes
    fused to 2e6 m instead of 15.6 m, and a 100 m disagreement scored d² = 8.9 on 4 dof instead
    of 9.76 on 6. Now on the unit-diagonal scaling, exact."""
    c, _ = _far_fixes()
    fused = c.fuse("MCI", "B")
    np.testing.assert_allclose(fused.value.position_std(), 1 / np.sqrt(1 / 25**2 + 1 / 20**2),
                               rtol=1e-6)
    c, _ = _far_fixes(bias=100.0)
    ds = c.derivations("MCI", "B", n=2)
    r = gsv.compare(ds[0], ds[1])
    assert r.dof == 6
    assert float(r.mahalanobis2) == pytest.approx(100.0**2 / (25**2 + 20**2), rel=1e-6)


def test_other_methods_keep_one_far_edges_covariance():
    """One edge 1 737 km out: method='fourth' gives it back unchanged (it rebuilt it from an
    eigen-decomposition: 184 m instead of 30), and method='monte_carlo' samples its 30 m in
    every direction (an eigen-decomposition square root gave 0.3 m on one axis)."""
    a = gsv.Transform.from_components([1.7e6, 0.0, 0.0], Rotation.from_euler("z", 30, degrees=True),
                                      position_std=30.0, attitude_std=np.radians(0.1))
    g = gsv.BasisGSV("one", gsv.Transform)
    g.add_edge("MCI", "B", a)
    d = g.derivation("MCI", "B")
    fourth = d.evaluate(method="fourth")
    np.testing.assert_allclose(fourth.position_std(), a.position_std(), rtol=1e-6)
    mc = d.evaluate(method="monte_carlo", samples=20_000, seed=7)
    np.testing.assert_allclose(mc.position_std(), a.position_std(), rtol=0.04)
    np.testing.assert_allclose(mc.attitude_std(), a.attitude_std(), rtol=0.04)


def test_fuse_over_times_says_which_derivations_it_left_out():
    """A backup fix that starts later has no value at every time of the batch: fuse left it
    out silently ('fusion of 1 derivations'); it counts and says so."""
    g1, g2 = gsv.BasisGSV("g1", gsv.Offset), gsv.BasisGSV("g2", gsv.Offset)
    a = gsv.StateVariable("primary", gsv.Offset)
    a.update_many([0.0, 10.0], gsv.Offset([1.0, 1.0], [1.0, 1.0]))
    b = gsv.StateVariable("backup", gsv.Offset)
    b.update_many([5.0, 10.0], gsv.Offset([1.0, 1.0], [1.0, 1.0]))
    g1.add_edge("x", "y", a)
    g2.add_edge("x", "y", b)
    c = gsv.CompositeGSV("c", [g1, g2])
    over = c.fuse("x", "y", np.array([1.0, 8.0]))
    assert len(over.derivations) == 1 and over.left_out == 1
    assert "1 derivation without a value at every time left out" in str(over)
    both = c.fuse("x", "y", np.array([6.0, 8.0]))
    assert len(both.derivations) == 2 and both.left_out == 0
    assert float(both.value.variance[0]) == pytest.approx(0.5)


def test_scaled_pinv_on_batches_mixing_invertible_singular_and_ill_conditioned():
    """Fusion and consistency invert batches of covariances: directly (Cholesky-checked LU,
    5x faster than an eigen-decomposition) where well conditioned, by the pseudo-inverse at the
    batch elements where not. Every element satisfies the Penrose conditions, and equals numpy's
    pseudo-inverse of its unit-diagonal scaling."""
    from gsv.relations._checks import scaled_pinv, unit_diagonal

    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6))
    good = a @ a.T + 0.1 * np.eye(6)
    low = a[:, :4] @ a[:, :4].T  # rank 4
    ill = np.diag([1e12, 1e-2, 1.0, 3.0, 1e-6, 1.0])  # invertible, unit-diagonal-scaled to I
    q, _ = np.linalg.qr(a)
    near = q @ np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1e-11]) @ q.T  # cond 1e11 after scaling
    zero_row = good.copy()
    zero_row[2, :] = zero_row[:, 2] = 0.0
    batch = np.stack([good, low, ill, near, zero_row, np.zeros((6, 6))])
    for c in (batch, good, low):  # a mixed batch, one invertible, one singular
        x = scaled_pinv(c)
        cn, d = unit_diagonal(c)
        ref = np.linalg.pinv(cn, hermitian=True) / (d[..., :, None] * d[..., None, :])
        np.testing.assert_allclose(x, ref, rtol=1e-6, atol=1e-9 * np.max(np.abs(ref)))
        np.testing.assert_allclose(x, np.swapaxes(x, -1, -2), rtol=1e-12, atol=0)
        scale = np.max(np.abs(c), axis=(-2, -1), keepdims=True) + 1e-300
        # C X C = C to about cond(C)·eps: 1e-5 for the cond-1e11 element, 1e-10 elsewhere
        tol = np.where(np.any(c == near, axis=(-2, -1)), 1e-4, 1e-9)
        miss = np.max(np.abs(c @ x @ c - c) / scale, axis=(-2, -1))
        assert np.all(miss < tol), miss


def test_fusion_over_many_times_equals_fusion_at_each_time():
    """The batched fusion (block sums for Hᵀ S⁻¹ H, direct inverses) equals fusing at each
    time alone, where the covariances change from time to time."""
    def sv(name, seed):
        r = np.random.default_rng(seed)
        s = gsv.StateVariable(name, gsv.Transform)
        n = 12
        cov = np.einsum("nij,nkj->nik", r.normal(size=(n, 6, 6)), r.normal(size=(n, 6, 6)))
        cov = cov @ np.swapaxes(cov, -1, -2) * 1e-3 + 1e-4 * np.eye(6)
        s.update_many(np.linspace(0.0, 11.0, n), gsv.Transform.from_components(
            r.normal(size=(n, 3)), Rotation.from_rotvec(0.3 * r.normal(size=(n, 3))),
            covariance=cov))
        return s

    g = gsv.BasisGSV("g", gsv.Transform)
    for k, (a, b) in enumerate([("A", "B"), ("B", "C"), ("A", "C"), ("C", "D")]):
        g.add_edge(a, b, sv(a + b, k))
    t = np.linspace(0.5, 10.5, 9)
    ds = g.derivations("A", "D", n=2, t=t)
    many = gsv.fuse(ds, t)
    for k, tk in enumerate(t):
        one = gsv.fuse(g.derivations("A", "D", n=2, t=tk), tk)
        np.testing.assert_allclose(many.value.covariance[k], one.value.covariance,
                                   rtol=1e-8, atol=1e-14)
        np.testing.assert_allclose(many.value.as_matrix()[k], one.value.as_matrix(), rtol=1e-9,
                                   atol=1e-12)
        assert float(many.chi2[k]) == pytest.approx(float(one.chi2), rel=1e-7)


def test_fusion_with_an_exactly_known_derivation_takes_its_value():
    """An exact A→B = 1.0 against A→C→B = 1.1 ± √2: the pseudo-inverse of S gave the exact
    derivation no weight (fused 1.1, variance 2, chi² = inf). Rao's unified least squares
    pins it: 1.0, variance 0, chi² = 0.1²/2."""
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0))
    g.add_edge("A", "C", gsv.Offset(0.5, 1.0))
    g.add_edge("C", "B", gsv.Offset(0.6, 1.0))
    f = g.fuse("A", "B")
    assert float(f.value.value) == pytest.approx(1.0, abs=1e-12)
    assert float(f.value.variance) == pytest.approx(0.0, abs=1e-12)
    assert float(f.chi2) == pytest.approx(0.005, rel=1e-9)
    assert f.dof == 1 and bool(f.consistent())


def test_fusion_dof_is_the_rank_and_chi2_its_distribution():
    """Five derivations of one Offset relationship through a graph of cycle rank 3: the
    statistic is chi²(3) (the derivations share edges), not chi²(4) ((m - 1)·d): the mean over
    consistent draws is 3, and each value is the generalized least squares' (solved here)."""
    rng = np.random.default_rng(8)
    pairs = [("A", "B"), ("B", "D"), ("A", "C"), ("C", "D"), ("B", "C"), ("A", "D")]
    var = np.array([1.0, 2.0, 0.5, 1.5, 1.0, 3.0])
    true = {"A": 0.0, "B": 1.0, "C": 2.5, "D": 4.0}
    stats = []
    for _ in range(60):
        g = gsv.BasisGSV("g", gsv.Offset)
        for (a, b), v in zip(pairs, var, strict=True):
            g.add_edge(a, b, gsv.Offset(true[b] - true[a] + rng.normal() * np.sqrt(v), v))
        f = g.fuse("A", "D")
        assert f.dof == 3
        # the reference: the derivations as linear maps of the edges, S = J P Jᵀ, GLS
        ds = f.derivations
        jac = np.array([[sum((1.0 if h.forward else -1.0) for h in d.hops
                             if (h.edge.frm, h.edge.to) == pr) for pr in pairs] for d in ds])
        z = np.array([float(d.value.value) for d in ds])
        s = jac @ np.diag(var) @ jac.T
        h = np.ones((len(ds), 1))
        t = s + h @ h.T
        ti = np.linalg.pinv(t, hermitian=True)
        x = float(np.linalg.solve(h.T @ ti @ h, h.T @ ti @ z)[0])
        r = z - x
        assert float(f.value.value) == pytest.approx(x, rel=1e-9)
        assert float(f.chi2) == pytest.approx(float(r @ ti @ r), rel=1e-7)
        stats.append(float(f.chi2))
    assert 2.0 < np.mean(stats) < 4.2  # chi²(3): mean 3 (60 draws: ±0.3 at one sigma)


def test_fusion_far_from_the_origin_and_through_loops_of_poses():
    """Three independent pose fixes moved 1e7 m out by an exact shift: the fused pose moves
    with them and chi² stays (it became inf at 1e5 m, and the value drifted 0.8 m at 1e7 m:
    the (rho, phi) covariances' lever arm; fusion now works in position/attitude errors). Five
    paths through a pose graph with three loops: chi² finite (the second order of shared edges
    falls outside the first-order range: it was reported as an exact disagreement)."""
    rng = np.random.default_rng(4)

    def fixes(shift):
        """Three fixes of one pose at ``shift`` (1 cm in position, 1 mrad in attitude, drawn
        as stated: the same draws wherever the pose is)."""
        g1, g2, g3 = (gsv.BasisGSV(n, gsv.Transform) for n in ("g1", "g2", "g3"))
        rot = Rotation.from_rotvec([0.1, 0.2, 0.3])
        for g, seed in ((g1, 1), (g2, 2), (g3, 3)):
            r = np.random.default_rng(seed)
            g.add_edge("W", "B", gsv.Transform.from_components(
                np.asarray(shift) + r.normal(size=3) * 0.01,
                Rotation.from_rotvec(r.normal(size=3) * 0.001) * rot,
                position_std=0.01, attitude_std=0.001))
        return gsv.CompositeGSV("c", [g1, g2, g3]).fuse("W", "B")

    near, far = fixes([1.0, 2.0, 3.0]), fixes([1e7, -2e6, 3e6])
    # (the same draws; the chart's second order at 1e7 m, |phi|²|t|/2, moves chi² by 1e-4)
    assert float(far.chi2) == pytest.approx(float(near.chi2), rel=1e-3)
    assert np.isfinite(float(far.chi2)) and far.dof == 12
    moved = far.value.translation - np.array([1e7, -2e6, 3e6])
    np.testing.assert_allclose(moved, near.value.translation - [1.0, 2.0, 3.0], atol=1e-5)
    np.testing.assert_allclose(far.value.position_std(), near.value.position_std(), rtol=1e-3)

    g = gsv.BasisGSV("loops", gsv.Transform)
    truth = {n: gsv.Transform.from_components(rng.normal(size=3),
                                              Rotation.from_rotvec(rng.normal(size=3) * 0.5))
             for n in "ABCD"}
    cov = np.diag([1e-4] * 3 + [1e-6] * 3)
    for a, b in [("A", "B"), ("B", "D"), ("A", "C"), ("C", "D"), ("B", "C"), ("A", "D")]:
        noise = gsv.Transform.exp(rng.multivariate_normal(np.zeros(6), cov))
        g.add_edge(a, b, gsv.Transform.from_components(
            (noise @ truth[a].inv() @ truth[b]).translation,
            (noise @ truth[a].inv() @ truth[b]).rotation, covariance=cov))
    f = g.fuse("A", "D")
    assert len(f.derivations) == 5 and f.dof == 18
    assert np.isfinite(float(f.chi2)) and bool(f.consistent(alpha=1e-4))


def test_a_loop_disagreeing_where_it_is_exactly_known_is_inconsistent():
    """Every edge's attitude exactly known, the loop's rotations 0.5° apart: the pseudo-inverse
    of the loop covariance dropped the attitude residual (d² 0.25, consistent; walked the other
    way 0.51). A residual no uncertainty explains is d² = inf; where the loop closes, d² stays
    finite."""
    def loop(deg):
        g = gsv.BasisGSV("g", gsv.Transform)
        cov = np.diag([1e-2] * 3 + [0.0] * 3)
        g.add_edge("A", "B", gsv.Transform.from_components([1.0, 0.0, 0.0], covariance=cov))
        g.add_edge("B", "C", gsv.Transform.from_components([0.0, 1.0, 0.0], covariance=cov))
        g.add_edge("A", "C", gsv.Transform.from_components(
            [1.0, 1.0, 0.0], Rotation.from_euler("z", deg, degrees=True), covariance=cov))
        return g

    bad = loop(0.5)
    report = bad.consistency_report()
    assert len(report.inconsistent) == 1 and np.isinf(float(report.cycles[0].mahalanobis2))
    ds = bad.derivations("A", "C", n=2)
    assert np.isinf(float(gsv.compare(ds[0], ds[1]).mahalanobis2))
    assert np.isinf(float(gsv.compare(ds[1], ds[0]).mahalanobis2))
    good = loop(0.0)
    assert np.isfinite(float(good.consistency_report().cycles[0].mahalanobis2))
    assert not good.consistency_report().inconsistent


@pytest.mark.parametrize("native", [True, False])
def test_a_batch_never_returns_negative_variances(native):
    """A constant dependency between two edges whose variances dip at t = 5: the joint is not
    PSD on a short window. One time there was refused, but a batch of 20001 times was
    spot-checked at 64 and returned variance -1.78 as a known value. A negative variance
    anywhere in a batch now sends its times to the joint check: the same refusal."""
    s1, s2 = gsv.StateVariable("s1", gsv.Offset), gsv.StateVariable("s2", gsv.Offset)
    for t, v in ((0.0, 1.0), (4.999, 1.0), (5.0, 0.01), (5.001, 1.0), (10.0, 1.0)):
        s1.update(t, gsv.Offset(0.0, v))
        s2.update(t, gsv.Offset(0.0, v))
    g = gsv.BasisGSV("o", gsv.Offset)
    g.set_dependency(g.add_edge("A", "B", s1), g.add_edge("B", "C", s2), -0.9)
    old = gsv.use_native(native)
    try:
        with pytest.raises(gsv.CovarianceError, match="not positive semi-definite"):
            g.relationship("A", "C", t=5.0)
        with pytest.raises(gsv.CovarianceError, match="not positive semi-definite"):
            g.relationship("A", "C", t=np.linspace(0.0, 10.0, 20001))
        fine = g.relationship("A", "C", t=np.linspace(0.0, 4.9, 2001))
        assert np.all(fine.variance >= 0.0)
    finally:
        gsv.use_native(old)


def test_a_consistency_report_evaluates_each_walk_once(monkeypatch):
    """The suspects of a report re-checked every loop once per suspect edge (400 inconsistent
    loops: 42 s in `gsv consistency`); the cycle bases without one edge share most walks with
    the graph's, and each walk's residual is evaluated once. The ranking is the same: the
    corrupted edge among the first (the edges of its one loop tie)."""
    from gsv.analysis import _consistency

    g = gsv.BasisGSV("ladder", gsv.Offset)
    for k in range(30):  # a ladder: 30 rungs, 29 loops
        g.add_edge(f"a{k}", f"b{k}", gsv.Offset(1.0, 0.01))
        if k:
            g.add_edge(f"a{k - 1}", f"a{k}", gsv.Offset(2.0, 0.01))
            g.add_edge(f"b{k - 1}", f"b{k}", gsv.Offset(2.0 + (5.0 if k == 15 else 0.0), 0.01))
    calls = []
    real = _consistency.loop_residual
    monkeypatch.setattr(_consistency, "loop_residual",
                        lambda *a, **k: calls.append(1) or real(*a, **k))
    report = g.consistency_report()
    top = report.suspects[0][1]
    assert "b14→b15 [ladder]" in [e.label() for e, score in report.suspects
                                  if score == pytest.approx(top)]
    n_cycles, n_suspects = len(report.cycles), len(report.suspects)
    # (29 cycles, 74 suspects: 2175 evaluations before, 435 now)
    assert len(calls) < n_cycles * n_suspects / 4
