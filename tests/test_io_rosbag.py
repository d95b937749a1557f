"""gsv.io.read_rosbag and gsv.io.TransformIngest against tf2's BufferCore: bags written with
rosbags (rosbag1, rosbag2 sqlite3, rosbag2 MCAP), out-of-order and duplicate stamps, static
frames, a re-parented frame; pose covariance from PoseWithCovarianceStamped and Odometry."""

from __future__ import annotations

import contextlib
import functools
import itertools
import json
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

import gsv
import gsv.io

FIXTURES = Path(__file__).resolve().parent / "fixtures"
SYSTEM_PYTHON = "/usr/bin/python3"
KINDS = ("rosbag1", "sqlite3", "mcap")


@functools.cache
def has_system_tf2() -> bool:
    """Whether the system python has tf2 (asked when a test needing it is set up: the
    skipif conditions are strings, so collecting this module starts no process)."""
    try:
        return subprocess.run(
            [SYSTEM_PYTHON, "-c", "import tf2_py, rospy, geometry_msgs.msg"],
            capture_output=True, timeout=60,
        ).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


def typestore(kind: str):
    """rosbags' ROS 1 Noetic or ROS 2 Humble types (Noetic's lacks tf2_msgs: registered)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if kind != "rosbag1":
        return get_typestore(Stores.ROS2_HUMBLE)
    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                   "tf2_msgs/msg/TFMessage"))
    return ts


def transform_stamped(ts, d):
    t = ts.types
    stamp = t["builtin_interfaces/msg/Time"](sec=d["ns"] // 10**9, nanosec=d["ns"] % 10**9)
    header = (t["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=d["frame_id"])
              if "seq" in t["std_msgs/msg/Header"].__dataclass_fields__ else
              t["std_msgs/msg/Header"](stamp=stamp, frame_id=d["frame_id"]))
    tr = t["geometry_msgs/msg/Transform"](
        translation=t["geometry_msgs/msg/Vector3"](*d["translation"]),
        rotation=t["geometry_msgs/msg/Quaternion"](*d["quat"]))
    return t["geometry_msgs/msg/TransformStamped"](header=header,
                                                   child_frame_id=d["child_frame_id"],
                                                   transform=tr)


class BagWriter:
    """Writes messages (topic, msgtype, message object) into a bag of one of KINDS."""

    def __init__(self, path: Path, kind: str):
        self.kind, self.ts, self.path = kind, typestore(kind), path
        if kind == "rosbag1":
            from rosbags.rosbag1 import Writer

            self.writer = Writer(path)
        else:
            from rosbags.rosbag2 import StoragePlugin, Writer

            plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
            self.writer = Writer(path, version=9, storage_plugin=plugin)
        self.writer.open()
        self.conns = {}
        self.clock = 1_000

    def write(self, topic: str, msgtype: str, msg, raw: bytes | None = None) -> None:
        """One message (``raw``: these bytes instead of the serialized message)."""
        key = (topic, msgtype)
        if key not in self.conns:
            self.conns[key] = self.writer.add_connection(topic, msgtype, typestore=self.ts)
        data = raw if raw is not None else (
            self.ts.serialize_ros1(msg, msgtype) if self.kind == "rosbag1" else
            self.ts.serialize_cdr(msg, msgtype))
        self.clock += 1_000
        self.writer.write(self.conns[key], self.clock, data)

    def tf(self, topic: str, transforms: list[dict]) -> None:
        msg = self.ts.types["tf2_msgs/msg/TFMessage"](
            transforms=[transform_stamped(self.ts, d) for d in transforms])
        self.write(topic, "tf2_msgs/msg/TFMessage", msg)

    def close(self) -> Path:
        self.writer.close()
        return self.path


def bag_path(tmp_path: Path, kind: str) -> Path:
    return tmp_path / ("tf.bag" if kind == "rosbag1" else f"tf_{kind}")


def write_reference_bag(tmp_path: Path, kind: str, messages) -> Path:
    w = BagWriter(bag_path(tmp_path, kind), kind)
    for m in messages:
        w.tf(m["topic"], m["transforms"])
    return w.close()


def compare(g: gsv.BasisGSV, lookups) -> float:
    """Max abs error of gsv against tf2 over every lookup; tf2's failures must fail in gsv."""
    worst = 0.0
    by_pair: dict = {}
    for q in lookups:
        by_pair.setdefault((q["frm"], q["to"]), []).append(q)
    for (a, b), qs in by_pair.items():
        ok = [q for q in qs if q["translation"] is not None]
        times = np.array([q["ns"] for q in ok]) * 1e-9
        got = g.relationship(a, b, t=times, per_time=True)
        exp_t = np.array([q["translation"] for q in ok])
        exp_r = Rotation.from_quat([q["quat"] for q in ok]).as_matrix()
        worst = max(worst, float(np.max(np.abs(got.translation - exp_t))),
                    float(np.max(np.abs(got.as_matrix()[:, :3, :3] - exp_r))))
        for q in qs:
            if q["translation"] is None:
                with pytest.raises((gsv.TimelineRangeError, gsv.NoPathError)):
                    g.relationship(a, b, t=q["ns"] * 1e-9)
    return worst


@pytest.fixture(scope="module")
def reference():
    return json.loads((FIXTURES / "tf2_bag.json").read_text())


@pytest.mark.parametrize("kind", KINDS)
def test_bag_equals_tf2_fixture(tmp_path, kind, reference):
    """The fixture's messages (tests/fixtures/tf2_bag_reference.py) written as a bag of each
    kind, read back: every lookup tf2 answered (1768 over 6 frame pairs, incl. a re-parented
    frame) agrees to 1e-9 (measured 1.6e-14), and the 80 that tf2 refused raise."""
    path = write_reference_bag(tmp_path, kind, reference["messages"])
    g = gsv.io.read_rosbag(path)
    assert compare(g, reference["lookups"]) <= 1e-9


@pytest.mark.skipif("not has_system_tf2()", reason="Debian python3-tf2 not installed")
def test_bag_equals_tf2_live(tmp_path):
    out = subprocess.run(
        [SYSTEM_PYTHON, str(FIXTURES / "tf2_bag_reference.py")], capture_output=True,
        text=True, check=True, timeout=300,
    )
    data = json.loads(out.stdout)
    g = gsv.io.read_rosbag(write_reference_bag(tmp_path, "mcap", data["messages"]))
    assert compare(g, data["lookups"]) <= 1e-9


def _as_dicts(m):
    return [{"header": {"stamp": {"sec": d["ns"] // 10**9, "nanosec": d["ns"] % 10**9},
                        "frame_id": d["frame_id"]},
             "child_frame_id": d["child_frame_id"],
             "transform": {"translation": dict(zip("xyz", d["translation"], strict=True)),
                           "rotation": dict(zip("xyzw", d["quat"], strict=True))}}
            for d in m["transforms"]]


def test_ingest_equals_tf2_fixture(reference):
    """The same messages fed live to TransformIngest (one TFMessage at a time, dicts shaped
    like TransformStamped) give tf2's answers too, the re-parented frame included (obj:
    parent tool, then world, then tool again; each episode an edge, the old parent's last
    value held until the new parent's first message)."""
    ingest = gsv.io.TransformIngest()
    for m in reference["messages"]:
        ingest.add({"transforms": _as_dicts(m)}, static=m["topic"] == "/tf_static")
    assert compare(ingest.gsv, reference["lookups"]) <= 1e-9
    obj = sorted(e.source.name for e in ingest.gsv.edges if e.to == "obj")
    assert obj == ["tf:tool->obj", "tf:tool->obj#2", "tf:world->obj"]
    # the latest value (tf2's Time(0)) goes through the current parent
    d = ingest.gsv.derivations_latest("world", "obj")[0]
    names = [getattr(h.edge.source, "name", None) for h in d.hops]
    assert "tf:tool->obj#2" in names and "tf:tool->obj" not in names
    value, t = ingest.gsv.relationship_latest("world", "obj")
    assert t == d.t
    assert np.allclose(value.as_matrix(), d.value.as_matrix(), atol=1e-12)


def test_ingest_of_the_fixture_in_one_batch_equals_tf2(reference):
    """All dynamic messages in one call (a bag's worth): the runs of one parent are taken in
    arrival order, as the messages would be one by one."""
    ingest = gsv.io.TransformIngest()
    static = [m for m in reference["messages"] if m["topic"] == "/tf_static"]
    for m in static:
        ingest.add({"transforms": _as_dicts(m)}, static=True)
    ingest.add({"transforms": [d for m in reference["messages"] if m not in static
                               for d in _as_dicts(m)]})
    assert compare(ingest.gsv, reference["lookups"]) <= 1e-9


def test_ingest_objects_and_a_new_parent_live():
    """Attribute-shaped messages (ROS 1 secs/nsecs), edges created on first sight, one
    update_many per edge and batch; a new parent for a frame (tf2 re-parents) starts an
    episode: a second edge, the old one holding its last value until just before the new
    parent's first message, also when the change comes within one batch."""
    def ts(sec, parent, child, x):
        return SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(secs=sec, nsecs=0), frame_id=parent),
            child_frame_id=child,
            transform=SimpleNamespace(translation=SimpleNamespace(x=x, y=0.0, z=0.0),
                                      rotation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=1.0)))
    ingest = gsv.io.TransformIngest()
    g = ingest.gsv
    assert ingest.add(SimpleNamespace(transforms=[ts(1, "a", "b", 1.0), ts(3, "a", "b", 3.0),
                                                  ts(2, "b", "c", 5.0)])) == 3
    assert ingest.add([ts(2, "a", "b", 2.0), ts(2, "a", "b", 9.0), ts(3, "a", "b", 9.0)]) == 1
    assert g.relationship("a", "b", t=2.5).translation[0] == pytest.approx(2.5)
    ingest.add([ts(10, "a", "b", 3.0)])  # b held at x = 3 from 3 s on
    # c: parent b, then a from t=4 (one batch: b's last message, then a's two)
    assert ingest.add([ts(3, "b", "c", 6.0), ts(4, "a", "c", 10.0), ts(6, "a", "c", 12.0)]) == 3
    assert sorted(e.source.name for e in g.edges if e.to == "c") == ["tf:a->c", "tf:b->c"]
    assert g.relationship("b", "c", t=2.5).translation[0] == pytest.approx(5.5)
    assert g.relationship("a", "c", t=5.0).translation[0] == pytest.approx(11.0)
    # between b's last message (3 s) and a's first (4 s) tf2 holds b's: a->b->c at 3 s there
    assert g.relationship("a", "c", t=3.5).translation[0] == pytest.approx(3.0 + 6.0)
    # at 4 s c's parent is a: b -> c is b -> a -> c (the old edge ends just before)
    assert g.relationship("b", "c", t=4.0).translation[0] == pytest.approx(10.0 - 3.0)
    # back to b: a third episode (its own edge: b's first one must not interpolate across)
    ingest.add([ts(8, "b", "c", 1.0), ts(9, "b", "c", 2.0)])
    assert sorted(e.source.name for e in g.edges if e.to == "c") == [
        "tf:a->c", "tf:b->c", "tf:b->c#2"]
    assert g.relationship("a", "c", t=7.0).translation[0] == pytest.approx(12.0)  # a held
    ts_ = np.array([2.5, 5.0, 8.5])
    got = g.relationship("a", "c", t=ts_, per_time=True).translation[:, 0]
    assert got == pytest.approx([2.5 + 5.5, 11.0, 3.0 + 1.5])
    assert g.relationship_latest("b", "c")[1] == 9.0
    with pytest.raises(gsv.ArgumentTypeError, match="TransformStamped"):
        ingest.add([{"header": {}}])
    with pytest.raises(gsv.InvalidArgumentError, match="TF_NAN_INPUT"):
        ingest.add([ts(5, "a", "b", float("nan"))])


def test_a_late_message_of_another_parent_inside_an_episode_is_refused_changing_nothing():
    """A late message stamped inside an episode of another parent (tf2 would insert it, so
    that the parent changes twice there) is refused before anything of its call is recorded,
    or dropped and counted with invalid='skip'; a late message of the episode's own parent,
    also one the next parent's first message overtook, is recorded (and its value held)."""
    def at(t, parent, x):
        return _tf_msg(parent, "c", x, sec=int(t), nanosec=round((t % 1) * 1e9))
    for invalid in ("raise", "skip"):
        ingest = gsv.io.TransformIngest(invalid=invalid)
        g = ingest.gsv
        ingest.add([at(1, "a", 1.0), at(2, "a", 2.0), at(4, "b", 4.0), at(5, "b", 5.0)])
        ingest.add([at(3, "a", 3.0)])  # overtaken by b's first: a's, held from 3 s to 4 s
        assert g.relationship("a", "c", t=3.5).translation[0] == pytest.approx(3.0)
        assert g.relationship("b", "c", t=4.5).translation[0] == pytest.approx(4.5)
        versions = [e.source.version for e in g.edges if e.to == "c"]
        late = [_tf_msg("x", "d", 1.0), at(1.5, "b", 9.0)]
        if invalid == "raise":
            with pytest.raises(gsv.InvalidArgumentError,
                               match=r"'c'.*parent 'b' stamped 1500000000 ns.*parent is 'a'"):
                ingest.add(late)
            assert "d" not in g.nodes
        else:
            assert ingest.add(late) == 1 and ingest.skipped == 1
            assert "d" in g.nodes
        assert [e.source.version for e in g.edges if e.to == "c"] == versions
        assert g.relationship("a", "c", t=1.5).translation[0] == pytest.approx(1.5)


def test_episodes_older_than_the_window_leave_the_graph():
    """With window (tf2's cache time) an object picked and placed 200 times keeps the
    episodes of its last window seconds, not 200 edges."""
    ingest = gsv.io.TransformIngest(window=5.0)
    for k in range(200):
        parent = ("table", "gripper")[k % 2]
        ingest.add([_tf_msg(parent, "obj", float(k), sec=k, nanosec=0),
                    _tf_msg(parent, "obj", float(k), sec=k, nanosec=500_000_000)])
    edges = [e for e in ingest.gsv.edges if e.to == "obj"]
    assert 5 <= len(edges) <= 8
    assert ingest.gsv.relationship("gripper", "obj", t=199.25).translation[0] == 199.0


class _TimeCache:
    """tf2's TimeCache for one child frame, as a reference (cache.cpp, getData): records
    sorted by stamp, the first of a stamp kept; between two records interpolated when they
    share a parent, else the older one held; outside them, no answer."""

    def __init__(self):
        self.records: dict[int, tuple[str, float]] = {}

    def insert(self, ns, parent, x):
        self.records.setdefault(ns, (parent, x))

    def parent_x(self, ns):
        stamps = sorted(self.records)
        if not stamps or ns < stamps[0] or ns > stamps[-1]:
            return None
        k = int(np.searchsorted(stamps, ns, "right")) - 1
        (p1, x1) = self.records[stamps[k]]
        if stamps[k] == ns or k + 1 == len(stamps):
            return p1, x1
        (p2, x2) = self.records[stamps[k + 1]]
        if p1 != p2:
            return p1, x1
        f = (ns - stamps[k]) / (stamps[k + 1] - stamps[k])
        return p1, x1 + f * (x2 - x1)


#: c's parents: a, or b or d below it (a -> b -> d, static)
_OFFSET = {"a": 0.0, "b": 7.0, "d": 7.5}


def _feed(parents, swaps, seed, cuts, repeats, window=None):
    """Messages of a frame c whose parent changes among a, b and d, in an order with some
    overtaking and repeated stamps, fed in batches (``cuts``: where one call ends); returns
    the ingest and tf2's TimeCache of what it recorded (a refused call left out of both)."""
    rng = np.random.default_rng(seed)
    stamps = np.cumsum(rng.integers(1, 4, len(parents))) * 250_000_000
    msgs = [(int(ns), p, float(rng.normal())) for ns, p in zip(stamps, parents, strict=True)]
    for k in swaps:  # overtaking: message k+1 arrives before message k
        if k + 1 < len(msgs):
            msgs[k], msgs[k + 1] = msgs[k + 1], msgs[k]
    for k in repeats:  # a message's stamp again, from another parent: a repeat, ignored
        if k < len(msgs):
            ns, p, _ = msgs[k]
            msgs.insert(k + 1, (ns, "d" if p != "d" else "a", 99.0))
    ingest = gsv.io.TransformIngest(window=window)
    ingest.add([_tf_msg("a", "b", 7.0), _tf_msg("b", "d", 0.5)], static=True)
    ref = _TimeCache()
    bounds = sorted({0, len(msgs), *(c for c in cuts if c < len(msgs))})
    for lo, hi in itertools.pairwise(bounds):
        batch = msgs[lo:hi]
        call = [_tf_msg(p, "c", x, sec=ns // 10**9, nanosec=ns % 10**9) for ns, p, x in batch]
        before = [(e.frm, getattr(e.source, "version", 0)) for e in ingest.gsv.edges]
        try:
            ingest.add(call)
        except gsv.InvalidArgumentError as e:
            assert "arrived after newer ones" in str(e)
            assert [(e.frm, getattr(e.source, "version", 0))
                    for e in ingest.gsv.edges] == before
            continue
        for ns, p, x in batch:
            ref.insert(ns, p, x)
    return ingest, ref, stamps


def _probes(stamps):
    return sorted(set(stamps.tolist()) | set((stamps[:-1] + stamps[1:]) // 2) | {
        int(stamps[0]) - 1, int(stamps[-1]) + 1})


_PARENTS = st.lists(st.sampled_from(["a", "b", "a", "d", "b", "b"]), min_size=2, max_size=14)


@given(_PARENTS, st.lists(st.integers(0, 12), max_size=6), st.integers(0, 2**32 - 1),
       st.lists(st.integers(1, 16), max_size=5), st.lists(st.integers(0, 12), max_size=2))
@settings(max_examples=60, deadline=None)
def test_live_reparenting_against_tf2s_time_cache(parents, swaps, seed, cuts, repeats):
    """A frame c whose parent changes among a, b and d (a -> b -> d static), its messages in
    an order with some overtaking and repeated stamps, one by one or in batches of any cut:
    every message that gsv records gives tf2's answer at every stamp and between them; a
    refused call changes nothing and is left out of the reference too."""
    ingest, ref, stamps = _feed(parents, swaps, seed, cuts, repeats)
    for ns in _probes(stamps):
        want = ref.parent_x(ns)
        t = ns / 1e9  # the ingest's seconds, correctly rounded
        if want is None:
            assert not ingest.gsv.can_relate("a", "c", t)
            continue
        x = want[1] + _OFFSET[want[0]]
        assert ingest.gsv.relationship("a", "c", t).translation[0] == pytest.approx(
            x, abs=1e-9), (ns, want)


@given(_PARENTS, st.lists(st.integers(0, 12), max_size=6), st.integers(0, 2**32 - 1),
       st.lists(st.integers(1, 16), max_size=5))
@settings(max_examples=30, deadline=None)
def test_live_reparenting_with_a_window_in_batches(parents, swaps, seed, cuts):
    """The same with window= (episodes older than it pruned after a call's steps: pruning
    between them renumbered the episodes, sending a late message to another parent's edge,
    or raised IndexError after changes): the latest stamps answer as tf2 does, and the
    ingest keeps tracking every edge into c it made."""
    ingest, ref, _ = _feed(parents, swaps, seed, cuts, [], window=0.6)
    recorded = sorted(ref.records) or [0]
    for ns in [x for x in recorded if x >= recorded[-1] - 600_000_000]:  # inside the window
        want = ref.parent_x(ns)
        if want is not None:
            x = want[1] + _OFFSET[want[0]]
            assert ingest.gsv.relationship("a", "c", ns / 1e9).translation[0] == pytest.approx(
                x, abs=1e-9)
    frame = ingest._frames.get("c")
    tracked = set() if frame is None else {id(e.edge) for e in frame.episodes()}
    assert all(id(e) in tracked for e in ingest.gsv.edges if e.to == "c")


def _tf_msg(parent, child, x, sec=1, nanosec=0):
    return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": parent},
            "child_frame_id": child, "transform": {
                "translation": {"x": x, "y": 0.0, "z": 0.0},
                "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}


def _m(parent, child, sec, nsec=0, x=0.0):
    return _tf_msg(parent, child, float(x), sec=sec, nanosec=nsec)


def test_pruning_waits_for_every_step_of_a_call():
    """A call's steps name episodes by their place in the frame's list; pruning after a new
    episode, before the call's later steps, renumbered them: a late message of q landed in
    r's edge (r answered where it had no data), or a later step raised IndexError after the
    graph had changed."""
    ing = gsv.io.TransformIngest(window=5.0)
    ing.add([_m("p", "c", 0, x=1), _m("p", "c", 1, x=1)])
    ing.add([_m("q", "c", 10, x=2)])
    ing.add([_m("q", "c", 17, x=2)])
    ing.add([_m("q", "c", 18, x=2)])
    assert ing.add({"transforms": [_m("r", "c", 20, x=3), _m("q", "c", 17, 500_000_000, x=2)]}
                   ) == 2
    times = {ep.parent: ep.sv.times.tolist() for ep in ing._frames["c"].episodes()}
    assert 17.5 in times["q"] and times["r"] == [20.0]
    with pytest.raises(gsv.TimelineRangeError):
        ing.gsv.relationship("r", "c", t=17.75)  # r has no data there
    ing2 = gsv.io.TransformIngest(window=5.0)
    ing2.add([_m("p", "c", 0), _m("p", "c", 1)])
    ing2.add([_m("q", "c", 2), _m("q", "c", 3)])
    assert ing2.add({"transforms": [_m("r", "c", 20), _m("s", "c", 30), _m("r", "c", 25)]}) == 3
    assert ing2._frames["c"].parent == "s" and sorted(  # r@25 went to r's episode, late
        e.frm for e in ing2.gsv.edges if e.to == "c") == ["r", "s"]  # p, q: out of the window
    assert 25.0 in next(ep for ep in ing2._frames["c"].episodes() if ep.parent == "r").sv.times


def test_a_loop_closed_by_two_messages_of_one_call_is_refused():
    """The loop check read the parents recorded before the call, not those its earlier
    messages planned: [b -> a, a -> b] in one TFMessage stored the loop."""
    ing = gsv.io.TransformIngest()
    ing.add([_m("map", "a", 1), _m("map", "b", 1)])
    ing.add([_m("map", "a", 2), _m("map", "b", 2)])
    with pytest.raises(gsv.InvalidArgumentError, match=r"'a' is below 'b' \(map -> b -> a\)"):
        ing.add({"transforms": [_m("b", "a", 3), _m("a", "b", 3)]})
    assert {k: f.parent for k, f in ing._frames.items()} == {"a": "map", "b": "map"}


def test_a_repeated_stamp_of_another_parent_in_one_call_is_ignored():
    """The same stamp from two parents: one by one the second is a repeat (tf2 keeps the
    first); in one call it was refused as "arrived after newer ones"."""
    for batched in (False, True):
        ing = gsv.io.TransformIngest()
        ing.add([_m("p", "c", 1, x=1), _m("p", "c", 2, x=1)])
        msgs = [_m("p", "c", 5, x=1), _m("q", "c", 5, x=2)]
        n = ing.add({"transforms": msgs}) if batched else sum(ing.add([x]) for x in msgs)
        assert n == 1 and [e.frm for e in ing.gsv.edges] == ["p"]


def test_a_late_old_parent_message_in_the_last_float_step_stays_before_the_new_parent():
    """Far from epoch_ns a float second spans ~240 ns: an old parent's late message 50 ns
    before the new parent's first was recorded past the hold, at the new parent's time, and
    answered there; it now takes the held sample's time."""
    S = 1_700_000_000
    ing = gsv.io.TransformIngest()
    ing.add([_m("map", "p", S), _m("map", "q", S)], static=True)
    ing.add([_m("p", "c", S, 0, x=1), _m("p", "c", S, 999_999_000, x=1)])
    ing.add([_m("q", "c", S + 1, 0, x=2)])
    ing.add([_m("p", "c", S, 999_999_950, x=5)])
    assert ing.gsv.relationship("map", "c", t=float(S + 1)).translation[0] == 2.0
    p = next(ep for ep in ing._frames["c"].episodes() if ep.parent == "p")
    assert p.sv.times[-1] == p.held < float(S + 1)
    assert ing.gsv.relationship("p", "c", t=p.held).translation[0] == 5.0  # held: the latest


def test_removing_a_frames_current_edge_drops_its_older_episodes_too():
    """The user removed the current edge (to drop the frame, as the old refusal advised); the
    frame's older episodes stayed in the graph, untracked: never pruned, still answering."""
    ing = gsv.io.TransformIngest(window=2.0)
    ing.add([_m("p", "c", 0, x=1), _m("p", "c", 1, x=1)])
    ing.add([_m("q", "c", 2, x=2), _m("q", "c", 3, x=2)])
    ing.gsv.remove_edge(ing._frames["c"].edge)
    ing.add([_m("r", "c", 10, x=3)])
    assert [e.frm for e in ing.gsv.edges if e.to == "c"] == ["r"]


def test_callbacks_of_two_threads_take_turns():
    """TransformIngest.add had no lock: two callback threads re-parenting one frame at once
    left an episode the ingest no longer tracked (p held twice, answering over q). Bounded:
    30 trials of two short threads each."""
    import sys
    import threading

    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        for _ in range(30):
            ing = gsv.io.TransformIngest()
            ing.add([_m("p", "c", 0), _m("p", "c", 1)])

            def feed(parent, start, ing=ing):
                # (the later of two re-parentings may find its stamps taken)
                with contextlib.suppress(gsv.InvalidArgumentError):
                    ing.add([_m(parent, "c", start), _m(parent, "c", start, 500_000_000)])

            threads = [threading.Thread(target=feed, args=a) for a in (("q", 10), ("r", 20))]
            for th in threads:
                th.start()
            for th in threads:
                th.join(10)
            tracked = {id(ep.edge) for ep in ing._frames["c"].episodes()}
            assert all(id(e) in tracked for e in ing.gsv.edges if e.to == "c")
            held = [ep for ep in ing._frames["c"].episodes() if ep.held is not None]
            assert all(list(ep.sv.times).count(ep.held) == 1 for ep in held)
            assert len(ing._frames["c"].episodes()[0].sv.times) <= 3
    finally:
        sys.setswitchinterval(old)


def test_a_tfmessage_of_many_frames_streams_each_and_stays_all_or_nothing():
    """A TFMessage of several frames (a robot's /tf at 100 Hz) took the batch path per
    frame (4 ms for 10 transforms); each transform that extends its frame now takes the
    streaming lane (0.9 ms): the same samples as one batch per frame, and a message with one
    invalid transform still records none of them."""
    rng = np.random.default_rng(3)
    chain = [("base", "f0"), ("f0", "f1"), ("f1", "f2")]
    q = rng.normal(size=(40, 3, 4))
    q /= np.linalg.norm(q, axis=2, keepdims=True)

    def tf(k, j):
        parent, child = chain[j]
        return {"header": {"stamp": {"sec": k, "nanosec": 0}, "frame_id": parent},
                "child_frame_id": child, "transform": {
                    "translation": dict(zip("xyz", rng.normal(size=3).tolist(), strict=True)),
                    "rotation": dict(zip("xyzw", q[k, j].tolist(), strict=True))}}

    msgs = [[tf(k, j) for j in range(3)] for k in range(40)]
    live, batch = gsv.io.TransformIngest(), gsv.io.TransformIngest()
    for m in msgs:
        assert live.add({"transforms": m}) == 3
    for j in range(3):
        batch.add([m[j] for m in msgs])
    for a, b in zip(live.gsv.edges, batch.gsv.edges, strict=True):
        assert a.source.name == b.source.name and np.array_equal(a.source.times,
                                                                 b.source.times)
        np.testing.assert_allclose(a.source.timeline.at(a.source.times).as_matrix(),
                                   b.source.timeline.at(b.source.times).as_matrix(),
                                   rtol=0, atol=1e-15)
    bad = [tf(40 - 1, j) for j in range(3)]
    for j, m in enumerate(bad):
        m["header"]["stamp"]["sec"] = 50 + j
    bad[2]["transform"]["rotation"]["w"] = float("nan")
    with pytest.raises(gsv.InvalidArgumentError, match="TF_NAN_INPUT"):
        live.add({"transforms": bad})
    assert [len(e.source) for e in live.gsv.edges] == [40, 40, 40]


def test_a_negative_or_too_large_nanosecond_field_and_a_string_number_are_refused():
    """A stamp's nanosec of -5 (or 10**9) and a coordinate given as the string "1" were
    recorded (ROS's typed fields cannot hold them): now refused, naming the field."""
    ingest = gsv.io.TransformIngest()
    for nanosec in (-5, 1_000_000_000):
        with pytest.raises(gsv.InvalidTimeError, match=r"stamp.nanosec must be in \[0, "):
            ingest.add([_tf_msg("a", "b", 1.0, nanosec=nanosec)])
    m = _tf_msg("a", "b", 1.0)
    m["transform"]["translation"]["x"] = "1"
    with pytest.raises(gsv.ArgumentTypeError, match="translation.x must be a number; got '1'"):
        ingest.add([m])
    assert ingest.gsv.edges == ()


def test_a_message_that_would_close_a_loop_in_tf_is_refused():
    """cam -> odom while odom -> base -> cam: tf2 takes the message and then refuses lookups
    through the loop; gsv took it and answered the latest odom -> base through it (-0.2 at
    t=5 instead of tf2's 3.0 at t=3). Now refused, changing nothing (or skipped)."""
    ingest = gsv.io.TransformIngest()
    for sec in (1, 2, 3):
        ingest.add([_tf_msg("odom", "base", float(sec), sec=sec)])
    ingest.add([_tf_msg("base", "cam", 0.2)], static=True)
    before = len(ingest.gsv.edges)
    below = r"'cam' is below 'odom' \(odom -> base -> cam\)"
    with pytest.raises(gsv.InvalidArgumentError, match=below):
        ingest.add([_tf_msg("cam", "odom", 1.0, sec=5)])
    with pytest.raises(gsv.InvalidArgumentError, match="loop"):
        ingest.add([_tf_msg("cam", "odom", 1.0)], static=True)
    assert len(ingest.gsv.edges) == before
    value, t = ingest.gsv.relationship_latest("odom", "base")
    assert (value.translation[0], t) == (3.0, 3.0)
    skipping = gsv.io.TransformIngest(invalid="skip")
    skipping.add([_tf_msg("a", "b", 1.0)])
    assert skipping.add([_tf_msg("b", "a", 1.0, sec=2)]) == 0 and skipping.skipped == 1


def test_a_static_transform_received_again_never_breaks_a_concurrent_lookup():
    """A latched /tf_static received again replaced its edge by a removal and an addition:
    a lookup in between found no path (2.3 % of lookups under a re-publishing thread). The
    same value now changes nothing; a new one is added before the old one leaves."""
    import threading

    ingest = gsv.io.TransformIngest()
    ingest.add([_tf_msg("odom", "base", 1.0)])
    ingest.add([_tf_msg("base", "laser", 0.2)], static=True)
    edge = next(e for e in ingest.gsv.edges if e.to == "laser")
    version = ingest.gsv._version_key()
    assert ingest.add([_tf_msg("base", "laser", 0.2)], static=True) == 1
    assert ingest.gsv._version_key() == version and edge in ingest.gsv.edges
    stop, failures, lookups = threading.Event(), [], [0]

    def look():
        for _ in range(200_000):  # bounded in count as in time
            if stop.is_set():
                return
            try:
                x = float(ingest.gsv.relationship("odom", "laser", t=1.0).translation[0])
                assert min(abs(x - 1.2), abs(x - 1.3)) < 1e-12, x
                lookups[0] += 1
            except Exception as exc:  # every failure is one
                failures.append(exc)

    reader = threading.Thread(target=look)
    reader.start()
    try:
        for k in range(400):
            ingest.add([_tf_msg("base", "laser", 0.2 + (k % 2) * 0.1)], static=True)
    finally:
        stop.set()
        reader.join(timeout=60)
    assert not failures, failures[:3]
    assert lookups[0] > 0
    assert len([e for e in ingest.gsv.edges if e.to == "laser"]) == 1


def test_a_frame_whose_edge_was_removed_is_new_again():
    """The ingest kept a removed edge's frame and recorded its parent's next message into
    the orphaned state variable (lookups then found no path); the frame is now new again.
    A new parent at a later stamp is an episode beside the old edge, no removal needed."""
    ingest = gsv.io.TransformIngest()
    ingest.add([_tf_msg("odom", "base", 1.0, sec=1)])
    ingest.add([_tf_msg("base", "cam", 0.5)], static=True)
    g = ingest.gsv
    g.remove_edge(next(e for e in g.edges if e.to == "base"))
    assert ingest.add([_tf_msg("map", "base", 2.0, sec=2)]) == 1
    assert float(g.relationship("map", "cam", t=2.0).translation[0]) == 2.5
    g.remove_edge(next(e for e in g.edges if e.to == "cam"))
    assert ingest.add([_tf_msg("base", "cam", 0.7)], static=True) == 1
    assert float(g.relationship("map", "cam", t=2.0).translation[0]) == 2.7
    # a static frame's new parent replaces the old one (tf2's StaticCache keeps the latest)
    assert ingest.add([_tf_msg("map", "cam", 0.1)], static=True) == 1
    assert [e.frm for e in g.edges if e.to == "cam"] == ["map"]
    assert ingest.add([_tf_msg("odom", "base", 3.0, sec=3)]) == 1  # an episode, beside map's
    assert sorted(e.frm for e in g.edges if e.to == "base") == ["map", "odom"]


def test_ingest_seconds_of_one_unix_stamp_and_its_window():
    """seconds() of one Unix-time stamp raised TypeError (a numpy scalar written by index);
    window= is tf2's cache time for every dynamic frame the ingest makes."""
    ingest = gsv.io.TransformIngest(window=5.0)
    assert float(ingest.seconds(1_700_000_000_123_456_789)) == 1_700_000_000.1234567
    assert ingest.seconds(np.array([1, 2])).tolist() == [1e-9, 2e-9]
    ingest.add([_tf_msg("a", "b", float(s), sec=s) for s in range(20)])
    assert ingest.gsv.edges[0].source.coverage == (14.0, 19.0)
    for bad in (-1.0, 0, "5", True, float("inf")):
        with pytest.raises(gsv.InvalidArgumentError, match="window must be a positive"):
            gsv.io.TransformIngest(window=bad)


def test_static_topics_and_slash(tmp_path):
    w = BagWriter(tmp_path / "s.bag", "rosbag1")
    d = {"ns": 5, "frame_id": "/a", "child_frame_id": "/b", "translation": [1, 2, 3],
         "quat": [0, 0, 0, 1]}
    w.tf("/tf_static", [d])
    w.tf("/tf_static", [dict(d, translation=[4, 5, 6])])
    g = gsv.io.read_rosbag(w.close())
    assert g.relationship("a", "b").translation.tolist() == [4.0, 5.0, 6.0]  # t=None: constant


def test_epoch_keeps_nanoseconds(tmp_path):
    """With Unix-time stamps, epoch_ns keeps the nanoseconds float64 would lose."""
    w = BagWriter(tmp_path / "e.bag", "rosbag1")
    base = 1_765_000_000_000_000_000
    for k in range(3):
        w.tf("/tf", [{"ns": base + k * 10**9 + 1, "frame_id": "a", "child_frame_id": "b",
                      "translation": [float(k), 0, 0], "quat": [0, 0, 0, 1]}])
    g = gsv.io.read_rosbag(w.close(), epoch_ns=base)
    sv = g.edges[0].source
    assert sv.times.tolist() == [1e-9, 1.0 + 1e-9, 2.0 + 1e-9]


def _pose_msgs(ts, kind, ns, parent, child, pose, cov):
    t = ts.types
    stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    hf = t["std_msgs/msg/Header"].__dataclass_fields__
    header = t["std_msgs/msg/Header"](**({"seq": 0} if "seq" in hf else {}), stamp=stamp,
                                      frame_id=parent)
    p = t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](*pose[:3]),
        orientation=t["geometry_msgs/msg/Quaternion"](*pose[3:]))
    pc = t["geometry_msgs/msg/PoseWithCovariance"](pose=p, covariance=np.asarray(cov).ravel())
    if kind == "odom":
        tw = t["geometry_msgs/msg/TwistWithCovariance"](
            twist=t["geometry_msgs/msg/Twist"](linear=t["geometry_msgs/msg/Vector3"](0, 0, 0),
                                               angular=t["geometry_msgs/msg/Vector3"](0, 0, 0)),
            covariance=np.zeros(36))
        return t["nav_msgs/msg/Odometry"](header=header, child_frame_id=child, pose=pc,
                                          twist=tw)
    return t["geometry_msgs/msg/PoseWithCovarianceStamped"](header=header, pose=pc)


@pytest.mark.parametrize("bag_kind", ["rosbag1", "mcap"])
def test_pose_covariance_topics(tmp_path, bag_kind):
    """ROS covariance (x, y, z, rotX, rotY, rotZ) in the parent frame: read as gsv's
    position_covariance and attitude_covariance exactly (analytic), with the cross term."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(6, 6)) * 0.05
    cov = a @ a.T
    w = BagWriter(bag_path(tmp_path, bag_kind), bag_kind)
    pose = [1.0, -2.0, 0.5, *Rotation.from_euler("xyz", [0.3, 0.2, 0.1]).as_quat()]
    for k in range(3):
        w.write("/odom", "nav_msgs/msg/Odometry",
                _pose_msgs(w.ts, "odom", 10**9 * k, "odom", "base_link", pose, cov))
        w.write("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped",
                _pose_msgs(w.ts, "pwcs", 10**9 * k, "map", "base_link", pose, cov * 2))
    g = gsv.io.read_rosbag(w.close(), topics=(), poses={"/odom": None, "/amcl_pose": "robot"})
    T = g.relationship("odom", "base_link", t=1.5)
    assert np.allclose(T.position_covariance(), cov[:3, :3], atol=1e-15)
    assert np.allclose(T.attitude_covariance(), cov[3:, 3:], atol=1e-15)
    T2 = g.relationship("map", "robot", t=0.5)
    assert np.allclose(T2.position_covariance(), 2 * cov[:3, :3], atol=1e-15)
    assert np.allclose(T2.translation, pose[:3])


def test_ros_covariance_monte_carlo():
    """Samples of the ROS error model (position error dp, rotation error about the parent's
    fixed axes) mapped to gsv's xi = log(T T_mean^-1): their covariance matches
    ros_covariance_to_xi within the Monte Carlo error (200 000 samples, small errors)."""
    rng = np.random.default_rng(7)
    a = rng.normal(size=(6, 6)) * 1e-3
    cov = a @ a.T
    t = np.array([2.0, -1.0, 0.5])
    c_mean = Rotation.from_rotvec([0.2, -0.4, 0.9])
    mean = gsv.Transform.from_components(t, c_mean)
    e = rng.multivariate_normal(np.zeros(6), cov, size=200_000)
    samples = gsv.Transform.from_components(t + e[:, :3], Rotation.from_rotvec(e[:, 3:]) * c_mean)
    xi = (samples @ mean.inv()).log()
    emp = np.cov(xi.T)
    want = gsv.io.ros_covariance_to_xi(cov, t)
    assert np.max(np.abs(emp - want)) < 0.02 * np.max(np.abs(want))


def test_progress_and_skip(tmp_path):
    w = BagWriter(tmp_path / "p.bag", "rosbag1")
    for k in range(250):
        w.tf("/tf", [{"ns": k * 10**7, "frame_id": "a", "child_frame_id": "b",
                      "translation": [0, 0, 0], "quat": [0, 0, 0, 1]}])
    w.tf("/tf", [{"ns": 3 * 10**9, "frame_id": "a", "child_frame_id": "b",
                  "translation": [0, 0, 0], "quat": [0, 0, 0, 2]}])
    path = w.close()
    calls = []
    g = gsv.io.read_rosbag(path, progress=lambda d, n: calls.append((d, n)), invalid="skip")
    assert calls[-1] == (251, 251) and len(calls) <= 101
    assert len(g.edges[0].source) == 250


def test_bad_arguments(tmp_path):
    with pytest.raises(FileNotFoundError):
        gsv.io.read_rosbag(tmp_path / "nope.bag")
    path = write_reference_bag(tmp_path, "rosbag1", [])
    with pytest.raises(gsv.ArgumentTypeError):
        gsv.io.read_rosbag(path, topics="/tf")
    with pytest.raises(gsv.InvalidArgumentError):
        gsv.io.read_rosbag(path, invalid="ignore")
    with pytest.raises(gsv.ArgumentTypeError):
        gsv.io.read_rosbag(42)


def test_static_and_dynamic_mixed_as_tf2(tmp_path):
    """A frame's first message decides its kind, as tf2's cache allocation: /tf messages of a
    static frame replace its value; /tf_static messages of a dynamic frame are samples."""
    w = BagWriter(tmp_path / "m.bag", "rosbag1")
    w.tf("/tf_static", [_tf2(0, "a", "s", 1.0)])
    w.tf("/tf", [_tf2(10**9, "a", "d", 1.0)])
    w.tf("/tf", [_tf2(5 * 10**9, "a", "s", 2.0)])  # replaces s's value
    w.tf("/tf_static", [_tf2(3 * 10**9, "a", "d", 3.0)])  # a sample of d at 3 s
    g = gsv.io.read_rosbag(w.close())
    assert g.relationship("a", "s").translation[0] == 2.0
    assert g.relationship("a", "d", t=2.0).translation[0] == pytest.approx(2.0)


def _tf2(ns, frame, child, x):
    return {"ns": ns, "frame_id": frame, "child_frame_id": child, "translation": [x, 0.0, 0.0],
            "quat": [0.0, 0.0, 0.0, 1.0]}


def test_ros2_storage_file_path(tmp_path):
    """A ROS 2 bag's .mcap (or .db3) file names its bag directory."""
    w = BagWriter(tmp_path / "b2", "mcap")
    w.tf("/tf", [_tf2(10**9, "a", "b", 1.0), _tf2(2 * 10**9, "a", "b", 2.0)])
    path = w.close()
    (storage,) = list(path.glob("*.mcap"))
    g = gsv.io.read_rosbag(storage)
    assert g.relationship("a", "b", t=1.5).translation[0] == pytest.approx(1.5)


def test_a_lookup_at_a_messages_own_stamp_finds_it(tmp_path):
    """Stamps become (ns - epoch_ns) / 1e9, correctly rounded: 15 s is 15.0 and 0.29 s is 0.29
    (``* 1e-9`` gave 15.000000000000002, so a lookup at a frame's first stamp was "before its
    coverage"), in the bag reader and in TransformIngest."""
    stamps = [290_000_000, 15 * 10**9, 16 * 10**9]
    w = BagWriter(tmp_path / "s.bag", "rosbag1")
    for k, ns in enumerate(stamps):
        w.tf("/tf", [_tf2(ns, "odom", "base", float(k))])
    g = gsv.io.read_rosbag(w.close())
    assert g.edges[0].source.times.tolist() == [0.29, 15.0, 16.0]
    ing = gsv.io.TransformIngest()
    ing.add([{"header": {"stamp": {"sec": ns // 10**9, "nanosec": ns % 10**9},
                         "frame_id": "odom"}, "child_frame_id": "base",
              "transform": {"translation": {"x": float(k), "y": 0.0, "z": 0.0},
                            "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
             for k, ns in enumerate(stamps)])
    for graph in (g, ing.gsv):
        for k, t in enumerate((0.29, 15.0, 16.0)):
            assert graph.relationship("odom", "base", t=t).translation[0] == float(k)
    # 10 ms steps: every stamp is its decimal seconds
    ns = np.arange(0, 10**10, 10**7, dtype=np.int64)
    assert np.array_equal(gsv.io._ros.stamp_seconds(ns, 0), np.round(np.arange(1000) * 0.01, 2))


def test_unix_stamps_a_float_cannot_tell_apart_are_refused_with_the_remedy(tmp_path):
    """Two stamps 1 ns apart at Unix time become one float second: a FormatError naming the
    record and epoch_ns (update_many's InvalidTimeError advised on_duplicate='replace', which
    read_rosbag has not); with an epoch near the data both are kept. An epoch_ns outside int64's
    reach is an InvalidArgumentError (a raw OverflowError before)."""
    base = 1_700_000_000 * 10**9
    w = BagWriter(tmp_path / "u.bag", "rosbag1")
    for k in range(3):
        w.tf("/tf", [_tf2(base + k, "odom", "base", float(k))])
    path = w.close()
    with pytest.raises(gsv.io.FormatError, match=r"record 2.*stamps 1700000000000000000 and "
                       r"1700000000000000001 ns.*epoch_ns=1700000000000000000"):
        gsv.io.read_rosbag(path)
    g = gsv.io.read_rosbag(path, epoch_ns=base)
    assert g.edges[0].source.times.tolist() == [0.0, 1e-9, 2e-9]
    with pytest.raises(gsv.InvalidArgumentError, match="within 2\\*\\*62 ns"):
        gsv.io.read_rosbag(path, epoch_ns=2**70)
    with pytest.raises(gsv.InvalidArgumentError, match="within 2\\*\\*62 ns"):
        gsv.io.TransformIngest(epoch_ns=-(2**70))


def test_a_reparented_frame_at_unix_stamps_and_its_latest_value_follow_tf2(tmp_path):
    """tool's parent changes from arm to base at 2.5 s past a Unix epoch: at that instant the
    new parent answers (the old one's hold ended "1 ns before", which vanished in float
    seconds, so both covered it and the old one won; it now ends at the float just before);
    the latest value (tf2's Time(0)) is through the current parent,
    the later data, not the old parent's last sample (the two tie on utility without
    covariance)."""
    base = 1_700_000_000 * 10**9
    w = BagWriter(tmp_path / "r.bag", "rosbag1")
    for s in (1, 6):
        w.tf("/tf", [_tf2(base + s * 10**9, "base", "arm", 1.0)])
    w.tf("/tf", [_tf2(base + 10**9, "arm", "tool", 0.1)])
    w.tf("/tf", [_tf2(base + 2 * 10**9, "arm", "tool", 0.3)])
    w.tf("/tf", [_tf2(base + 2_500_000_000, "base", "tool", 2.5)])
    w.tf("/tf", [_tf2(base + 6 * 10**9, "base", "tool", 6.0)])
    g = gsv.io.read_rosbag(w.close())
    at = 1_700_000_002.5
    assert g.relationship("base", "tool", t=at).translation[0] == 2.5
    assert g.relationship("arm", "tool", t=at).translation[0] == pytest.approx(1.5)
    value, t = g.relationship_latest("arm", "tool")
    assert t == 1_700_000_006.0 and value.translation[0] == pytest.approx(5.0)


def test_no_time_between_two_parents_is_left_uncovered():
    """The old parent's hold ended 1 ns before the new parent's first message: a float time
    in that last nanosecond (tf2 truncates it to the nanosecond before: the old parent) had
    no answer, and the error named only the old edge. Now the hold ends at the float just
    before the new parent's first stamp, live and from a bag alike."""
    ingest = gsv.io.TransformIngest()
    ingest.add([_tf_msg("map", "table", 0.0)], static=True)
    ingest.add([_tf_msg("map", "gripper", 5.0)], static=True)
    for sec, parent, x in ((1, "table", 1.0), (2, "table", 2.0), (3, "gripper", 0.5),
                           (4, "gripper", 0.5)):
        ingest.add([_tf_msg(parent, "obj", x, sec=sec)])
    g = ingest.gsv
    for t in (2.9999999985, 2.9999999995, float(np.nextafter(3.0, 0.0))):
        assert g.relationship("map", "obj", t=t).translation[0] == 2.0  # table's, held
    assert g.relationship("map", "obj", t=3.0).translation[0] == 5.5


def _header(ts, ns, frame):
    t = ts.types
    stamp = t["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    hf = t["std_msgs/msg/Header"].__dataclass_fields__
    return t["std_msgs/msg/Header"](**({"seq": 0} if "seq" in hf else {}), stamp=stamp,
                                    frame_id=frame)


@pytest.mark.parametrize("kind", KINDS)
def test_transform_stamped_topics_are_tf_transforms(tmp_path, kind):
    """A geometry_msgs/TransformStamped topic (Vicon: one message per body and stamp) is read
    as tf transforms header.frame_id -> child_frame_id: the messages' own values at their
    stamps, slerp between, tf2's rules (out of order, the first of a stamp kept), static on a
    static topic, beside a TFMessage topic."""
    w = BagWriter(bag_path(tmp_path, kind), kind)
    rot = Rotation.from_euler("xyz", [[0.1, 0.2, 0.3], [0.4, -0.2, 1.0], [0.0, 0.5, -0.3]])
    poses = [([1.0, 2.0, 3.0], 0), ([2.0, 0.0, 1.0], 2), ([0.5, 0.5, 0.5], 1)]
    for (xyz, k) in poses:
        w.write("/vicon/drone", "geometry_msgs/msg/TransformStamped", transform_stamped(
            w.ts, {"ns": k * 10**9, "frame_id": "/world", "child_frame_id": "drone",
                   "translation": xyz, "quat": rot[k].as_quat()}))
    w.write("/vicon/drone", "geometry_msgs/msg/TransformStamped", transform_stamped(
        w.ts, {"ns": 10**9, "frame_id": "world", "child_frame_id": "drone",
               "translation": [9.0, 9.0, 9.0], "quat": [0, 0, 0, 1]}))  # a repeated stamp
    w.write("/vicon/mount", "geometry_msgs/msg/TransformStamped", transform_stamped(
        w.ts, {"ns": 0, "frame_id": "drone", "child_frame_id": "camera",
               "translation": [0.0, 0.0, -0.1], "quat": [0, 0, 0, 1]}))
    w.tf("/tf", [{"ns": 0, "frame_id": "map", "child_frame_id": "world",
                  "translation": [0.0, 0.0, 0.0], "quat": [0, 0, 0, 1]},
                 {"ns": 3 * 10**9, "frame_id": "map", "child_frame_id": "world",
                  "translation": [0.0, 0.0, 0.0], "quat": [0, 0, 0, 1]}])
    g = gsv.io.read_rosbag(w.close(), topics=("/vicon/drone", "/vicon/mount", "/tf"),
                           static_topics=("/vicon/mount",))
    for (xyz, k) in poses:
        T = g.relationship("world", "drone", t=float(k))
        assert np.allclose(T.translation, xyz, atol=1e-15)
        assert (T.rotation * rot[k].inv()).magnitude() < 1e-12
    mid = g.relationship("world", "drone", t=0.5)
    assert np.allclose(mid.translation, [0.75, 1.25, 1.75], atol=1e-15)
    want = Rotation.from_quat([rot[0].as_quat(), rot[1].as_quat()])
    from scipy.spatial.transform import Slerp
    assert (mid.rotation * Slerp([0, 1], want)(0.5).inv()).magnitude() < 1e-12
    assert g.relationship("drone", "camera").translation.tolist() == [0.0, 0.0, -0.1]
    assert np.allclose(g.relationship("map", "camera", t=2.0).translation, [2.0, 0.0, 1.0]
                       + rot[2].apply([0.0, 0.0, -0.1]), atol=1e-12)


@pytest.mark.parametrize("bag_kind", ["rosbag1", "mcap"])
def test_pose_stamped_topics(tmp_path, bag_kind):
    """geometry_msgs/PoseStamped (motion capture, SLAM): the pose of the frame the caller
    names in header.frame_id, exactly known (no covariance), as PoseWithCovarianceStamped."""
    w = BagWriter(bag_path(tmp_path, bag_kind), bag_kind)
    t = w.ts.types
    rot = Rotation.from_euler("zyx", [[0.3, 0.1, -0.2], [1.2, 0.0, 0.4]])
    xyz = [[1.0, -2.0, 0.5], [1.5, -1.0, 0.0]]
    for k in range(2):
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](*xyz[k]),
            orientation=t["geometry_msgs/msg/Quaternion"](*rot[k].as_quat()))
        w.write("/slam/pose", "geometry_msgs/msg/PoseStamped",
                t["geometry_msgs/msg/PoseStamped"](header=_header(w.ts, 10**9 * k, "map"),
                                                   pose=pose))
    path = w.close()
    g = gsv.io.read_rosbag(path, topics=(), poses={"/slam/pose": "base_link"})
    T = g.relationship("map", "base_link", t=np.array([0.0, 1.0]))
    assert np.allclose(T.translation, xyz, atol=1e-15)
    assert np.max((T.rotation * rot.inv()).magnitude()) < 1e-12
    assert np.all(T.covariance == 0.0)
    with pytest.raises(gsv.io.FormatError, match="PoseStamped, which names no child frame"):
        gsv.io.read_rosbag(path, topics=(), poses=["/slam/pose"])


def _joint_state(ts, ns, names, positions):
    t = ts.types
    return t["sensor_msgs/msg/JointState"](
        header=_header(ts, ns, ""), name=list(names),
        position=np.asarray(positions, dtype=float), velocity=np.zeros(0),
        effort=np.zeros(0))


def _panda():
    import sysconfig

    p = (Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix/share/example-robot-data"
         / "robots/panda_description/urdf/panda.urdf")
    if not p.exists():
        pytest.skip(f"{p} not installed")
    return p


@pytest.mark.parametrize("kind", KINDS)
def test_joint_states_with_a_urdf_equal_pinocchio(tmp_path, kind):
    """sensor_msgs/JointState with the panda's URDF (robot_state_publisher): every link's pose
    at each message's stamp equals pinocchio's forward kinematics of that message; the joints
    come in two messages per stamp, out of order, with a joint of another robot (ignored) and
    the mimic finger (which follows its leader)."""
    pin = pytest.importorskip("pinocchio")
    urdf = _panda()
    robot = gsv.io.read_urdf(urdf)
    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    rng = np.random.default_rng(12)
    names = list(robot.joint_names)
    arm, rest = names[:4], names[4:]
    n = 5
    q = {}
    for nm in names:
        lim = robot.limits[nm]
        q[nm] = rng.uniform(lim.lower, lim.upper, n)
    w = BagWriter(bag_path(tmp_path, kind), kind)
    for k in (0, 3, 1, 4, 2):
        ns = 10**9 * k + 5
        w.write("/joint_states", "sensor_msgs/msg/JointState",
                _joint_state(w.ts, ns, arm + ["other_robot_joint"],
                             [q[nm][k] for nm in arm] + [7.0]))
        w.write("/joint_states", "sensor_msgs/msg/JointState",
                _joint_state(w.ts, ns, rest + ["panda_finger_joint2"],
                             [q[nm][k] for nm in rest] + [0.5]))
    path = w.close()
    g = gsv.io.read_rosbag(path, topics=(), joint_states={"/joint_states": robot})
    times = np.arange(n) + 5e-9
    # (with intermediate samples where a step exceeds a quarter turn, as set_joint_positions)
    assert np.isin(times, robot.state_variables["panda_joint1"].times).all()
    assert robot.state_variables["panda_finger_joint1"].times.tolist() == times.tolist()
    for k in range(n):
        qp = np.array([q[nm][k] for nm in names] + [q["panda_finger_joint1"][k]])
        pin.framesForwardKinematics(model, data, qp)
        for ln in ("panda_link3", "panda_hand", "panda_rightfinger"):
            want = data.oMf[model.getFrameId(ln, pin.FrameType.BODY)].homogeneous
            got = g.relationship("panda_link0", ln, t=float(times[k])).as_matrix()
            assert np.max(np.abs(got - want)) < 1e-9
    # a URDF path works as well, and the robot's link poses are the graph's
    g2 = gsv.io.read_rosbag(path, topics=(), joint_states={"/joint_states": urdf})
    assert np.allclose(g2.relationship("panda_link0", "panda_hand", t=times).as_matrix(),
                       robot.link_poses(times)["panda_hand"].as_matrix(), atol=1e-15)
    with pytest.raises(gsv.InvalidArgumentError, match="already holds joint"):
        gsv.io.read_rosbag(path, topics=(), joint_states={"/joint_states": robot})


def test_bad_joint_states_are_refused(tmp_path):
    urdf = _panda()
    w = BagWriter(tmp_path / "j.bag", "rosbag1")
    w.write("/joint_states", "sensor_msgs/msg/JointState",
            _joint_state(w.ts, 0, ["panda_joint1"], [0.1]))
    w.write("/joint_states", "sensor_msgs/msg/JointState",
            _joint_state(w.ts, 10**9, ["panda_joint1", "panda_joint2"], [0.2]))
    w.write("/joint_states", "sensor_msgs/msg/JointState",
            _joint_state(w.ts, 2 * 10**9, ["panda_joint1"], [np.nan]))
    w.write("/joint_states", "sensor_msgs/msg/JointState",
            _joint_state(w.ts, 3 * 10**9, ["panda_joint1"], [0.4]))
    w.tf("/tf", [{"ns": 0, "frame_id": "a", "child_frame_id": "b",
                  "translation": [0, 0, 0], "quat": [0, 0, 0, 1]}])
    path = w.close()
    with pytest.raises(gsv.io.FormatError, match=r"record 2: /joint_states: 2 joint names but "
                                                 r"1 positions"):
        gsv.io.read_rosbag(path, topics=(), joint_states={"/joint_states": urdf})
    robot = gsv.io.read_urdf(urdf)
    g = gsv.io.read_rosbag(path, topics=(), joint_states={"/joint_states": robot},
                           invalid="skip")
    assert robot.state_variables["panda_joint1"].times.tolist() == [0.0, 3.0]
    assert "panda_hand" in g.nodes
    with pytest.raises(gsv.io.FormatError, match="a joint-state topic must hold"):
        gsv.io.read_rosbag(path, topics=(), joint_states={"/tf": urdf})
    with pytest.raises(gsv.ArgumentTypeError, match="gsv.io.Robot"):
        gsv.io.read_rosbag(path, joint_states={"/joint_states": 42})
    with pytest.raises(gsv.ArgumentTypeError, match="mapping"):
        gsv.io.read_rosbag(path, joint_states=["/joint_states"])


def test_one_transform_at_a_time_records_what_a_batch_records():
    """A /tf callback adds one transform at a time (290 us each through the batch path at
    1 kHz: 30 % of a core); the streaming lane takes 60 us and records the same times and
    matrices (to rounding) as one batch of the same messages; everything it does not take
    (a new parent, an older stamp, NaN, a quaternion off unit) gets the batch path's answer."""
    rng = np.random.default_rng(5)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    stamps = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(10**6, 10**7, 50))

    def tf(k, parent="odom"):
        return {"header": {"stamp": {"sec": int(stamps[k]) // 10**9,
                                     "nanosec": int(stamps[k]) % 10**9}, "frame_id": parent},
                "child_frame_id": "base", "transform": {
                    "translation": dict(zip("xyz", rng.normal(size=3).tolist(), strict=True)),
                    "rotation": dict(zip("xyzw", q[k].tolist(), strict=True))}}

    msgs = [tf(k) for k in range(50)]
    one, batch = gsv.io.TransformIngest(), gsv.io.TransformIngest()
    for m in msgs:
        assert one.add(m) == 1
    batch.add(msgs)
    a, b = one.gsv.edges[0].source, batch.gsv.edges[0].source
    assert np.array_equal(a.times, b.times)
    np.testing.assert_allclose(a.timeline.at(a.times).as_matrix(),
                               b.timeline.at(b.times).as_matrix(), rtol=0, atol=1e-15)
    assert one.add(tf(49, parent="map")) == 0  # a stamp held: a repeat, whatever its parent
    between = tf(48, parent="map")  # between two held stamps, inside odom's episode
    mid = (int(stamps[47]) + int(stamps[48])) // 2
    between["header"]["stamp"] = {"sec": mid // 10**9, "nanosec": mid % 10**9}
    with pytest.raises(gsv.InvalidArgumentError, match="parent 'map' stamped .* is 'odom'"):
        one.add(between)
    assert one.add(msgs[10]) == 0  # a stamp already held: kept as first received
    bad = tf(49)
    bad["header"]["stamp"]["sec"] += 1
    bad["transform"]["rotation"]["w"] = float("nan")
    with pytest.raises(gsv.InvalidArgumentError, match="TF_NAN_INPUT"):
        one.add(bad)
    bad["transform"]["rotation"] = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 2.0}
    with pytest.raises(gsv.InvalidArgumentError, match="TF_DENORMALIZED_QUATERNION"):
        one.add(bad)
    assert len(a) == 50
