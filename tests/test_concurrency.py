"""Concurrency at the graph level (docs/concurrency.md): queries from many threads while one
writer per state variable appends and another thread changes the topology.

The stress test is bounded (about a second) and checks every answer after the fact against an
oracle; the replay forces, deterministically, the interleaving that used to make a reader raise
``RuntimeError: dictionary changed size during iteration``."""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
import pytest

import gsv


def _chain():
    """V_A_D = 1 + 2 + s(t), with s(t) = 3 t written by one writer (exact under linear
    interpolation); a second route A -> E -> D exists only while the topology thread adds it,
    and is never better (it is much less certain)."""
    g = gsv.BasisGSV("chain", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 1e-4))
    g.add_edge("B", "C", gsv.Offset(2.0, 1e-4))
    sv = gsv.StateVariable("C.D", gsv.Offset)
    sv.update_many(np.array([0.0, 0.01]), gsv.Offset(np.array([0.0, 0.03]), 1e-6))
    g.add_edge("C", "D", sv)
    return g, sv


def _guarded(fn, errors: list[BaseException], stop: threading.Event):
    """A thread body that records its exception (reported after the join) and stops the rest."""

    def run():
        try:
            fn()
        except BaseException as exc:
            errors.append(exc)
            stop.set()

    return run


def _run_for(seconds: float, bodies, errors: list[BaseException], stop: threading.Event) -> None:
    """Run each body in its own guarded thread for ``seconds``, then stop and join them all;
    fail if one is still alive or one raised."""
    threads = [threading.Thread(target=_guarded(fn, errors, stop)) for fn in bodies]
    for th in threads:
        th.start()
    time.sleep(seconds)
    stop.set()
    for th in threads:
        th.join(timeout=30)
    assert not any(th.is_alive() for th in threads)
    assert not errors, f"{len(errors)} thread(s) raised: {errors[0]!r}"


def _oracle(t):
    return 3.0 + 3.0 * np.asarray(t)


@pytest.fixture
def fast_switching():
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-5)  # many more thread switches than the default 5 ms
    yield
    sys.setswitchinterval(old)


def test_stress_readers_writer_and_topology(fast_switching):
    g, sv = _chain()
    comp = gsv.CompositeGSV("all", [g])
    stop = threading.Event()
    errors: list[BaseException] = []
    answers: list[tuple[float, float, float]] = []
    batches: list[tuple[np.ndarray, np.ndarray]] = []
    lock = threading.Lock()

    def writer():
        k = 2
        while not stop.is_set() and k < 200_000:
            t = k * 0.01
            sv.update(t, gsv.Offset(3.0 * t, 1e-6))
            k += 1

    def topology():
        rng = np.random.default_rng(1)
        # values are immutable: one of each, made once, serves every edge (each a new edge)
        uncertain, unit = gsv.Offset(0.5, 10.0), gsv.Offset(1.0)
        k = 0
        while not stop.is_set() and k < 200_000:
            k += 1
            e1 = g.add_edge("A", "E", uncertain)
            e2 = g.add_edge("E", "D", uncertain)
            x = g.add_edge(f"X{k}", f"Y{k}", unit)  # unrelated
            if rng.random() < 0.5:
                g.remove_edge(e1)
                g.remove_edge(e2)
            else:
                g.remove_node("E")
            g.remove_node(f"X{k}")
            g.remove_edge(x) if x.gsv is not None else None
            g.remove_node(f"Y{k}")

    def reader(seed, graph):
        rng = np.random.default_rng(seed)
        k = 0
        while not stop.is_set() and k < 200_000:
            k += 1
            hi = sv.latest_time()
            t = float(rng.uniform(0.0, hi))
            v = graph.relationship("A", "D", t=t)
            ts = rng.uniform(0.0, hi, 4)
            vb = graph.relationship("A", "D", t=ts)
            with lock:
                answers.append((t, float(v.value), float(v.variance)))
                batches.append((ts, np.array(vb.value)))

    readers = [lambda s=s: reader(s, g) for s in range(3)]
    _run_for(1.0, [writer, topology, *readers, lambda: reader(99, comp)], errors, stop)
    assert len(answers) > 20 and len(batches) > 20
    t, value, var = (np.array(c) for c in zip(*answers, strict=True))
    np.testing.assert_allclose(value, _oracle(t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, 2e-4 + 1e-6, rtol=1e-9)  # always the certain chain
    for ts, vb in batches:
        np.testing.assert_allclose(vb, _oracle(ts), rtol=0, atol=1e-9)


class _Hook(str):
    """A node name whose hash runs ``Hook.action`` once: the hash is computed inside a reader's
    loops (BFS and forest building), so the action lands exactly where another thread's
    mutation would interleave."""

    action = None

    def __hash__(self) -> int:
        act, _Hook.action = _Hook.action, None
        if act is not None:
            act()
        return str.__hash__(self)

    __eq__ = str.__eq__


@pytest.mark.parametrize("kind", ["basis", "composite"])
def test_replay_topology_change_inside_a_query(kind):
    """Replay: while a query walks the graph, another "thread" adds nodes and edges. This used
    to raise RuntimeError (dictionary changed size during iteration) in the spanning-forest
    build; now readers never iterate a container a writer mutates."""
    g = gsv.BasisGSV("g", gsv.Offset)
    hook = _Hook("C")
    g.add_edge("A", "B", gsv.Offset(1.0))
    g.add_edge("B", hook, gsv.Offset(2.0))
    g.add_edge(hook, "D", gsv.Offset(3.0))
    graph = g if kind == "basis" else gsv.CompositeGSV("c", [g])

    def intrude():
        for k in range(20):
            g.add_edge(f"new{k}", f"new{k + 1}", gsv.Offset(1.0))
        g.add_node("lonely")

    _Hook.action = intrude
    v = graph.relationship("A", "D")
    assert _Hook.action is None, "the replay must actually have run inside the query"
    assert float(v.value) == pytest.approx(6.0)
    assert "new20" in graph.nodes and "lonely" in graph.nodes
    # and removal inside a query
    _Hook.action = lambda: g.remove_node("new3")
    assert float(graph.relationship("D", "A").value) == pytest.approx(-6.0)


def test_replay_edge_removed_between_search_and_evaluation():
    """A query whose candidate edge is removed while it runs answers on the new topology (it
    restarts), instead of failing with "uses edge ... which was removed"."""
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "B", gsv.Offset(1.0, 0.1))
    doomed = g.add_edge("A", "B", gsv.Offset(1.5, 0.01))  # the better one
    calls = []

    def accept(d):
        calls.append(d)
        if len(calls) == 1:
            g.remove_edge(doomed)  # another thread removes it now
        return True

    v = g.relationship("A", "B", accept=accept)
    assert float(v.value) == pytest.approx(1.0)  # the remaining edge


def test_replay_edge_removed_between_the_halves_of_a_time_travel():
    """relationship_across_times derives its two halves one after the other: an edge of the
    first half removed while the second is derived makes it derive both again, on the new
    topology, instead of failing with "removed from its GSV during the query"."""
    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "F", gsv.Offset(1.0, 0.1))
    doomed = g.add_edge("A", "F", gsv.Offset(1.5, 0.01))  # the better one: the first half's
    g.add_edge("F", "B", gsv.Offset(2.0, 0.01))
    removed = []

    def accept(d):
        if d.frm == "F" and not removed:  # the second half: another thread removes it now
            g.remove_edge(doomed)
            removed.append(d)
        return True

    v = g.relationship_across_times("A", 1.0, "B", 2.0, "F", accept=accept)
    assert removed, "the replay must actually have run inside the query"
    assert float(np.squeeze(v.value)) == pytest.approx(3.0)  # through the remaining edge
    assert float(np.squeeze(v.variance)) == pytest.approx(0.11)


@pytest.mark.parametrize("kind", ["basis", "composite"])
def test_a_query_that_keeps_losing_its_candidates_ends(kind):
    """A writer thread that replaces a candidate route while every attempt of a query runs
    (the stress test's topology thread, made deterministic): after RETRIES lost attempts the
    query runs once with the writers held off and answers, instead of raising "uses edge ...
    which was removed" (the stress test's rare failure). The held-off writer then goes on."""
    from gsv.derive._arbitration import RETRIES

    g = gsv.BasisGSV("g", gsv.Offset)
    g.add_edge("A", "D", gsv.Offset(3.0, 1e-4))  # one hop: built and accepted first
    route = [g.add_edge("A", "E", gsv.Offset(1.0, 1.0)), g.add_edge("E", "D", gsv.Offset(2.0))]
    graph = g if kind == "basis" else gsv.CompositeGSV("c", [g])
    go, done, quit_ = threading.Event(), threading.Event(), threading.Event()
    replaced = []

    def writer():
        for _ in range(RETRIES + 2):  # bounded: one more than the query can ask for
            if not go.wait(timeout=10) or quit_.is_set():
                return
            go.clear()
            for e in route:
                g.remove_edge(e)
            route[:] = [g.add_edge("A", "E", gsv.Offset(1.0, 1.0)),
                        g.add_edge("E", "D", gsv.Offset(2.0))]
            replaced.append(time.monotonic())
            done.set()

    answered = []

    def accept(d):
        if len(d.hops) == 1:  # before the two-hop candidate is built: replace its edges
            done.clear()
            go.set()
            done.wait(timeout=0.5)  # held off on the last attempt: it cannot do it now
        return True

    th = threading.Thread(target=writer)
    th.start()
    try:
        v = graph.relationship("A", "D", accept=accept)
        answered.append(time.monotonic())
        assert float(v.value) == pytest.approx(3.0)
        assert done.wait(timeout=10), "the held-off writer never went on"
    finally:
        quit_.set()
        go.set()
        th.join(timeout=10)
    assert not th.is_alive()
    assert len(replaced) == RETRIES + 1  # RETRIES attempts lost, the last change waited
    assert replaced[-1] > answered[0]
    assert float(graph.relationship("A", "D").value) == pytest.approx(3.0)


def test_lru_cache_is_shared_safely(fast_switching):
    """Many threads reading and writing one bounded cache: never above its bound, no error."""
    from gsv.graph import LRUCache

    cache: LRUCache[int, int] = LRUCache(64)
    errors = []

    def work(seed):
        try:
            rng = np.random.default_rng(seed)
            for k in rng.integers(0, 500, 5000):
                cache[int(k)] = int(k)
                got = cache.get(int(k) ^ 1)
                assert got is None or got == int(k) ^ 1
                assert len(cache) <= 65
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(s,)) for s in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors and len(cache) <= 64


def test_stress_constituent_changes_while_querying(fast_switching):
    """Composites (nested) keep their merged graph in step while one thread changes a basis's
    topology, another adds and removes constituents, and readers query the outer composite."""
    g, _ = _chain()
    inner = gsv.CompositeGSV("inner", [g])
    outer = gsv.CompositeGSV("outer", [inner])
    detour = gsv.BasisGSV("detour", gsv.Offset)  # a worse route A -> F -> D, in and out
    detour.add_edge("A", "F", gsv.Offset(0.5, 10.0))
    detour.add_edge("F", "D", gsv.Offset(0.5, 10.0))
    for k in range(6):  # more edges than the chain: entering or leaving, it rebuilds the merge
        detour.add_edge("F", f"G{k}", gsv.Offset(1.0))
    side = gsv.BasisGSV("side", gsv.Offset)  # shares C with the chain
    side.add_edge("C", "S", gsv.Offset(1.0, 1.0))
    stop = threading.Event()
    errors: list[BaseException] = []
    answers: list[tuple[float, float, float]] = []
    lock = threading.Lock()

    def topology():
        unit = gsv.Offset(1.0)  # immutable: made once, not on every iteration
        k = 0
        while not stop.is_set() and k < 200_000:
            k += 1
            e = g.add_edge("B", f"L{k}", unit)
            side.add_edge("S", f"M{k}", unit)
            g.remove_edge(e)
            side.remove_node(f"M{k}")
            g.remove_node(f"L{k}")

    def constituents():
        k = 0
        while not stop.is_set() and k < 200_000:
            k += 1
            outer.add_constituent(detour)
            inner.add_constituent(side)
            outer.remove_constituent(detour)
            inner.remove_constituent(side)

    def reader(seed):
        rng = np.random.default_rng(seed)
        k = 0
        while not stop.is_set() and k < 200_000:
            k += 1
            t = float(rng.uniform(0.0, 0.01))
            v = outer.relationship("A", "D", t=t)
            with lock:
                answers.append((t, float(v.value), float(v.variance)))

    readers = [lambda s=s: reader(s) for s in range(2)]
    _run_for(0.7, [topology, constituents, *readers], errors, stop)
    assert len(answers) > 10
    t, value, var = (np.array(c) for c in zip(*answers, strict=True))
    np.testing.assert_allclose(value, _oracle(t), rtol=0, atol=1e-9)
    np.testing.assert_allclose(var, 2e-4 + 1e-6, rtol=1e-9)  # always the certain chain
    # afterwards the merged graphs are exactly those of fresh composites
    for comp in (inner, outer):
        fresh = gsv.CompositeGSV("fresh", list(comp.constituents))
        assert set(comp.nodes) == set(fresh.nodes)
        for node in fresh.nodes:
            assert {e.id for e in comp.edges_of(node)} == {e.id for e in fresh.edges_of(node)}
        assert sorted(map(sorted, comp.components())) == sorted(map(sorted, fresh.components()))


def test_fuse_restarts_when_an_edge_goes_between_search_and_evaluation(monkeypatch):
    """fuse() finds derivations, then evaluates them again: an edge removed in between
    restarts it on the new topology, as relationship() restarts (it raised UnknownEdgeError;
    consistency_report is wrapped the same way). Deterministic: the first evaluation loses an
    edge."""
    import gsv.analysis._queries as queries

    g = gsv.BasisGSV("g", gsv.Offset)
    for v in (1.0, 1.1):
        g.add_edge("A", "B", gsv.Offset(v, 0.1))
        g.add_edge("B", "C", gsv.Offset(v, 0.1))
    doomed = g.add_edge("A", "B", gsv.Offset(1.0, 0.05))
    real_fuse = queries.fuse
    lost = []

    def fuse_losing(ds):
        if not lost:
            lost.append(doomed)
            g.remove_edge(doomed)  # another thread's change, between search and evaluation
        return real_fuse(ds)

    monkeypatch.setattr(queries, "fuse", fuse_losing)
    f = g.fuse("A", "C")
    assert lost and all(doomed not in d.edges for d in f.derivations)


def test_a_query_losing_an_edge_while_a_constituent_leaves_retries_and_answers():
    """remove_constituent changes the composite's version key before its merged graph; a query
    that lost an edge in between retried, saw the same key and raised UnknownEdgeError (the
    docs say a removal never makes a query raise). The retry now waits for the change."""
    import threading

    T = gsv.Offset
    keep, leaving = gsv.BasisGSV("keep", T), gsv.BasisGSV("leaving", T)
    keep.add_edge("a", "c", T(1.0, 0.1))
    e = leaving.add_edge("a", "b", T(0.5, 0.1))
    keep.add_edge("b", "c", T(0.5, 0.1))
    c = gsv.CompositeGSV("C", [keep, leaving])
    half, go = threading.Event(), threading.Event()
    resync = c._resync

    def paused():
        half.set()
        go.wait(10)  # half-way: constituents changed, merged graph not yet
        resync()

    c._resync = paused
    th = threading.Thread(target=c.remove_constituent, args=(leaving,))
    th.start()
    assert half.wait(10)
    threading.Timer(0.2, go.set).start()  # the change completes while the query retries

    def accept(d):
        if e.gsv is not None:
            leaving.remove_edge(e)  # the edge goes while the query runs
        return True

    try:
        ds = c.derivations("a", "c", n=2, accept=accept)
    finally:
        go.set()
        th.join(10)
    assert [d.path for d in ds] == [("a", "c")]


def test_components_are_of_one_moment_while_an_edge_is_removed():
    """An edge change writes both its ends' adjacency entries; components() copied the
    adjacency between the two and returned overlapping components. It now waits for the
    writer."""
    import threading

    T = gsv.Offset
    g = gsv.BasisGSV("g", T)
    for a, b in (("a", "x"), ("x", "b"), ("b", "a"), ("c", "y"), ("y", "d"), ("d", "c")):
        g.add_edge(a, b, T(0.0, 0.1))
    bridge = g.add_edge("b", "c", T(0.0, 0.1))
    half, go = threading.Event(), threading.Event()

    class Adj(dict):  # the writer pauses between its two entries
        writes = 0

        def __setitem__(self, k, v):
            super().__setitem__(k, v)
            Adj.writes += 1
            if Adj.writes == 1:
                half.set()
                go.wait(10)

    g._adj = Adj(g._adj)
    th = threading.Thread(target=g.remove_edge, args=(bridge,))
    th.start()
    assert half.wait(10)
    threading.Timer(0.2, go.set).start()
    try:
        during = sorted(sorted(c) for c in g.components())
    finally:
        go.set()
        th.join(10)
    assert during == [["a", "b", "x"], ["c", "d", "y"]]
