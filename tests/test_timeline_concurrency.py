"""One writer per state variable, any number of readers: answers are right by design.

A stress test checks every answer after the fact against the function the writer records
(translation x = t, rotation 0.01 t rad about z: linear interpolation and slerp reproduce both
exactly); deterministic replays stop a thread at the lines where the old buffer raced (between
reserving a slot and publishing it, while the arrays grow, while a window drops samples, while
an interval's interpolation data is computed) and show the other thread's answer is right."""

from __future__ import annotations

import contextlib
import sys
import threading

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv
from gsv.timelines._buffer import SampleBuffer
from gsv.timelines._lookup import SampleLookup

W = 0.01  # rad/s about z
WAIT = 5.0  # seconds a replay waits for the other thread at most (never reached when correct)


def pose(t):
    t = np.asarray(t, dtype=float)
    return gsv.Transform.from_components(
        np.stack([t, np.zeros_like(t), np.ones_like(t)], axis=-1),
        Rotation.from_rotvec(np.multiply.outer(t * W, [0.0, 0.0, 1.0])),
        np.broadcast_to(np.eye(6) * 1e-4, t.shape + (6, 6)),
    )


def wrong(t, value):
    """Largest error of a value at times t against the recorded function (m and rad)."""
    t = np.asarray(t, dtype=float)
    m = value.as_matrix()
    dx = np.abs(m[..., 0, 3] - t)
    d = np.arctan2(m[..., 1, 0], m[..., 0, 0]) - t * W
    da = np.abs((d + np.pi) % (2 * np.pi) - np.pi)
    return float(np.max(np.maximum(dx, da)))


@pytest.fixture
def fast_switching():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


@pytest.mark.parametrize("window", [None, 2.0])
def test_readers_and_one_writer_stress(window, fast_switching):
    sv = gsv.StateVariable("stress", gsv.Transform, window=window)
    sv.update(0.0, pose(0.0))
    dt = 0.01
    n_updates = 4000  # the writer stops earlier, when the readers are done
    values = pose(np.arange(n_updates + 1) * dt)  # made before the clock starts
    samples = [values[k] for k in range(n_updates + 1)]
    answers: list[tuple[np.ndarray, gsv.Transform]] = []
    errors: list[BaseException] = []
    done = threading.Event()
    readers_left = [4]
    lock = threading.Lock()

    def writer():
        try:
            for k in range(1, n_updates + 1):
                if readers_left[0] == 0:
                    break
                sv.update(k * dt, samples[k])
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        finally:
            done.set()

    def reader(seed):
        rng = np.random.default_rng(seed)
        local = []
        try:
            for _ in range(300):  # bounded
                lo, hi = sv.coverage
                t = rng.uniform(lo, hi, size=int(rng.integers(1, 4)))
                t = t if rng.random() < 0.5 else t[:1].reshape(())
                # the window may move on past t: refused then, never answered wrongly
                with contextlib.suppress(gsv.TimelineBackwardError):
                    local.append((t, sv.at(t)))
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)
        answers.extend(local)
        with lock:
            readers_left[0] -= 1

    threads = [threading.Thread(target=reader, args=(s,)) for s in range(4)]
    threads.append(threading.Thread(target=writer))
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=30)
    assert not errors, errors
    assert len(answers) > 50
    worst = max(wrong(t, v) for t, v in answers)
    assert worst < 1e-9, f"{worst} wrong among {len(answers)} answers"
    lo, hi = sv.coverage
    assert lo == 0.0 if window is None else hi - window - 1e-9 <= lo <= hi - window + dt
    assert done.is_set()


# ---------------------------------------------------------------------- deterministic replays


def _blocking(monkeypatch, cls, name, *, before=True):
    """Patch ``cls.name`` so that the next call stops (before or after the real work) until the
    test releases it; returns (reached, release)."""
    original = getattr(cls, name)
    reached, release = threading.Event(), threading.Event()
    armed = [True]

    def patched(*args, **kwargs):
        stop = armed[0] and threading.current_thread() is not threading.main_thread()
        if stop:
            armed[0] = False
        if stop and before:
            reached.set()
            assert release.wait(WAIT)
        out = original(*args, **kwargs)
        if stop and not before:
            reached.set()
            assert release.wait(WAIT)
        return out

    monkeypatch.setattr(cls, name, patched)
    return reached, release


def _run(target):
    th = threading.Thread(target=target)
    th.start()
    return th


def _filled(n, window=None, cov=True):
    sv = gsv.StateVariable("replay", gsv.Transform, window=window)
    t = np.arange(n) * 0.5
    v = pose(t)
    sv.update_many(t, v if cov else v.with_covariance(None))
    return sv


def test_replay_reader_between_reserve_and_publish(monkeypatch):
    """The writer has filled the slot after the last sample but not published it: a reader
    sees the old coverage and the old values (never the half-made slot)."""
    sv = _filled(10)
    reached, release = _blocking(monkeypatch, SampleBuffer, "_publish")
    th = _run(lambda: sv.update(5.0, pose(5.0)))
    assert reached.wait(WAIT)
    assert sv.coverage == (0.0, 4.5)
    with pytest.raises(gsv.TimelineForwardError):
        sv.at(4.75)
    q = np.array([0.25, 3.3, 4.5])
    assert wrong(q, sv.at(q)) < 1e-12
    release.set()
    th.join(WAIT)
    assert wrong(4.75, sv.at(4.75)) < 1e-12


def test_replay_reader_while_the_arrays_grow(monkeypatch):
    """Growth copies the history into new arrays; stopped after the copy and before publishing,
    a reader still answers from the old arrays (the old race returned uninitialised memory)."""
    sv = _filled(16)  # full: the next update grows the arrays
    reached, release = _blocking(monkeypatch, SampleBuffer, "_regrow", before=False)
    th = _run(lambda: sv.update(8.0, pose(8.0)))
    assert reached.wait(WAIT)
    q = np.linspace(0.0, 7.5, 31)
    assert wrong(q, sv.at(q)) < 1e-12
    assert len(sv) == 16
    release.set()
    th.join(WAIT)
    assert len(sv) == 17 and wrong(8.0, sv.at(8.0)) < 1e-12


def test_replay_window_drop_during_a_query(monkeypatch):
    """A reader took its snapshot and is about to interpolate; meanwhile the writer drops
    samples out of the window and grows the arrays. The reader's answer is still right (the
    old race interpolated with moved indices: errors of metres and tens of degrees)."""
    sv = _filled(12, window=5.0)
    reached, release = _blocking(monkeypatch, SampleLookup, "interpolate")
    result = {}
    q = np.array([0.6, 2.2, 4.9])
    th = _run(lambda: result.setdefault("v", sv.at(q)))
    assert reached.wait(WAIT)
    for k in range(12, 60):  # the window moves far past q, the arrays grow and compact
        sv.update(k * 0.5, pose(k * 0.5))
    release.set()
    th.join(WAIT)
    assert wrong(q, result["v"]) < 1e-12
    with pytest.raises(gsv.TimelineBackwardError):
        sv.at(q)  # a new query refuses: those times fell out of the window


def test_replay_interval_cache_while_the_arrays_grow(monkeypatch):
    """A reader is computing an interval's interpolation data (the per-interval rotation
    vector) when the writer grows the arrays; every later query is right (the old race left a
    corrupt cache until the arrays next grew: rotation errors of 5-46 degrees)."""
    sv = _filled(16)
    reached, release = _blocking(monkeypatch, type(gsv.Transform.core), "interval_data")
    result = {}
    th = _run(lambda: result.setdefault("v", sv.at(np.array([1.2, 3.7]))))
    assert reached.wait(WAIT)
    for k in range(16, 40):
        sv.update(k * 0.5, pose(k * 0.5))
    release.set()
    th.join(WAIT)
    assert wrong([1.2, 3.7], result["v"]) < 1e-12
    q = np.linspace(0.0, 19.5, 79)
    assert wrong(q, sv.at(q)) < 1e-12
    for t in q[::7]:
        assert wrong(t, sv.at(t)) < 1e-12


def test_replay_first_covariance_while_reading(monkeypatch):
    """The first sample with a covariance makes new arrays; a reader stopped meanwhile answers
    from the old ones, with no covariance (not zeros half-written)."""
    sv = _filled(5, cov=False)
    reached, release = _blocking(monkeypatch, SampleBuffer, "_publish")
    th = _run(lambda: sv.update(2.5, pose(2.5)))
    assert reached.wait(WAIT)
    v = sv.at(np.array([0.5, 1.75]))
    assert wrong([0.5, 1.75], v) < 1e-12 and np.all(v.covariance == 0)
    release.set()
    th.join(WAIT)
    assert np.allclose(sv.at(2.5).covariance, np.eye(6) * 1e-4)


def test_without_the_interval_cache_answers_agree(monkeypatch):
    """Free-threaded builds bypass the readers' interval cache; the answers are the same."""
    from gsv.timelines import _lookup

    sv = _filled(3000)
    q = np.random.default_rng(4).uniform(0.0, 1499.5, 200)
    cached = sv.at(q)
    one = sv.at(q[0])
    monkeypatch.setattr(_lookup, "_CACHE_INTERVALS", False)
    fresh = gsv.StateVariable("replay2", gsv.Transform)
    fresh.update_many(np.arange(3000) * 0.5, pose(np.arange(3000) * 0.5))
    assert fresh.timeline._buffer.snapshot.arrays.iv == {}
    direct = fresh.at(q)
    assert fresh.timeline._buffer.snapshot.arrays.iv == {}  # nothing cached
    assert np.allclose(direct.params, cached.params, rtol=0, atol=1e-12)
    assert np.allclose(fresh.at(q[0]).params, one.params, rtol=0, atol=1e-12)
    assert wrong(q, direct) < 1e-9
