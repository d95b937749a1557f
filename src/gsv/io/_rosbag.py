"""ROS 1 and ROS 2 bags (``gsv.io.read_rosbag``): tf into a GSV, equal to tf2's lookups.

Bags are read with ``rosbags`` (rosbag1, rosbag2 sqlite3 and MCAP; no ROS needed), streamed
message by message. ``tf2_msgs/TFMessage`` on the tf topics becomes edges
``header.frame_id -> child_frame_id`` under tf2's rules (:mod:`gsv.io._ros`): stamps sorted, the
first message of a stamp kept, the latest message of a static child kept (a child is static
when its first message comes on a static topic); the answer of
``relationship(a, b, t=t)`` is then tf2's ``lookup_transform(a, b, t)`` on the same messages
(with a cache time that holds the whole bag).

A frame whose parent changes during the bag (tf2 re-parents) gets one edge per parent, each
answering only where tf2 would use it: from a message with that parent up to (just before) the
next message with another parent, interpolating between messages with the same parent and
holding the last one before a change, as tf2's ``TimeCache::getData`` does. A query across such
a change at many times needs ``per_time=True`` (one derivation per time).

A tf topic may also hold ``geometry_msgs/TransformStamped`` (a motion-capture system such as
Vicon publishes one per body): each message is one tf transform, under the same rules.

Pose topics (``poses=``): ``geometry_msgs/PoseWithCovarianceStamped`` and
``geometry_msgs/PoseStamped`` (give the child frame's name; PoseStamped has no covariance:
zero, exactly known) and ``nav_msgs/Odometry`` (its ``child_frame_id``) become edges. ROS
states it over ``(x, y, z, rotX, rotY, rotZ)``: the position error and the rotation about the
fixed axes, both in ``header.frame_id``; gsv's left perturbation ``xi = (rho, phi)`` in the same
frame has ``phi`` = the rotation error and ``rho = dp + t x phi``, so
``Sigma_xi = M Sigma_ros M^T`` with ``M = [[I, hat(t)], [0, I]]``
(:func:`ros_covariance_to_xi`).

Joint-state topics (``joint_states={topic: robot}``, ``sensor_msgs/JointState`` with a URDF
robot, as robot_state_publisher does): each joint's positions, at their messages' stamps, are
recorded into the robot (:meth:`gsv.io.Robot.set_joint_positions`) and the robot's edges
``parent link -> child link`` join the graph, so link poses are ordinary queries.
"""

from __future__ import annotations

import os
from array import array
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Transform
from ..timelines import ConstantTimeline, PiecewiseTimeline, SampledTimeline, StateVariable
from ._format import FormatError
from ._ros import (
    QUATERNION_TOLERANCE,
    Invalid,
    check_epoch,
    first_per_stamp,
    invalid_reason,
    matrices,
    stamp_seconds,
    strip_slash,
    trusted,
)
from ._urdf import Robot, read_urdf

__all__ = ["read_rosbag", "ros_covariance_to_xi"]

TF_TYPE = "tf2_msgs/msg/TFMessage"
TRANSFORM_TYPE = "geometry_msgs/msg/TransformStamped"
TF_TYPES = (TF_TYPE, TRANSFORM_TYPE)
POSE_TYPES = ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry",
              "geometry_msgs/msg/PoseStamped")
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"

Progress = Callable[[int, int], None]


def ros_covariance_to_xi(covariance: Any, translation: Any) -> FloatArray:
    """ROS pose covariance (..., 6, 6) over ``(x, y, z, rotX, rotY, rotZ)`` (position error and
    fixed-axis rotation error, in the parent frame) at translation(s) (..., 3) -> gsv's
    ``xi = (rho, phi)`` covariance of the left perturbation ``T = Exp(xi) T_mean``."""
    c = np.asarray(covariance, dtype=float)
    t = np.asarray(translation, dtype=float)
    m = np.broadcast_to(np.eye(6), t.shape[:-1] + (6, 6)).copy()
    m[..., 0, 4], m[..., 0, 5] = -t[..., 2], t[..., 1]
    m[..., 1, 3], m[..., 1, 5] = t[..., 2], -t[..., 0]
    m[..., 2, 3], m[..., 2, 4] = -t[..., 1], t[..., 0]
    out: FloatArray = m @ c @ np.swapaxes(m, -1, -2)
    return 0.5 * (out + np.swapaxes(out, -1, -2))


class _Rows:
    """Transforms of one child frame (or one pose topic), in reading order: flat arrays (a
    long bag holds millions), parents as indices into ``names``."""

    __slots__ = ("covs", "index", "names", "ns", "parent_ids", "records", "vals")

    def __init__(self) -> None:
        self.ns = array("q")
        self.parent_ids = array("l")
        self.vals = array("d")
        self.records = array("q")
        self.index = array("l")  # the transform's place in its message
        self.names: dict[str, int] = {}
        self.covs: list[Any] = []

    def add(self, ns: int, parent: str, vals: Any, record: int, index: int = 0) -> None:
        names = self.names
        pid = names.get(parent)
        if pid is None:
            pid = names[parent] = len(names)
        self.ns.append(ns)
        self.parent_ids.append(pid)
        self.vals.extend(vals)
        self.records.append(record)
        self.index.append(index)

    def arrays(self) -> tuple[np.ndarray[Any, Any], np.ndarray[Any, Any], FloatArray,
                              np.ndarray[Any, Any]]:
        """(ns, parent ids, (N, 7) values, records)."""
        return (np.frombuffer(self.ns, dtype=np.int64), np.frombuffer(self.parent_ids,
                dtype=np.int_ if array("l").itemsize == 8 else np.int32),
                np.frombuffer(self.vals, dtype=float).reshape(-1, 7),
                np.frombuffer(self.records, dtype=np.int64))

    def parent_names(self) -> list[str]:
        return list(self.names)


def _open(path: Any) -> Path:
    if not isinstance(path, str | os.PathLike):
        raise ArgumentTypeError(
            f"read_rosbag: path must be a bag file (ROS 1 .bag) or a ROS 2 bag directory; got "
            f"{type(path).__name__}"
        )
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"no such bag: {os.fspath(p)!r}")
    if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").exists():
        return p.parent  # a ROS 2 bag's storage file: the bag is its directory
    return p


def bag_topics(path: Any) -> list[tuple[str, str, int]]:
    """The topics of a ROS 1 or ROS 2 bag as ``(topic, message type, message count)``, sorted
    by topic, from the bag's index (no message is read). Raises :class:`FormatError` for a file
    that is not a readable bag."""
    p = _open(path)
    try:
        from rosbags.highlevel import AnyReader
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError("reading ROS bags needs rosbags: pip install "
                                  "'graph-state-variables[io]'") from None
    try:
        with AnyReader([p]) as reader:
            counts: dict[tuple[str, str], int] = {}
            for c in reader.connections:
                key = (c.topic, c.msgtype)
                counts[key] = counts.get(key, 0) + int(c.msgcount)
    except Exception as exc:  # rosbags raises its own (and struct/OS) errors for a bad file
        raise FormatError(f"not a readable ROS 1 or ROS 2 bag ({type(exc).__name__}: {exc}); "
                          "expected a rosbag1 file or a rosbag2 directory (sqlite3 or MCAP)",
                          path=os.fspath(p), record=0) from None
    return [(topic, kind, n) for (topic, kind), n in sorted(counts.items())]


def _topics(topics: Any, what: str) -> tuple[str, ...]:
    if isinstance(topics, str) or not isinstance(topics, Sequence | set | frozenset):
        raise ArgumentTypeError(f"read_rosbag: {what} must be a sequence of topic names; got "
                                f"{topics!r}")
    for t in topics:
        if not isinstance(t, str):
            raise ArgumentTypeError(f"read_rosbag: {what} must be topic names; got {t!r}")
    return tuple(topics)


def read_rosbag(
    path: Any,
    topics: Sequence[str] = ("/tf", "/tf_static"),
    *,
    static_topics: Sequence[str] = ("/tf_static",),
    poses: Mapping[str, str | None] | Sequence[str] = (),
    joint_states: Mapping[str, Robot | str | os.PathLike[str]] | None = None,
    name: str = "tf",
    epoch_ns: int = 0,
    invalid: Invalid = "raise",
    progress: Progress | None = None,
) -> BasisGSV[Transform]:
    """Read the tf tree of a ROS 1 or ROS 2 bag into a :class:`gsv.BasisGSV` of Transform.

    Parameters
    ----------
    path
        A ROS 1 ``.bag`` file or a ROS 2 bag directory (sqlite3 or MCAP; its ``.db3``/``.mcap``
        file also works). A missing path raises ``FileNotFoundError``.
    topics
        The tf topics to read, ``tf2_msgs/TFMessage`` or ``geometry_msgs/TransformStamped``
        (one transform per message, e.g. Vicon); those in ``static_topics`` give constant
        edges (the latest message of each child frame).
    poses
        Pose topics: ``{topic: child_frame}`` for ``PoseWithCovarianceStamped`` and
        ``PoseStamped`` (a pose of ``child_frame`` in ``header.frame_id``; PoseStamped
        carries no covariance), ``None`` (or a sequence of topics) for ``Odometry``, whose
        ``child_frame_id`` names it. Each becomes its own edge, beside any tf edge.
    joint_states
        ``{topic: robot}``: ``sensor_msgs/JointState`` topics and the robot they move, a
        :class:`gsv.io.Robot` (from :func:`gsv.io.read_urdf`; recorded into, so its
        ``link_poses`` and ``gsv`` answer too) or a URDF path. Each message's positions are
        recorded at its stamp (stamps sorted, the first message of a stamp kept per joint),
        as measured (limits are not checked, as robot_state_publisher does not); names that
        are no settable one-coordinate joint of the robot (other robots' joints, mimic
        joints, which follow their leaders) are ignored. The robot's joint edges join the
        graph. A message whose ``name`` and ``position`` lengths differ, or with a
        non-finite position, is refused (``invalid="skip"``: dropped).
    epoch_ns
        Stamps become ``(stamp_ns - epoch_ns) / 1e9`` seconds (correctly rounded within 104
        days of it). Unix stamps (about 1.7e9 s) resolve only about 0.24 µs as float seconds:
        stamps closer than that are refused (:class:`~gsv.io.FormatError`) unless an
        ``epoch_ns`` near the data keeps them apart.
    invalid
        ``"raise"`` (default): a transform tf2 would drop (NaN, non-unit quaternion, empty or
        equal frame ids) raises :class:`~gsv.io.FormatError` naming its record; ``"skip"``
        drops it, as tf2 does.
    progress
        ``progress(done, total)`` called as messages are read (at most ~100 times).

    Records are numbered from 1 in the order read (the bag's time order over the topics read).
    """
    p = _open(path)
    topics = _topics(topics, "topics")
    static = set(_topics(static_topics, "static_topics"))
    if isinstance(poses, Mapping):
        pose_child = {str(k): v for k, v in poses.items()}
    else:
        pose_child = {t: None for t in _topics(poses, "poses")}
    robots = _robots(joint_states)
    if invalid not in ("raise", "skip"):
        raise InvalidArgumentError(f"read_rosbag: invalid must be 'raise' or 'skip'; got "
                                   f"{invalid!r}")
    epoch_ns = check_epoch(epoch_ns, "read_rosbag")
    if progress is not None and not callable(progress):
        raise ArgumentTypeError(f"read_rosbag: progress must be callable; got {progress!r}")
    where = os.fspath(p)
    frames: dict[str, _Rows] = {}
    static_frames: set[str] = set()
    pose_rows: dict[tuple[str, str], _Rows] = {}
    joint_rows: dict[tuple[str, str], _Rows] = {}

    def fail(msg: str, record: int | None) -> FormatError:
        return FormatError(msg, path=where, record=record)

    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError("reading ROS bags needs rosbags: pip install "
                                  "'graph-state-variables[io]'") from None

    record = 0
    rec_topic = array("l", [-1])  # the topic of each record (record 0: none)
    topic_ids: dict[str, int] = {}
    try:
        reader_cm = AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader = reader_cm.__enter__()
    except Exception as exc:  # rosbags raises its own (and struct/OS) errors for a bad file
        raise fail(f"not a readable ROS 1 or ROS 2 bag ({type(exc).__name__}: {exc}); expected "
                   "a rosbag1 file or a rosbag2 directory (sqlite3 or MCAP)", 0) from None
    try:
        wanted = set(topics) | set(pose_child) | set(robots)
        conns = [c for c in reader.connections if c.topic in wanted]
        if not conns:  # (rosbags reads every topic when given no connection)
            held = ", ".join(sorted({f"{c.topic} [{c.msgtype}]" for c in reader.connections}))
            asked = (f"none of the topics asked for ({', '.join(sorted(wanted))}) is in this bag"
                     if wanted else "no topic was asked for (topics and poses are empty)")
            raise fail(f"{asked}; it holds {held or 'no topic'} (pass topics=, static_topics= "
                       "or poses=)", 0)
        total = sum(c.msgcount for c in conns)
        step = max(1, -(-total // 100))  # at most ~100 calls
        messages = reader.messages(connections=conns)
        while True:
            try:
                item = next(messages)
            except StopIteration:
                break
            except Exception as exc:
                raise fail(f"cannot read the next message ({type(exc).__name__}: {exc}); "
                           "the bag is truncated or corrupt", record + 1) from None
            conn, _, raw = item
            record += 1
            rec_topic.append(topic_ids.setdefault(conn.topic, len(topic_ids)))
            if progress is not None and (record % step == 0 or record == total):
                progress(record, total)
            topic = conn.topic
            if topic in pose_child:
                if conn.msgtype not in POSE_TYPES:
                    raise fail(f"topic {topic!r} holds {conn.msgtype}; a pose topic must hold "
                               f"{' or '.join(POSE_TYPES)}", record)
                msg = _deserialize(reader, raw, conn.msgtype, record, fail)
                _pose_row(msg, conn.msgtype, topic, pose_child[topic], record, pose_rows, fail)
                continue
            if topic in robots:
                if conn.msgtype != JOINT_STATE_TYPE:
                    raise fail(f"topic {topic!r} holds {conn.msgtype}; a joint-state topic "
                               f"must hold {JOINT_STATE_TYPE}", record)
                msg = _deserialize(reader, raw, conn.msgtype, record, fail)
                _joint_row(msg, topic, robots[topic], record, joint_rows, invalid, fail)
                continue
            if conn.msgtype not in TF_TYPES:
                raise fail(f"topic {topic!r} holds {conn.msgtype}; a tf topic must hold "
                           f"{' or '.join(TF_TYPES)}", record)
            msg = _deserialize(reader, raw, conn.msgtype, record, fail)
            is_static = topic in static
            for k, ts in enumerate((msg,) if conn.msgtype == TRANSFORM_TYPE else msg.transforms):
                h = ts.header
                st = h.stamp
                parent, child = h.frame_id, ts.child_frame_id
                if parent[:1] == "/":
                    parent = parent[1:]
                if child[:1] == "/":
                    child = child[1:]
                rows = frames.get(child)
                if rows is None:  # tf2: a frame's first message makes its cache static or not
                    rows = frames[child] = _Rows()
                    if is_static:
                        static_frames.add(child)
                p, r = ts.transform.translation, ts.transform.rotation
                pid = rows.names.get(parent)  # rows.add, inlined (millions of transforms)
                if pid is None:
                    pid = rows.names[parent] = len(rows.names)
                rows.ns.append(st.sec * 1_000_000_000 + st.nanosec)
                rows.parent_ids.append(pid)
                rows.vals.extend((p.x, p.y, p.z, r.x, r.y, r.z, r.w))
                rows.records.append(record)
                rows.index.append(k)
    finally:
        reader_cm.__exit__(None, None, None)
    statics = {c: r for c, r in frames.items() if c in static_frames}
    dynamic = {c: r for c, r in frames.items() if c not in static_frames}
    frames.clear()  # _build frees each frame's rows once its edge holds them
    g = _build(name, epoch_ns, dynamic, statics, pose_rows, fail, invalid,
               lambda r: list(topic_ids)[rec_topic[r]], robots, joint_rows)
    return g


def _robots(joint_states: Any) -> dict[str, Robot]:
    """``joint_states`` checked: topic -> Robot (URDF paths read)."""
    if joint_states is None:
        return {}
    if not isinstance(joint_states, Mapping):
        raise ArgumentTypeError(f"read_rosbag: joint_states must be a mapping topic -> robot "
                                f"(a gsv.io.Robot or a URDF path); got {joint_states!r}")
    out: dict[str, Robot] = {}
    for topic, robot in joint_states.items():
        if not isinstance(topic, str):
            raise ArgumentTypeError(f"read_rosbag: joint_states keys must be topic names; got "
                                    f"{topic!r}")
        if isinstance(robot, str | os.PathLike):
            robot = read_urdf(robot)
        elif not isinstance(robot, Robot):
            raise ArgumentTypeError(
                f"read_rosbag: joint_states[{topic!r}] must be a gsv.io.Robot (read_urdf) or a "
                f"URDF path; got {type(robot).__name__}")
        out[topic] = robot
    return out


def _joint_row(msg: Any, topic: str, robot: Robot, record: int,
               joint_rows: dict[tuple[str, str], _Rows], invalid: Invalid, fail: Any) -> None:
    """One JointState message: each settable joint's position at its stamp."""
    names, positions = list(msg.name), np.asarray(msg.position, dtype=float).ravel()
    if len(names) != len(positions) or not np.all(np.isfinite(positions)):
        if invalid == "skip":
            return
        if len(names) != len(positions):
            raise fail(f"{topic}: {len(names)} joint names but {len(positions)} positions; "
                       "a JointState needs one position per name", record)
        raise fail(f"{topic}: a NaN or infinite joint position in {positions.tolist()}", record)
    settable = set(robot.joint_names)
    st = msg.header.stamp
    ns = st.sec * 1_000_000_000 + st.nanosec
    for jname, q in zip(names, positions.tolist(), strict=True):
        if jname in settable and robot.joints[jname].nq == 1:
            rows = joint_rows.setdefault((topic, jname), _Rows())  # vals: one per sample
            rows.ns.append(ns)
            rows.vals.append(q)
            rows.records.append(record)


def _deserialize(reader: Any, raw: Any, msgtype: str, record: int, fail: Any) -> Any:
    try:
        return reader.deserialize(raw, msgtype)
    except Exception as exc:  # a message that does not decode as its type
        raise fail(f"message does not decode as {msgtype} ({type(exc).__name__}: {exc})",
                   record) from None


def _pose_row(msg: Any, msgtype: str, topic: str, child: str | None, record: int,
              pose_rows: dict[tuple[str, str], _Rows], fail: Any) -> None:
    header = msg.header
    parent = strip_slash(header.frame_id)
    if msgtype.endswith("Odometry"):
        child = child or strip_slash(msg.child_frame_id)
    elif not child:
        raise fail(f"pose topic {topic!r} holds {msgtype.rsplit('/', 1)[-1]}, which names no "
                   "child frame: give it as poses={topic: 'child_frame'}", record)
    stamped = msgtype == "geometry_msgs/msg/PoseStamped"
    pose = msg.pose if stamped else msg.pose.pose
    vals = (pose.position.x, pose.position.y, pose.position.z, pose.orientation.x,
            pose.orientation.y, pose.orientation.z, pose.orientation.w)
    reason = invalid_reason(parent, child, np.array(vals, dtype=float))
    if reason is not None:
        raise fail(f"{topic}: {reason}", record)
    cov = np.zeros(36) if stamped else np.asarray(msg.pose.covariance, dtype=float)
    if cov.shape != (36,) or not np.all(np.isfinite(cov)):
        raise fail(f"{topic}: pose.covariance must be 36 finite numbers; got {cov.tolist()}",
                   record)
    c = cov.reshape(6, 6)
    if np.max(np.abs(c - c.T), initial=0.0) > 1e-9 * max(1.0, float(np.max(np.abs(c)))) or \
            np.min(np.linalg.eigvalsh(0.5 * (c + c.T))) < -1e-12 * max(1.0, float(np.trace(c))):
        raise fail(f"{topic}: pose.covariance is not symmetric positive semi-definite", record)
    key = (topic, child)
    rows = pose_rows.setdefault(key, _Rows())
    if rows.names and parent not in rows.names:
        raise fail(f"{topic}: frame {child!r} had parent {next(iter(rows.names))!r} (record "
                   f"{rows.records[0]}), now {parent!r}; one pose topic keeps one parent",
                   record)
    rows.add(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec, parent, vals, record)
    rows.covs.append(c)


def _seconds(ns: np.ndarray[Any, Any], epoch_ns: int, records: np.ndarray[Any, Any],
             what: str, fail: Any) -> FloatArray:
    """The float seconds of increasing nanosecond stamps, refused where two distinct stamps
    become one float (far from ``epoch_ns``)."""
    t = stamp_seconds(ns, epoch_ns)
    same = np.flatnonzero(t[1:] <= t[:-1])
    if same.size:
        k = int(same[0])
        raise fail(
            f"{what}: stamps {int(ns[k])} and {int(ns[k + 1])} ns are both {t[k]!r} s past "
            f"epoch_ns={epoch_ns}: float seconds that far from the epoch cannot tell them apart; "
            f"pass epoch_ns near the data (e.g. read_rosbag(..., epoch_ns={int(ns[0])}))",
            int(records[k + 1]))
    return t


def _check(child: str, rows: _Rows, invalid: Invalid, fail: Any,
           topic_of: Callable[[int], str]) -> np.ndarray[Any, Any] | FormatError | None:
    """The rows tf2 would take (a boolean mask; None: all), or the FormatError of the first
    record tf2 would drop, with ``invalid="raise"``. Vectorized over the rows."""
    _, pids, vals, records = rows.arrays()
    n2 = np.einsum("ij,ij->i", vals[:, 3:], vals[:, 3:])
    bad = ~np.all(np.isfinite(vals), axis=1) | ~(np.abs(n2 - 1.0) < QUATERNION_TOLERANCE)
    names = rows.parent_names()
    bad_parent = np.array([not child or not nm or nm == child for nm in names])
    if np.any(bad_parent):
        bad |= bad_parent[pids]
    if not np.any(bad):
        return None
    if invalid == "skip":
        ok: np.ndarray[Any, Any] = ~bad
        return ok
    k = int(np.argmax(bad))
    reason = invalid_reason(names[pids[k]], child, vals[k])
    rec = int(records[k])
    err: FormatError = fail(f"{topic_of(rec)} transform {rows.index[k]}: {reason}", rec)
    return err


def _build(name: str, epoch_ns: int, dynamic: dict[str, _Rows], statics: dict[str, _Rows],
           pose_rows: dict[tuple[str, str], _Rows], fail: Any, invalid: Invalid,
           topic_of: Callable[[int], str], robots: dict[str, Robot],
           joint_rows: dict[tuple[str, str], _Rows]) -> BasisGSV[Transform]:
    """Check what was read (the first invalid record, in record order, raises), then build the
    graph: nothing was built before."""
    masks: dict[int, np.ndarray[Any, Any] | None] = {}
    errors: list[FormatError] = []
    for child, rows in (*statics.items(), *dynamic.items()):
        m = _check(child, rows, invalid, fail, topic_of)
        if isinstance(m, FormatError):
            errors.append(m)
        else:
            masks[id(rows)] = m
    if errors:
        raise min(errors, key=lambda e: e.record if isinstance(e.record, int) else 0)
    joints = _joint_samples(robots, joint_rows, epoch_ns, fail)
    g = BasisGSV(name, Transform)
    for child in list(statics):
        rows = statics.pop(child)
        ns, pids, vals, _ = _selected(rows, masks[id(rows)])
        if not len(ns):
            continue
        m = matrices(vals[-1:])[0]
        g.add_edge(rows.parent_names()[pids[-1]], child, Transform.from_matrix(m))
    for child in list(dynamic):  # popped: a long bag's rows are freed frame by frame
        rows = dynamic.pop(child)
        ns, pids, vals, recs = _selected(rows, masks.pop(id(rows)))
        names = rows.parent_names()
        del rows
        if not len(ns):
            continue
        keep = first_per_stamp(ns)
        ns, pids, vals, recs = ns[keep], pids[keep], vals[keep], recs[keep]
        t = _seconds(ns, epoch_ns, recs, f"frame {child!r}", fail)
        values = trusted(matrices(vals))
        if np.all(pids == pids[0]):
            parent = names[pids[0]]
            sv: StateVariable[Transform] = StateVariable(f"tf:{parent}->{child}", Transform)
            sv.update_many(t, values)
            g.add_edge(parent, child, sv)
            continue
        _reparented(g, child, names, pids, ns, t, values, epoch_ns)
    for (topic, child), rows in pose_rows.items():
        ns, _, vals, recs = rows.arrays()
        keep = first_per_stamp(ns)
        t = _seconds(ns[keep], epoch_ns, recs[keep], f"{topic} frame {child!r}", fail)
        m = matrices(vals[keep])
        covs = np.array(rows.covs)[keep]
        cov = ros_covariance_to_xi(covs, m[:, :3, 3]) if np.any(covs) else None
        parent = rows.parent_names()[0]
        psv: StateVariable[Transform] = StateVariable(f"{topic}:{parent}->{child}", Transform)
        psv.update_many(t, Transform.from_matrix(m, cov))
        g.add_edge(parent, child, psv)
    for topic, robot in robots.items():
        for jname, (t, q) in joints.get(topic, {}).items():
            robot.set_joint_positions(t, {jname: q}, check_limits=False)
        for e in robot.gsv.edges:
            g.add_edge(e.frm, e.to, e.source)
    return g


def _joint_samples(robots: dict[str, Robot], joint_rows: dict[tuple[str, str], _Rows],
                   epoch_ns: int, fail: Any) -> dict[str, dict[str, tuple[FloatArray, Any]]]:
    """Per joint-state topic, each joint's (times, positions): sorted by stamp, the first of a
    stamp kept; checked to come after what its robot already holds (nothing is recorded
    before every joint is checked)."""
    out: dict[str, dict[str, tuple[FloatArray, Any]]] = {}
    seen: dict[int, str] = {}
    for (topic, jname), rows in joint_rows.items():
        robot = robots[topic]
        ns = np.frombuffer(rows.ns, dtype=np.int64)
        recs = np.frombuffer(rows.records, dtype=np.int64)
        q = np.frombuffer(rows.vals, dtype=float)
        keep = first_per_stamp(ns)
        t = _seconds(ns[keep], epoch_ns, recs[keep], f"{topic} joint {jname!r}", fail)
        sv = robot.state_variables[jname]
        other = seen.setdefault(id(sv), topic)
        if other != topic:
            raise InvalidArgumentError(
                f"read_rosbag: joint {jname!r} of robot {robot.name!r} is on joint-state topics "
                f"{other!r} and {topic!r}; give each robot one topic")
        if len(sv) and not t[0] > sv.latest_time():
            raise InvalidArgumentError(
                f"read_rosbag: robot {robot.name!r} already holds joint {jname!r} up to "
                f"t={sv.latest_time()!r}; the bag's {topic} starts at t={float(t[0])!r} (pass "
                "a robot without those samples, e.g. a new read_urdf)")
        out.setdefault(topic, {})[jname] = (t, q[keep])
    return out


def _selected(rows: _Rows, mask: np.ndarray[Any, Any] | None) -> tuple[Any, Any, Any, Any]:
    arrays = rows.arrays()
    return arrays if mask is None else tuple(a[mask] for a in arrays)


def _reparented(g: BasisGSV[Transform], child: str, names: list[str], pids: np.ndarray[Any, Any],
                ns: np.ndarray[Any, Any], t: FloatArray, values: Transform,
                epoch_ns: int) -> None:
    """One edge per parent of ``child``, each covering the runs of messages with that parent
    (interpolated inside a run, the run's last value held until just before the next run)."""
    pieces: dict[str, list[Any]] = {}
    n = len(ns)
    change = np.flatnonzero(pids[1:] != pids[:-1]) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [n]]) - 1
    for start, end in zip(starts.tolist(), ends.tolist(), strict=True):
        parent = names[pids[start]]
        label = f"tf:{parent}->{child}"
        out = pieces.setdefault(parent, [])
        if end > start:
            tl = SampledTimeline(Transform, name=f"{label} [{t[start]!r}, {t[end]!r}]")
            tl.extend(t[start:end + 1], values[start:end + 1])
            out.append(tl)
        if end + 1 < n:  # held up to the float just before the next parent's first message
            # (a query between the two stamps, which tf2 truncates to whole nanoseconds,
            # finds the held value: no gap)
            stop = float(np.nextafter(t[end + 1], -np.inf))
            if end == start or stop > t[end]:
                out.append(ConstantTimeline(values[end], start=float(t[end]),
                                            end=max(stop, float(t[end])), name=f"{label} held"))
        elif end == start:
            out.append(ConstantTimeline(values[end], start=float(t[end]), end=float(t[end]),
                                        name=f"{label} last"))
    for parent, tls in pieces.items():
        g.add_edge(parent, child, PiecewiseTimeline(tls, name=f"tf:{parent}->{child}"))
