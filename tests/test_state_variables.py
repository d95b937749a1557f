"""State variables: every input copied, the one-writer rule against the public surface,
replication validated as a whole and applied all or nothing, gaps left by a window refused."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv
from gsv.timelines import (
    ChebyshevTimeline,
    ConstantRateRotation,
    KeplerConic,
    LagrangeTimeline,
    MatrixTimeline,
    PolynomialTimeline,
    ProxyStateVariable,
    SampledTimeline,
)

MU_MARS = 4.282837e13
T = gsv.Transform.from_components


# ---------------------------------------------------------------------- copy at every boundary


def _builders():
    """Each kind built from caller arrays; returns (timeline, [caller arrays], query times)."""
    rng = np.random.default_rng(5)

    def sampled():
        times = np.arange(6.0)
        trans = rng.normal(size=(6, 3))
        cov = np.broadcast_to(np.eye(6) * 1e-3, (6, 6, 6)).copy()
        sv = gsv.StateVariable("s", gsv.Transform)
        sv.update_many(times, T(trans, None, cov))
        return sv, [times, trans, cov], np.array([0.5, 2.25, 5.0])

    def polynomial():
        c = rng.normal(size=(3, 3))
        cov = np.eye(6) * 1e-4
        return PolynomialTimeline(gsv.Transform, c, 0.0, covariance=cov), [c, cov], np.ones(2)

    def polynomial_offset():
        c = np.array([1.0, 2.0, 3.0])
        return PolynomialTimeline(gsv.Offset, c, 0.0), [c], np.array([0.0, 2.0])

    def chebyshev():
        c = rng.normal(size=(2, 4, 3))
        vc = rng.normal(size=(2, 3, 3))
        return (ChebyshevTimeline(gsv.Transform, 0.0, 5.0, c, velocity_coefficients=vc), [c, vc],
                np.array([1.0, 7.0]))

    def lagrange():
        times = np.array([0.0, 1.0, 2.5, 3.0, 4.5])
        pos = rng.normal(size=(5, 3))
        vel = rng.normal(size=(5, 3))
        cov = np.stack([np.eye(6), 2 * np.eye(6)]) * 1e-4
        ct = np.array([0.0, 4.0])
        return (LagrangeTimeline(times, pos, velocities=vel, degree=5, method="hermite",
                                 covariance=(ct, cov)), [times, pos, vel, cov, ct],
                np.array([0.5, 2.0, 4.5]))

    def conic():
        r = np.array([3.6e6, 1e5, 0.0])
        v = np.array([100.0, 3300.0, 500.0])
        sc = np.diag([1e6, 1e6, 1e6, 1.0, 1.0, 1.0])
        return (KeplerConic(r, v, 0.0, MU_MARS, state_covariance=sc), [r, v, sc],
                np.array([0.0, 600.0]))

    def spin():
        w = np.array([0.0, 0.0, 0.1])
        tr = np.array([1.0, 2.0, 3.0])
        q = np.array([0.0, 0.0, 0.0, 1.0])
        return ConstantRateRotation(q, w, 0.0, translation=tr), [w, tr, q], np.array([0.0, 3.0])

    return {"sampled": sampled, "polynomial": polynomial, "polynomial offset": polynomial_offset,
            "chebyshev": chebyshev, "lagrange": lagrange, "conic": conic, "constant rate": spin}


@pytest.mark.parametrize("kind", list(_builders()))
def test_mutating_caller_arrays_changes_nothing(kind):
    tl, arrays, q = _builders()[kind]()
    before = tl.at(q)
    version = tl.version
    for a in arrays:
        a[...] = 7.0  # a caller reuses its buffers
    after = tl.at(q)
    assert np.array_equal(before.params, after.params)  # same computation, same inputs
    assert np.array_equal(before.covariance, after.covariance)
    assert tl.version == version


def test_matrix_timeline_and_replication_batch_copy_and_freeze():
    t = np.array([0.0, 1.0])
    m = np.stack([np.eye(6), 2 * np.eye(6)]) * 1e-6
    mt = MatrixTimeline(t, m)
    before = mt.at(0.5)
    t[1] = 9.0
    m[...] = 0.0
    assert np.array_equal(mt.at(0.5), before)
    assert not mt.times.flags.writeable and not mt.matrices.flags.writeable
    sv = gsv.StateVariable("s", gsv.Offset)
    sv.update_many([0.0, 1.0], gsv.Offset([1.0, 2.0], 0.1))
    b = sv.replication_batch(0)
    for a in (b.times, b.params, b.covariances):
        assert not a.flags.writeable
    with pytest.raises(ValueError):
        b.times[0] = 5.0


# ---------------------------------------------------------------------- the one-writer rule


def test_the_timeline_inside_a_state_variable_refuses_writes():
    sv = gsv.StateVariable("attitude", gsv.Transform)
    sv.update(0.0, T([0, 0, 0]))
    for call in (lambda: sv.timeline.append(1.0, T([1, 0, 0])),
                 lambda: sv.timeline.extend([1.0], T(np.zeros((1, 3))))):
        with pytest.raises(gsv.WriteAccessError, match="write through its update"):
            call()
    with pytest.raises(gsv.WriteAccessError, match="cannot be replaced"):
        sv.timeline = SampledTimeline(gsv.Transform)
    assert len(sv) == 1
    # a proxy's timeline likewise
    p = ProxyStateVariable("remote", gsv.Offset)
    with pytest.raises(gsv.WriteAccessError):
        p.timeline.append(0.0, gsv.Offset(1.0))
    with pytest.raises(gsv.WriteAccessError, match="read-only copy"):
        p.update_many([0.0], gsv.Offset([1.0]))
    assert len(p) == 0


def test_a_timeline_given_to_a_state_variable_is_adopted():
    tl = SampledTimeline(gsv.Offset)
    tl.append(0.0, gsv.Offset(1.0))  # free until adopted
    sv = gsv.StateVariable("v", gsv.Offset, timeline=tl)
    with pytest.raises(gsv.WriteAccessError, match="belongs to StateVariable 'v'"):
        tl.append(1.0, gsv.Offset(2.0))
    with pytest.raises(gsv.WriteAccessError, match="'w': its timeline already belongs to "
                       "StateVariable 'v'"):
        gsv.StateVariable("w", gsv.Offset, timeline=tl)
    assert tl.name == "StateVariable 'v'"  # the refused adoption changed nothing
    sv.update(1.0, gsv.Offset(2.0))
    assert len(tl) == 2


def test_writer_cannot_be_forged_and_checks_its_token():
    sv = gsv.StateVariable("attitude", gsv.Transform)
    with pytest.raises(gsv.WriteAccessError, match="only by StateVariable.claim_writer"):
        gsv.Writer(sv, "intruder", 0)
    w = sv.claim_writer("estimator")
    w.update(0.0, T([0, 0, 0]))
    w._token += 1  # a tampered handle
    with pytest.raises(gsv.WriteAccessError, match="not its claimed writer"):
        w.update(1.0, T([0, 0, 0]))
    other = gsv.StateVariable("other", gsv.Transform).claim_writer("x")
    other._sv = sv  # a handle of another state variable pointed at this one
    with pytest.raises(gsv.WriteAccessError, match="not its claimed writer"):
        other.update(1.0, T([0, 0, 0]))
    with pytest.raises(gsv.WriteAccessError):
        sv.update(1.0, T([0, 0, 0]))
    assert len(sv) == 1 and sv.writer == "estimator"


# ---------------------------------------------------------------------- replication


def _basis(n=6, cov=True):
    b = gsv.StateVariable("rover.pose", gsv.Transform)
    rng = np.random.default_rng(1)
    c = np.broadcast_to(np.eye(6) * 1e-3, (n, 6, 6)) if cov else None
    b.update_many(np.arange(float(n)), T(rng.normal(size=(n, 3)), Rotation.random(n, rng=2), c))
    return b


def _bad_batches(good):
    r = dataclasses.replace
    times = np.array(good.times)
    times[2] = np.nan
    yield "NaN time in the middle", r(good, times=times), gsv.InvalidTimeError, "finite"
    yield "another state variable", r(good, name="other"), gsv.InvalidArgumentError, "'other'"
    yield "times and params differ", r(good, times=good.times[:-1]), gsv.ShapeError, "shape"
    yield "through < since", r(good, since=5, through=3), gsv.InvalidArgumentError, "before"
    yield "negative since", r(good, since=-1), gsv.InvalidArgumentError, "sequence number"
    yield "bool through", r(good, through=True), gsv.InvalidArgumentError, "sequence number"
    yield "too many samples", r(good, through=2), gsv.InvalidArgumentError, "at most"
    yield ("params of another shape", r(good, params=np.zeros((len(good), 3, 3))),
           gsv.ShapeError, "shape")
    yield ("another relation", r(good, relation="Offset"), gsv.InvalidRelationshipError,
           "holds Transform")
    cov = np.array(good.covariances)
    cov[3] = -np.eye(6)
    yield "a covariance not PSD", r(good, covariances=cov), gsv.CovarianceError, "invalid values"
    params = np.array(good.params)
    params[4, :3, :3] *= 2
    yield "a non-rotation", r(good, params=params), gsv.NotOnManifoldError, "invalid values"
    yield ("covariances of another shape", r(good, covariances=np.zeros((len(good), 3, 3))),
           gsv.ShapeError, "covariances")
    # (two samples at one time are applied in sequence order: a basis that replaced one)


@pytest.mark.parametrize("case", [c[0] for c in _bad_batches(_basis().replication_batch(0))])
def test_receive_refuses_a_bad_batch_and_changes_nothing(case):
    basis = _basis()
    proxy = ProxyStateVariable("rover.pose", gsv.Transform)
    proxy.receive(basis.replication_batch(0))
    basis.update(6.0, T([1.0, 1.0, 1.0]))
    good = basis.replication_batch(0)
    _, bad, error, match = next(c for c in _bad_batches(good) if c[0] == case)
    before = (proxy.version, proxy.received, proxy.times.tobytes(), proxy.at(2.5).params.tobytes())
    with pytest.raises(error, match=match):
        proxy.receive(bad)
    after = (proxy.version, proxy.received, proxy.times.tobytes(), proxy.at(2.5).params.tobytes())
    assert after == before
    assert proxy.receive(good) == 1  # the good batch still applies: the one sample not held


def test_receive_applies_a_batch_in_one_vectorized_step():
    basis = gsv.StateVariable("x", gsv.Offset, on_duplicate="replace")
    basis.update_many(np.arange(5.0), gsv.Offset(np.arange(5.0), 0.01))
    proxy = ProxyStateVariable("x", gsv.Offset)
    assert proxy.receive(basis.replication_batch(0)) == 5
    seen = proxy.received
    basis.update(2.0, gsv.Offset(20.0))   # a replacement
    basis.update(1.5, gsv.Offset(15.0))   # an insertion
    basis.update(9.0, gsv.Offset(9.0))    # an append
    v0 = proxy.version
    assert proxy.receive(basis.replication_batch(seen)) == 3
    assert proxy.version == v0 + 1        # one change, all at once
    assert proxy.times.tolist() == basis.times.tolist()
    q = np.linspace(0, 9, 37)
    assert np.array_equal(proxy.at(q).value, basis.at(q).value)
    assert np.array_equal(proxy.at(q).variance, basis.at(q).variance)


def test_a_window_that_dropped_unreplicated_samples_refuses_to_hide_the_gap():
    basis = gsv.StateVariable("w", gsv.Offset, window=3.0)
    proxy = ProxyStateVariable("w", gsv.Offset)
    basis.update_many(np.arange(3.0), gsv.Offset(np.arange(3.0)))
    proxy.receive(basis.replication_batch(0))
    assert proxy.received == 3
    basis.update_many(np.arange(3.0, 10.0), gsv.Offset(np.arange(3.0, 10.0)))  # keeps t >= 6
    with pytest.raises(gsv.InvalidArgumentError, match=r"after sequence number 3 \(the latest "
                       r"of them sequence 6\) fell out of its window"):
        basis.replication_batch(proxy.received)
    batch = basis.replication_batch(proxy.received, allow_lost=True)
    assert batch.times.tolist() == [6.0, 7.0, 8.0, 9.0]
    assert basis.replication_batch(6).times.tolist() == [6.0, 7.0, 8.0, 9.0]  # seq 7 on


@pytest.mark.parametrize("since,error", [(-1, gsv.InvalidArgumentError),
                                         (99, gsv.InvalidArgumentError),
                                         (1.5, gsv.ArgumentTypeError),
                                         (True, gsv.ArgumentTypeError)])
def test_replication_batch_since_is_checked(since, error):
    with pytest.raises(error, match="since"):
        _basis().replication_batch(since)
    assert len(_basis().replication_batch(np.int64(2))) == 4


# ---------------------------------------------------------------------- default interpolation


class Level(gsv.Offset):
    """A user type whose values do not blend: a discrete level, held between samples."""

    class _Core(type(gsv.Offset.core)):
        default_interpolation = "hold"

    core = _Core()
    __slots__ = ()


def test_sampled_timelines_use_the_type_default_interpolation():
    sv = gsv.StateVariable("level", Level)
    sv.update_many([0.0, 10.0], Level([1.0, 3.0]))
    assert sv.timeline.interpolation == "hold"
    assert float(sv.at(5.0).value) == 1.0
    lin = gsv.StateVariable("v", gsv.Offset)
    assert lin.timeline.interpolation == "linear"
    explicit = gsv.StateVariable("level2", Level, interpolation="linear")
    explicit.update_many([0.0, 10.0], Level([1.0, 3.0]))
    assert float(explicit.at(5.0).value) == 2.0
    assert ProxyStateVariable("p", Level).timeline.interpolation == "hold"


def test_a_bad_type_default_interpolation_is_refused():
    class Odd(gsv.Offset):
        class _Core(type(gsv.Offset.core)):
            default_interpolation = "cubic"

        core = _Core()
        __slots__ = ()

    with pytest.raises(gsv.InvalidArgumentError, match="Odd.default_interpolation"):
        gsv.StateVariable("odd", Odd)


def test_a_derived_state_variables_function_gives_one_value_or_one_per_time():
    """A result of batch shape (1,) for two times is refused (it was broadcast: wrong numbers);
    shape () is one value for every time."""
    a = gsv.StateVariable("a", gsv.Offset)
    a.update_many(np.array([0.0, 1.0, 3.0]), gsv.Offset(np.array([1.0, 2.0, 4.0])))
    bad = gsv.DerivedStateVariable("d", gsv.Offset, [a], lambda t, x: gsv.Offset(x.value[:1]))
    with pytest.raises(gsv.CallbackError, match=r"batch shape \(1,\) for times of shape \(2,\)"):
        bad.at(np.array([0.5, 2.0]))
    one = gsv.DerivedStateVariable("e", gsv.Offset, [a], lambda t, x: gsv.Offset(7.0))
    np.testing.assert_array_equal(one.at(np.array([0.5, 2.0])).value, [7.0, 7.0])


def test_a_derived_state_variables_version_only_grows():
    """set_inputs to inputs of lower versions: the version still grows (it went down and came
    back to an old value, so a cache keyed by it could answer a stale value)."""
    a = gsv.StateVariable("a", gsv.Offset)
    for k in range(5):
        a.update(float(k), gsv.Offset(float(k)))
    b = gsv.StateVariable("b", gsv.Offset)
    d = gsv.DerivedStateVariable("d", gsv.Offset, [a], lambda t, x: x)
    seen = [d.version]
    d.set_inputs([b])
    seen.append(d.version)
    for k in range(3):
        b.update(float(k), gsv.Offset(100.0 + k))
        seen.append(d.version)
    assert all(y > x for x, y in itertools.pairwise(seen)), seen
