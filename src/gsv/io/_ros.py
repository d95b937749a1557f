"""tf messages into a GSV, the way tf2's ``BufferCore.setTransform`` takes them.

:class:`TransformIngest` is for people who run gsv inside a ROS node: hand it what a ``/tf``
callback receives (a ``tf2_msgs/TFMessage``, its ``transforms`` list, one
``geometry_msgs/TransformStamped``, or the same as plain dicts) and it records every transform
with one ``update_many`` per edge, creating the edge ``header.frame_id -> child_frame_id`` on
first sight. :func:`gsv.io.read_rosbag` uses the same rules for a whole bag.

The rules are tf2's (geometry2 0.7.6, ``tf2/src/buffer_core.cpp`` and ``cache.cpp``):

- a leading ``/`` is stripped from frame ids;
- a message with a NaN, a quaternion whose squared norm is 0.01 or more away from 1, an empty
  frame id, or ``frame_id == child_frame_id`` is invalid (tf2 logs and drops it; here it raises,
  or is skipped with ``invalid="skip"``); quaternions within that tolerance are normalized;
- a second message for the same child frame and stamp is ignored (tf2's ``TF_REPEATED_DATA``:
  the first one received stays); older stamps are inserted in time order;
- a child's first message makes it static or dynamic for good, as tf2 allocates its cache: the
  latest message for a static child replaces the previous one whatever its stamp, topic and
  parent; a dynamic child takes every message (``/tf_static`` ones too) as a sample at its
  stamp;
- a dynamic child re-parented (a message with a new parent, stamped after the child's latest)
  gets a new edge from that parent, an *episode*; the previous episode's last value is held
  until just before the new parent's first message (one sample added there), as tf2's
  ``TimeCache::getData`` holds the older record between records of different parents. A late
  message goes to the episode whose span holds its stamp; one naming another parent than
  that episode's (tf2 would insert it, changing the parent twice) raises, or is skipped with
  ``invalid="skip"``, unless its stamp is held already (a repeat, ignored).

Unlike tf2 (whose cache keeps ``cache_time``, 10 s by default) the whole history is kept
unless ``window`` is given (then also episodes older than the window leave the graph at the
next change of parent).
Stamps become float seconds ``(stamp_ns - epoch_ns) / 1e9``, correctly rounded within 2**53 ns
(104 days) of the epoch, so a query at ``15.0`` or ``0.29`` finds the sample stamped there: with
today's Unix stamps (~1.7e9 s, where float64 resolves ~0.24 us) pass an ``epoch_ns`` near the
data to keep nanoseconds.
"""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, NoReturn

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, GSVError, InvalidArgumentError, InvalidTimeError
from ..graph import Edge
from ..relations import Transform
from ..timelines import StateVariable

__all__ = ["TransformIngest", "transform_fields"]

#: the names of the state variables the ingest makes: tf:PARENT->CHILD, #k for later episodes
_LABEL = re.compile(r"tf:(.+)->(.+?)(?:#(\d+))?")

#: tf2's QUATERNION_NORMALIZATION_TOLERANCE on |q|^2 - 1.
QUATERNION_TOLERANCE = 10e-3

Invalid = Literal["raise", "skip"]


def _get(obj: Any, name: str) -> Any:
    if type(obj) is dict or isinstance(obj, Mapping):
        return obj[name]
    return getattr(obj, name)


#: How far from 1970 an ``epoch_ns`` may be (146 years): stamps minus it stay in int64.
EPOCH_LIMIT_NS = 2**62


def check_epoch(epoch_ns: Any, what: str) -> int:
    """``epoch_ns`` as an int, refused unless an integer within ``EPOCH_LIMIT_NS`` of 1970."""
    if isinstance(epoch_ns, bool) or not isinstance(epoch_ns, int | np.integer):
        raise ArgumentTypeError(
            f"{what}: epoch_ns must be an integer number of nanoseconds; got {epoch_ns!r}")
    if abs(int(epoch_ns)) > EPOCH_LIMIT_NS:
        raise InvalidArgumentError(
            f"{what}: epoch_ns must be within 2**62 ns (146 years) of 1970, as stamps are; "
            f"got {int(epoch_ns)}")
    return int(epoch_ns)


def stamp_seconds(ns: Any, epoch_ns: int) -> FloatArray:
    """Float seconds of integer nanosecond stamps past ``epoch_ns``: ``(ns - epoch_ns) / 1e9``,
    correctly rounded where they are within 2**53 ns (104 days) of it (an exact integer divided
    once: 15 s is 15.0, 0.29 s is 0.29, where ``* 1e-9`` gave 15.000000000000002 and
    0.29000000000000004); farther, whole seconds plus the nanoseconds' fraction (within an ulp)."""
    d = np.asarray(ns, dtype=np.int64) - np.int64(epoch_ns)
    out: FloatArray = np.array(d.astype(np.float64) / 1e9)  # (an array for one stamp too)
    big = np.abs(d) > 2**53
    if np.any(big):
        whole, part = np.divmod(d[big], 1_000_000_000)
        out[big] = whole.astype(np.float64) + part / 1e9
    return out


def _stamp_ns(stamp: Any) -> int:
    """Integer nanoseconds of a ROS 2 (sec, nanosec), ROS 1 (secs, nsecs) stamp, a rospy Time
    (``to_nsec``), or a number of seconds."""
    if isinstance(stamp, int | float) and not isinstance(stamp, bool):
        if not math.isfinite(stamp):
            raise InvalidTimeError(f"a stamp must be a finite number of seconds; got {stamp!r}")
        return round(stamp * 1e9)
    for s, n in (("sec", "nanosec"), ("secs", "nsecs")):
        try:
            whole, part = _get(stamp, s), _get(stamp, n)
        except (KeyError, AttributeError):
            continue
        frac = _whole(part, f"stamp.{n}")
        if not 0 <= frac < 1_000_000_000:
            raise InvalidTimeError(f"stamp.{n} must be in [0, 999999999] (a ROS stamp's "
                                   f"nanoseconds past its seconds); got {frac}")
        return _whole(whole, f"stamp.{s}") * 1_000_000_000 + frac
    to_nsec = getattr(stamp, "to_nsec", None)
    if callable(to_nsec):
        return int(to_nsec())
    raise KeyError("stamp (sec/nanosec or secs/nsecs)")


def _whole(x: Any, what: str) -> int:
    """An integer field of a stamp: an int, or a float holding a whole number (a fraction
    would be dropped: refused, as are NaN, inf, bools and strings)."""
    if isinstance(x, bool) or not isinstance(x, int | float | np.integer | np.floating):
        raise ArgumentTypeError(f"{what} must be an integer; got {x!r}")
    if isinstance(x, float | np.floating) and not (math.isfinite(x) and float(x).is_integer()):
        raise InvalidTimeError(f"{what} must be a whole number (seconds and nanoseconds are "
                               f"integers in a ROS stamp; or pass the stamp as a float of "
                               f"seconds); got {float(x)!r}")
    return int(x)


def _number(x: Any, what: str) -> float:
    """A float64 field of a message: a number (a string, as ``"1"``, or a bool is refused, as
    ROS's typed fields would)."""
    if type(x) is float:
        return x
    if isinstance(x, bool | np.bool_) or not isinstance(x, int | float | np.integer
                                                        | np.floating):
        raise ArgumentTypeError(f"{what} must be a number; got {x!r}")
    return float(x)


def strip_slash(frame: str) -> str:
    """tf2's ``stripSlash``: one leading ``/`` removed."""
    return frame[1:] if frame.startswith("/") else frame


def transform_fields(msg: Any) -> tuple[int, str, str, tuple[float, ...]]:
    """``(stamp_ns, frame_id, child_frame_id, (tx, ty, tz, qx, qy, qz, qw))`` of one
    TransformStamped-shaped object or dict (frame ids with the leading ``/`` stripped)."""
    try:
        header = _get(msg, "header")
        ns = _stamp_ns(_get(header, "stamp"))
        parent = strip_slash(str(_get(header, "frame_id")))
        child = strip_slash(str(_get(msg, "child_frame_id")))
        tr = _get(msg, "transform")
        p, r = _get(tr, "translation"), _get(tr, "rotation")
        vals = tuple(_number(_get(p, k), f"transform.translation.{k}") for k in "xyz") + tuple(
            _number(_get(r, k), f"transform.rotation.{k}") for k in "xyzw")
    except GSVError:
        raise  # a bad stamp says what is wrong with it
    except (KeyError, AttributeError, TypeError, ValueError) as exc:
        raise ArgumentTypeError(
            "expected a geometry_msgs/TransformStamped (or the same as a dict): header.stamp "
            "(sec, nanosec or secs, nsecs), header.frame_id, child_frame_id, "
            f"transform.translation.x/y/z, transform.rotation.x/y/z/w; missing or bad: {exc}"
        ) from None
    return ns, parent, child, vals


def invalid_reason(parent: str, child: str, vals: Sequence[float] | FloatArray) -> str | None:
    """Why tf2 would drop this transform (None if it takes it); ``vals`` its seven numbers
    (checked one by one: for one message, faster than numpy)."""
    if not child:
        return "child_frame_id is empty (tf2: TF_NO_CHILD_FRAME_ID)"
    if not parent:
        return "header.frame_id is empty (tf2: TF_NO_FRAME_ID)"
    if parent == child:
        return f"frame_id and child_frame_id are both {child!r} (tf2: TF_SELF_TRANSFORM)"
    numbers = [float(v) for v in vals]
    if not all(math.isfinite(v) for v in numbers):
        return f"a NaN or infinite number in the transform {numbers} (tf2: TF_NAN_INPUT)"
    x, y, z, w = numbers[3:]
    n2 = x * x + y * y + z * z + w * w
    if not abs(n2 - 1.0) < QUATERNION_TOLERANCE:
        return (f"quaternion (x, y, z, w) = {numbers[3:]} is not unit (squared norm "
                f"{n2:.6g}; tf2 accepts within {QUATERNION_TOLERANCE:g}: "
                "TF_DENORMALIZED_QUATERNION)")
    return None


def trusted(m: FloatArray) -> Transform:
    """A Transform of matrices made by :func:`matrices` from normalized quaternions (orthonormal
    to rounding): the unchecked internal constructor gsv's own layers use."""
    return Transform.core.new(m, None)  # takes the array and makes it read-only


def matrices(vals: FloatArray) -> FloatArray:
    """(N, 4, 4) homogeneous matrices of (N, 7) rows (tx, ty, tz, qx, qy, qz, qw), quaternions
    normalized (SciPy's conversion)."""
    m = np.zeros((len(vals), 4, 4))
    m[:, :3, :3] = Rotation.from_quat(vals[:, 3:]).as_matrix()
    m[:, :3, 3] = vals[:, :3]
    m[:, 3, 3] = 1.0
    return m


def first_per_stamp(ns: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
    """Indices of the samples tf2 keeps, in time order: sorted by stamp (stable), the first
    received of each stamp."""
    order = np.argsort(ns, kind="stable")
    s = ns[order]
    keep = np.ones(len(s), dtype=bool)
    keep[1:] = s[1:] != s[:-1]
    out: np.ndarray[Any, Any] = order[keep]
    return out


@dataclass
class _Frame:
    """What the ingest knows of one child frame: static or not, its parent and edge; for a
    dynamic frame, one *episode* of its parent (the frame re-parented live gets a new one)."""

    static: bool
    parent: str
    edge: Edge
    sv: StateVariable[Transform] | None = None
    last_ns: int = -(2**63)  # the latest stamp received (of this episode)
    first_ns: int = 2**63 - 1  # the earliest
    #: the episodes before this one, oldest first (only the current episode holds them)
    past: list[_Frame] = field(default_factory=list)
    #: the held sample's time (this episode's last value held until just before the next
    #: parent's first message, as tf2's TimeCache::getData holds it): None while current
    held: float | None = None
    #: what records into ``sv`` (``update``, ``update_many``): ``sv`` itself, or what the
    #: ingest's ``writer`` returned for it (a deployment's writer)
    out: Any = None

    def episodes(self) -> list[_Frame]:
        return [*self.past, self]


@dataclass
class _Step:
    """One change the ingest makes to a dynamic frame, planned before any is made."""

    kind: Literal["new", "append", "late"]
    parent: str
    ns: np.ndarray[Any, Any]
    vals: FloatArray
    episode: int = -1  # for "late": the index in the frame's episodes


class TransformIngest:
    """Records tf messages into :attr:`gsv` (a new ``BasisGSV`` of Transform named ``name``,
    or the one given), as tf2's ``BufferCore.setTransform`` would (see the module docstring).

    >>> ingest = TransformIngest()
    >>> msg = {"header": {"stamp": {"sec": 1, "nanosec": 0}, "frame_id": "/map"},
    ...        "child_frame_id": "base", "transform": {"translation": {"x": 1.0, "y": 0, "z": 0},
    ...        "rotation": {"x": 0, "y": 0, "z": 0, "w": 1.0}}}
    >>> ingest.add([msg])
    1
    >>> ingest.gsv.relationship("map", "base", t=1.0).translation.tolist()
    [1.0, 0.0, 0.0]

    A dynamic frame whose messages name a new parent (tf2 re-parents) gets a new edge from
    that parent, an *episode*, beside the old one: each answers where tf2 would use it (the
    old one up to just before the new parent's first message, holding its last value there
    with one added sample; the new one from that message on), so queries before the change
    still go through the old parent. A query over many times across a change needs
    ``per_time=True``; the latest value follows the current parent. With ``window``,
    episodes older than the window leave the graph at the next change of parent.
    """

    def __init__(self, gsv: BasisGSV[Transform] | None = None, *, name: str = "tf",
                 epoch_ns: int = 0, invalid: Invalid = "raise",
                 window: float | None = None,
                 writer: Callable[[StateVariable[Transform]], Any] | None = None) -> None:
        if gsv is None:
            gsv = BasisGSV(name, Transform)
        elif not isinstance(gsv, BasisGSV) or gsv.relation_type is not Transform:
            raise ArgumentTypeError(
                f"TransformIngest: gsv must be a gsv.BasisGSV of Transform; got {gsv!r}"
            )
        epoch_ns = check_epoch(epoch_ns, "TransformIngest")
        if invalid not in ("raise", "skip"):
            raise InvalidArgumentError(
                f"TransformIngest: invalid must be 'raise' or 'skip'; got {invalid!r}"
            )
        if window is not None:
            if isinstance(window, bool) or not isinstance(window, int | float) or not (
                    math.isfinite(window) and window > 0):
                raise InvalidArgumentError(
                    "TransformIngest: window must be a positive number of seconds (tf2's "
                    f"cache time: each dynamic frame keeps its last window seconds); got "
                    f"{window!r}")
            window = float(window)
        self.gsv = gsv
        self.epoch_ns = int(epoch_ns)
        self.invalid = invalid
        #: tf2's cache time: each dynamic frame's state variable keeps this many seconds
        self.window = window
        self.skipped = 0
        self._frames: dict[str, _Frame] = {}
        self._labels: dict[str, int] = {}  # state variable names made, with their counts
        self._lock = threading.RLock()  # add() from several callback threads takes turns
        #: called with each state variable the ingest makes, before its edge is added; returns
        #: what records into it (a deployment's ``basis``: gsv.Deployment.ingest passes it)
        self._writer = writer

    def resume(self, state_variables: Iterable[StateVariable[Transform]]) -> int:
        """Take up frames from state variables an earlier run of the ingest made (named
        ``tf:PARENT->CHILD``, ``#k`` for a parent's later episodes) with their histories, as
        a restarted process's store restores them (:meth:`gsv.Deployment.ingest` does this):
        each child's episodes in the order of their first samples, the latest current, so
        that new messages extend it or re-parent from it. Returns how many frames. Refused
        (changing nothing) for a name of another form, an empty history, another type, or a
        frame the ingest knows already."""
        with self._lock:
            groups: dict[str, list[tuple[float, str, StateVariable[Transform]]]] = {}
            counts: dict[str, int] = {}
            for sv in state_variables:
                m = _LABEL.fullmatch(getattr(sv, "name", ""))
                if not isinstance(sv, StateVariable) or m is None:
                    raise InvalidArgumentError(
                        f"TransformIngest.resume: {sv!r} is not a state variable named "
                        "tf:PARENT->CHILD (or tf:PARENT->CHILD#k), as the ingest names them")
                if sv.relation_type is not Transform or not len(sv):
                    raise InvalidArgumentError(
                        f"TransformIngest.resume: {sv.name!r} must be a Transform state "
                        "variable with samples")
                parent, child, k = m.group(1), m.group(2), int(m.group(3) or 1)
                if self._current(child) is not None:
                    raise InvalidArgumentError(
                        f"TransformIngest.resume: frame {child!r} is known already")
                groups.setdefault(child, []).append((float(sv.times[0]), parent, sv))
                label = f"tf:{parent}->{child}"
                counts[label] = max(counts.get(label, 0), k)
            for label, k in counts.items():
                self._labels[label] = max(self._labels.get(label, 0), k)
            for child, eps in groups.items():
                eps.sort(key=lambda e: e[0])
                frames = []
                for j, (_, parent, sv) in enumerate(eps):
                    out = sv if self._writer is None else self._writer(sv)
                    edge = self.gsv.add_edge(parent, child, sv)
                    ts = sv.times
                    frame = _Frame(False, parent, edge, sv, self._ns(float(ts[-1])),
                                   self._ns(float(ts[0])), out=out)
                    if j + 1 < len(eps):  # a past episode: its last sample is the hold
                        frame.held = float(ts[-1])
                    frames.append(frame)
                frames[-1].past = frames[:-1]
                self._frames[child] = frames[-1]
            return len(groups)

    def _ns(self, t: float) -> int:
        """The stamp of float seconds ``t`` (to the float's resolution)."""
        return self.epoch_ns + round(t * 1e9)

    def seconds(self, ns: Any) -> FloatArray:
        """Float seconds of integer nanosecond stamps: ``(ns - epoch_ns) / 1e9`` (see
        ``gsv.io._ros.stamp_seconds``: correctly rounded)."""
        return stamp_seconds(ns, self.epoch_ns)

    def add(self, messages: Any, *, static: bool = False) -> int:
        """Record a TFMessage (``.transforms``), a list of TransformStamped, or one; returns how
        many transforms were recorded (duplicates of a stamp already held are not). A call
        that raises records nothing. Calls from several threads (callbacks) take turns, as
        tf2's ``setTransform`` does under its mutex."""
        msgs = _as_list(messages)
        with self._lock:
            if len(msgs) == 1 and not static:
                one = self._one(transform_fields(msgs[0]))
                if one is not None:
                    return one
            return self._add([transform_fields(m) for m in msgs], static)

    def _add(self, rows: list[Any], static: bool) -> int:
        skipped = 0
        by_child: dict[str, list[int]] = {}
        for i, (_, parent, child, vals) in enumerate(rows):
            reason = invalid_reason(parent, child, vals)
            if reason is not None:
                if self.invalid == "skip":
                    skipped += 1
                    continue
                raise InvalidArgumentError(f"transform {i} ({parent!r} -> {child!r}): {reason}")
            by_child.setdefault(child, []).append(i)
        # every step planned (and every refusal raised) before the first change; a static
        # frame's plan is its last message (tf2's StaticCache keeps the latest received); a
        # frame's one message that extends its current episode takes the streaming lane (a
        # TFMessage of 10 transforms: 0.6 instead of 4 ms); the parents planned so far count
        # for the loop check (two messages of one call can close a loop)
        overlay: dict[str, str] = {}
        plans: list[tuple[str, int | None, list[_Step]]] = []
        streamed: list[tuple[_Frame, int]] = []
        for child, idx in by_child.items():
            frame = self._current(child)
            if (frame is None and static) or (frame is not None and frame.static):
                parent = rows[idx[-1]][1]
                if self._loops(child, parent, overlay):
                    if self.invalid == "skip":
                        skipped += len(idx)
                        continue
                    self._refuse_loop(child, parent, overlay)
                overlay[child] = parent
                plans.append((child, idx[-1], []))
            elif len(idx) == 1 and not static and (lane := self._streaming(rows[idx[0]])):
                streamed.append((lane, idx[0]))
            else:
                steps, dropped = self._plan(child, frame, rows, idx, overlay)
                skipped += dropped
                plans.append((child, None, steps))
        self.skipped += skipped
        count = sum(self._stream(frame, rows[i]) for frame, i in streamed)
        for child, last, steps in plans:
            self._forget_removed(child)
            if last is not None:
                count += self._static(rows[last][1], child,
                                      np.array([rows[last][3]], dtype=float))
            count += sum(self._apply(child, step) for step in steps)
            if any(step.kind == "new" for step in steps):
                self._prune(self._frames[child])  # (after every step: indices stay valid)
        return count

    def _current(self, child: str) -> _Frame | None:
        """The frame of ``child``, or None when it is new, or when its current edge was
        removed from the graph (to re-parent it, or to drop it: the frame is new again)."""
        frame = self._frames.get(child)
        return None if frame is None or frame.edge.gsv is None else frame

    def _forget_removed(self, child: str) -> None:
        """A frame whose current edge was removed is dropped whole: its earlier episodes (the
        ingest's own edges, which the user may not know of) leave the graph too."""
        frame = self._frames.get(child)
        if frame is None or frame.edge.gsv is not None:
            return
        for ep in frame.past:
            if ep.edge.gsv is not None:
                self.gsv.remove_edge(ep.edge)
        del self._frames[child]

    def _one(self, row: tuple[int, str, str, tuple[float, ...]]) -> int | None:
        """The streaming lane (one /tf transform of a known dynamic frame, same parent, a newer
        stamp, valid): its quaternion normalized, one pose made by ``from_components``' one-pose
        lane and one ``update`` (60 µs instead of 300); None for anything else (the general
        path decides, with its messages)."""
        frame = self._streaming(row)
        if frame is None or not all(math.isfinite(v) for v in row[3]):
            return None
        x, y, z, w = row[3][3:]
        if not abs(x * x + y * y + z * z + w * w - 1.0) < QUATERNION_TOLERANCE:
            return None
        return self._stream(frame, row)

    def _streaming(self, row: tuple[int, str, str, tuple[float, ...]]) -> _Frame | None:
        """The frame whose current episode ``row`` extends (known, dynamic, the same parent,
        a newer stamp), else None."""
        ns, parent, child, _ = row
        frame = self._frames.get(child)
        if (frame is None or frame.static or frame.sv is None or frame.parent != parent
                or ns <= frame.last_ns or frame.edge.gsv is None):
            return None
        return frame

    def _stream(self, frame: _Frame, row: tuple[int, str, str, tuple[float, ...]]) -> int:
        """Record a valid ``row`` that extends ``frame``'s current episode."""
        assert frame.sv is not None
        ns = row[0]
        tx, ty, tz, x, y, z, w = row[3]
        n = math.sqrt(x * x + y * y + z * z + w * w)  # normalized as tf2 does
        value = Transform.from_components([tx, ty, tz], [x / n, y / n, z / n, w / n])
        d = ns - self.epoch_ns  # stamp_seconds' arithmetic on one Python int
        if abs(d) > 2**53:
            whole, part = divmod(d, 1_000_000_000)
            t = float(whole) + part / 1e9
        else:
            t = d / 1e9
        frame.out.update(t, value)
        frame.last_ns = ns
        return 1

    def _static(self, parent: str, child: str, vals: FloatArray) -> int:
        """tf2's StaticCache: the latest message of a static frame replaces its value (and its
        parent), whatever its stamp."""
        m = matrices(vals[-1:])[0]
        frame = self._frames.get(child)
        if frame is None:
            edge = self.gsv.add_edge(parent, child, Transform.from_matrix(m))
            self._frames[child] = _Frame(True, parent, edge)
            return 1
        current = frame.edge.source
        if (frame.parent == parent and isinstance(current, Transform)
                and np.array_equal(current.params, m)):
            return 1  # a latched /tf_static received again: nothing changes
        # the new edge first, then the old one out: a query in between finds one or the
        # other (never no path, as between a removal and an addition)
        edge = self.gsv.add_edge(parent, child, Transform.from_matrix(m))
        self.gsv.remove_edge(frame.edge)
        frame.edge, frame.parent = edge, parent
        return 1

    def _plan(self, child: str, frame: _Frame | None, rows: list[Any], idx: list[int],
              overlay: dict[str, str]) -> tuple[list[_Step], int]:
        """The steps that record a dynamic frame's messages ``rows[idx]`` (in arrival order),
        runs of one parent at a time, and how many messages were skipped: stamps after the
        frame's latest extend its current episode or, with another parent, start a new one;
        older stamps go to the episode whose span holds them, and must name its parent (else
        refused, or skipped), unless that episode holds the stamp already, recorded or planned
        in this call (a repeat, ignored whatever its parent: tf2's TF_REPEATED_DATA)."""
        episodes = [] if frame is None else frame.episodes()
        parents = [e.parent for e in episodes]
        starts = [e.first_ns for e in episodes]
        planned: list[set[int]] = [set() for _ in episodes]
        last = None if frame is None else frame.last_ns
        steps: list[_Step] = []
        skipped = 0

        def start(parent: str, ns: np.ndarray[Any, Any], vals: FloatArray) -> None:
            """A new episode of ``parent`` from these stamps."""
            steps.append(_Step("new", parent, ns, vals))
            parents.append(parent)
            starts.append(int(ns[0]))
            planned.append(set(ns.tolist()))
            overlay[child] = parent

        runs: list[list[int]] = []
        for i in idx:
            if runs and rows[runs[-1][-1]][1] == rows[i][1]:
                runs[-1].append(i)
            else:
                runs.append([i])
        for run in runs:
            parent = rows[run[0]][1]
            ns = np.array([rows[i][0] for i in run], dtype=np.int64)
            vals = np.array([rows[i][3] for i in run], dtype=float)
            keep = first_per_stamp(ns)  # sorted by stamp, the first received of a stamp
            ns, vals = ns[keep], vals[keep]
            if (last is None or parent != parents[-1]) and self._loops(child, parent, overlay):
                if self.invalid == "skip":
                    skipped += len(run)
                    continue
                self._refuse_loop(child, parent, overlay)
            if last is None:
                start(parent, ns, vals)
                last = int(ns[-1])
                continue
            late = ns <= last
            if np.any(late):
                late_ns, late_vals = ns[late], vals[late]
                where = np.maximum(np.searchsorted(np.array(starts), late_ns, "right") - 1, 0)
                for k in np.unique(where).tolist():
                    sel = where == k
                    if parents[k] != parent:
                        repeat = np.isin(late_ns, list(planned[k]))
                        if k < len(episodes):
                            repeat |= self._holds(episodes[k], late_ns)
                        sel &= ~repeat
                        if not np.any(sel):
                            continue
                        at = int(late_ns[sel][0])
                        if self.invalid == "skip":
                            skipped += int(np.count_nonzero(sel))
                            continue
                        raise InvalidArgumentError(
                            f"frame {child!r}: a message with parent {parent!r} stamped {at} "
                            f"ns arrived after newer ones, at a stamp where the frame's parent "
                            f"is {parents[k]!r} (its episodes of one parent each start at their "
                            "first message received; tf2 would insert it, gsv refuses it: "
                            "pass invalid='skip' to drop such messages)")
                    steps.append(_Step("late", parent, late_ns[sel], late_vals[sel], k))
                    planned[k].update(late_ns[sel].tolist())
            if np.all(late):
                continue
            ns, vals = ns[~late], vals[~late]
            if parent == parents[-1]:
                steps.append(_Step("append", parent, ns, vals))
                planned[-1].update(ns.tolist())
            else:
                start(parent, ns, vals)
            last = int(ns[-1])
        return steps, skipped

    def _chain(self, frame: str, overlay: dict[str, str]) -> list[str]:
        """``frame`` and its parents up to a root (or back to a frame seen): the parents
        planned in this call (``overlay``) first, then the current ones."""
        out = [frame]
        while True:
            x = out[-1]
            if x in overlay:
                up = overlay[x]
            elif (f := self._current(x)) is not None:
                up = f.parent
            else:
                break
            out.append(up)
            if up in out[:-1]:
                break
        return out[::-1]

    def _refuse_loop(self, child: str, parent: str, overlay: dict[str, str]) -> NoReturn:
        raise InvalidArgumentError(
            f"frame {child!r}: a message makes {parent!r} its parent, but {parent!r} is below "
            f"{child!r} ({' -> '.join(self._chain(parent, overlay))}): tf would hold a loop "
            "(tf2 refuses lookups through it); pass invalid='skip' to drop such messages")

    def _loops(self, child: str, parent: str, overlay: dict[str, str]) -> bool:
        """Whether ``parent`` has ``child`` among its ancestors (or is it)."""
        return child in self._chain(parent, overlay)

    def _apply(self, child: str, step: _Step) -> int:
        frame = self._frames.get(child)
        ns, vals = step.ns, step.vals
        if step.kind == "new":
            label = f"tf:{step.parent}->{child}"
            made = self._labels.get(label, 0)
            self._labels[label] = made + 1
            sv: StateVariable[Transform] = StateVariable(
                label if not made else f"{label}#{made + 1}", Transform,
                on_duplicate="replace", window=self.window)
            out = sv if self._writer is None else self._writer(sv)
            out.update_many(self.seconds(ns), trusted(matrices(vals)))
            if frame is not None:
                self._hold(frame, int(ns[0]))
            edge = self.gsv.add_edge(step.parent, child, sv)
            new = _Frame(False, step.parent, edge, sv, int(ns[-1]), int(ns[0]), out=out)
            if frame is not None:
                new.past, frame.past = [*frame.past, frame], []
            self._frames[child] = new
            return len(ns)
        assert frame is not None
        if step.kind == "append":
            assert frame.sv is not None
            frame.out.update_many(self.seconds(ns), trusted(matrices(vals)))
            frame.last_ns = int(ns[-1])
            return len(ns)
        return self._late(frame.episodes()[step.episode], ns, vals)

    def _late(self, ep: _Frame, ns: np.ndarray[Any, Any], vals: FloatArray) -> int:
        """Older stamps into episode ``ep`` (in time order, O(history) each, as tf2's list
        insert); a stamp already held is dropped (tf2 keeps the first received)."""
        sv = ep.sv
        assert sv is not None
        if ep.edge.gsv is None:  # its edge was removed from the graph: nothing to record into
            return 0
        dup = self._holds(ep, ns)
        ns, vals = ns[~dup], vals[~dup]
        if not len(ns):
            return 0
        ts = self.seconds(ns)
        values = trusted(matrices(vals))
        for k in range(len(ns)):
            t = float(ts[k])
            if ep.held is not None and t >= ep.held:
                # far from epoch_ns one float step spans ~240 ns: a stamp in the last one before
                # the next parent's first message is the held sample's (never past it)
                t = ep.held
            ep.out.update(t, values[k])
        if ep.held is not None and int(ns[-1]) > ep.last_ns:
            ep.out.update(ep.held, values[len(ns) - 1])  # the value held is the latest one's
        ep.last_ns = max(ep.last_ns, int(ns[-1]))
        ep.first_ns = min(ep.first_ns, int(ns[0]))
        return len(ns)

    def _holds(self, ep: _Frame, ns: np.ndarray[Any, Any]) -> np.ndarray[Any, Any]:
        """Which of the stamps ``ns`` episode ``ep`` holds a message of (not its held sample)."""
        assert ep.sv is not None
        ts = self.seconds(ns)
        held = ep.sv.times
        if not len(held):
            return np.zeros(len(ns), dtype=bool)
        pos = np.clip(np.searchsorted(held, ts), 0, len(held) - 1)
        out: np.ndarray[Any, Any] = (held[pos] == ts) & (ts != ep.held)
        return out

    def _hold(self, frame: _Frame, next_ns: int) -> None:
        """End ``frame``'s episode before the next parent's first message at ``next_ns``: its
        last value held until the float just before that stamp, by one sample there."""
        sv = frame.sv
        assert sv is not None
        # up to the float just before the next parent's first message: a query between the
        # two stamps (tf2 truncates it to whole nanoseconds) finds the held value, no gap
        stop = float(np.nextafter(self.seconds(np.array([next_ns]))[0], -np.inf))
        if frame.edge.gsv is not None and len(sv) and stop > sv.latest_time():
            frame.out.update(stop, sv.latest())
            frame.held = stop

    def _prune(self, frame: _Frame) -> None:
        """With a window, the episodes whose data all lie before the window leave the graph."""
        if self.window is None:
            return
        horizon = float(self.seconds(np.array([frame.last_ns]))[0]) - self.window
        keep = []
        for ep in frame.past:
            assert ep.sv is not None
            end = ep.held if ep.held is not None else float(
                self.seconds(np.array([ep.last_ns]))[0])
            if end < horizon and ep.edge.gsv is not None:
                self.gsv.remove_edge(ep.edge)
            else:
                keep.append(ep)
        frame.past = keep


def _as_list(messages: Any) -> list[Any]:
    transforms = None
    if isinstance(messages, Mapping):
        transforms = messages.get("transforms")
        if transforms is None:
            return [messages]
    elif hasattr(messages, "transforms"):
        transforms = messages.transforms
    elif hasattr(messages, "child_frame_id"):
        return [messages]
    if transforms is not None:
        messages = transforms
    if isinstance(messages, str | bytes) or not isinstance(messages, Iterable):
        raise ArgumentTypeError(
            "TransformIngest.add: expected a TFMessage, a list of TransformStamped or one "
            f"TransformStamped (objects or dicts); got {type(messages).__name__}"
        )
    out: list[Any] = []
    for m in messages:
        out.extend(_as_list(m) if hasattr(m, "transforms") else [m])
    return out
