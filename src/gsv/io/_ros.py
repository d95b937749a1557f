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
  latest message for a static child replaces the previous one whatever its stamp and topic; a
  dynamic child takes every message (``/tf_static`` ones too) as a sample at its stamp.

Unlike tf2 (whose cache keeps ``cache_time``, 10 s by default) the whole history is kept.
Stamps become float seconds ``(stamp_ns - epoch_ns) / 1e9``, correctly rounded within 2**53 ns
(104 days) of the epoch, so a query at ``15.0`` or ``0.29`` finds the sample stamped there: with
today's Unix stamps (~1.7e9 s, where float64 resolves ~0.24 us) pass an ``epoch_ns`` near the
data to keep nanoseconds.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, GSVError, InvalidArgumentError, InvalidTimeError
from ..graph import Edge
from ..relations import Transform
from ..timelines import StateVariable

__all__ = ["TransformIngest", "transform_fields"]

#: tf2's QUATERNION_NORMALIZATION_TOLERANCE on |q|^2 - 1.
QUATERNION_TOLERANCE = 10e-3

Invalid = Literal["raise", "skip"]


def _get(obj: Any, name: str) -> Any:
    if isinstance(obj, Mapping):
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
        return _whole(whole, f"stamp.{s}") * 1_000_000_000 + _whole(part, f"stamp.{n}")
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
        vals = tuple(float(_get(p, k)) for k in "xyz") + tuple(
            float(_get(r, k)) for k in "xyzw")
    except GSVError:
        raise  # a bad stamp says what is wrong with it
    except (KeyError, AttributeError, TypeError, ValueError) as exc:
        raise ArgumentTypeError(
            "expected a geometry_msgs/TransformStamped (or the same as a dict): header.stamp "
            "(sec, nanosec or secs, nsecs), header.frame_id, child_frame_id, "
            f"transform.translation.x/y/z, transform.rotation.x/y/z/w; missing or bad: {exc}"
        ) from None
    return ns, parent, child, vals


def invalid_reason(parent: str, child: str, vals: FloatArray) -> str | None:
    """Why tf2 would drop this transform (None if it takes it)."""
    if not child:
        return "child_frame_id is empty (tf2: TF_NO_CHILD_FRAME_ID)"
    if not parent:
        return "header.frame_id is empty (tf2: TF_NO_FRAME_ID)"
    if parent == child:
        return f"frame_id and child_frame_id are both {child!r} (tf2: TF_SELF_TRANSFORM)"
    if not np.all(np.isfinite(vals)):
        return f"a NaN or infinite number in the transform {vals.tolist()} (tf2: TF_NAN_INPUT)"
    n2 = float(vals[3:] @ vals[3:])
    if not abs(n2 - 1.0) < QUATERNION_TOLERANCE:
        return (f"quaternion (x, y, z, w) = {vals[3:].tolist()} is not unit (squared norm "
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
    """What the ingest knows of one child frame: static or not, its parent and edge."""

    static: bool
    parent: str
    edge: Edge
    sv: StateVariable[Transform] | None = None
    last_ns: int = -(2**63)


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
    """

    def __init__(self, gsv: BasisGSV[Transform] | None = None, *, name: str = "tf",
                 epoch_ns: int = 0, invalid: Invalid = "raise",
                 window: float | None = None) -> None:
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

    def seconds(self, ns: Any) -> FloatArray:
        """Float seconds of integer nanosecond stamps: ``(ns - epoch_ns) / 1e9`` (see
        ``gsv.io._ros.stamp_seconds``: correctly rounded)."""
        return stamp_seconds(ns, self.epoch_ns)

    def add(self, messages: Any, *, static: bool = False) -> int:
        """Record a TFMessage (``.transforms``), a list of TransformStamped, or one; returns how
        many transforms were recorded (duplicates of a stamp already held are not)."""
        msgs = _as_list(messages)
        if len(msgs) == 1 and not static:
            one = self._one(transform_fields(msgs[0]))
            if one is not None:
                return one
        rows = [transform_fields(m) for m in msgs]
        by_child: dict[str, list[int]] = {}
        for i, (_, parent, child, vals) in enumerate(rows):
            reason = invalid_reason(parent, child, np.array(vals))
            if reason is not None:
                if self.invalid == "skip":
                    self.skipped += 1
                    continue
                raise InvalidArgumentError(f"transform {i} ({parent!r} -> {child!r}): {reason}")
            known = self._frames.get(child)
            if known is not None and known.edge.gsv is None:
                # its edge was removed from the graph (to re-parent it, or to drop it): the
                # frame is new again
                del self._frames[child]
                known = None
            if known is not None and known.parent != parent:
                raise InvalidArgumentError(
                    f"transform {i}: frame {child!r} has parent {known.parent!r}; this message "
                    f"gives {parent!r}. tf2 re-parents; gsv keeps one parent per frame: remove "
                    "the edge first (gsv.remove_edge) to re-parent"
                )
            group = by_child.setdefault(child, [])
            if group and rows[group[0]][1] != parent:
                raise InvalidArgumentError(
                    f"transform {i}: frame {child!r} gets two parents in one batch "
                    f"({rows[group[0]][1]!r} and {parent!r}); gsv keeps one parent per frame"
                )
            group.append(i)
        count = 0
        for child, idx in by_child.items():
            parent = rows[idx[0]][1]
            ns = np.array([rows[i][0] for i in idx], dtype=np.int64)
            block = np.array([rows[i][3] for i in idx], dtype=float)
            count += self._record(parent, child, ns, block, static)
        return count

    def _one(self, row: tuple[int, str, str, tuple[float, ...]]) -> int | None:
        """The streaming lane (one /tf transform of a known dynamic frame, same parent, a newer
        stamp, valid): its quaternion normalized, one pose made by ``from_components``' one-pose
        lane and one ``update`` (60 µs instead of 300); None for anything else (the general
        path decides, with its messages)."""
        ns, parent, child, vals = row
        frame = self._frames.get(child)
        if (frame is None or frame.static or frame.sv is None or frame.parent != parent
                or ns <= frame.last_ns or frame.edge.gsv is None
                or not all(math.isfinite(v) for v in vals)):
            return None
        tx, ty, tz, x, y, z, w = vals
        n2 = x * x + y * y + z * z + w * w
        if not abs(n2 - 1.0) < QUATERNION_TOLERANCE:
            return None
        n = math.sqrt(n2)  # (normalized as tf2 does: from_components' one-pose lane then)
        value = Transform.from_components([tx, ty, tz], [x / n, y / n, z / n, w / n])
        d = ns - self.epoch_ns  # stamp_seconds' arithmetic on one Python int
        if abs(d) > 2**53:
            whole, part = divmod(d, 1_000_000_000)
            t = float(whole) + part / 1e9
        else:
            t = d / 1e9
        frame.sv.update(t, value)
        frame.last_ns = ns
        return 1

    def _record(self, parent: str, child: str, ns: np.ndarray[Any, Any], vals: FloatArray,
                static: bool) -> int:
        frame = self._frames.get(child)
        if frame is not None and frame.static:  # tf2's StaticCache: the latest replaces it
            m = matrices(vals[-1:])[0]
            current = frame.edge.source
            if isinstance(current, Transform) and np.array_equal(current.params, m):
                return 1  # a latched /tf_static received again: nothing changes
            # the new edge first, then the old one out: a query in between finds one or the
            # other (never no path, as between a removal and an addition)
            edge = self.gsv.add_edge(parent, child, Transform.from_matrix(m))
            self.gsv.remove_edge(frame.edge)
            frame.edge = edge
            return 1
        if frame is None and static:
            value = Transform.from_matrix(matrices(vals[-1:])[0])
            edge = self.gsv.add_edge(parent, child, value)
            self._frames[child] = _Frame(True, parent, edge)
            return 1
        keep = first_per_stamp(ns)
        ns, vals = ns[keep], vals[keep]
        if frame is None:
            sv: StateVariable[Transform] = StateVariable(
                f"tf:{parent}->{child}", Transform, on_duplicate="replace", window=self.window)
            sv.update_many(self.seconds(ns), trusted(matrices(vals)))
            edge = self.gsv.add_edge(parent, child, sv)
            self._frames[child] = _Frame(False, parent, edge, sv, int(ns[-1]))
            return len(ns)
        assert frame.sv is not None
        old = ns <= frame.last_ns
        if np.any(old):  # drop stamps already held (tf2 keeps the first received)
            held = frame.sv.times
            ts_old = self.seconds(ns[old])
            pos = np.clip(np.searchsorted(held, ts_old), 0, len(held) - 1)
            dup = np.zeros(len(ns), dtype=bool)
            dup[old] = held[pos] == ts_old
            ns, vals = ns[~dup], vals[~dup]
        if not len(ns):
            return 0
        values = trusted(matrices(vals))
        newer = ns > frame.last_ns
        if np.all(newer):
            frame.sv.update_many(self.seconds(ns), values)
        else:  # out of order: inserted in time order (O(history) each, as tf2's list insert)
            ts = self.seconds(ns)
            for k in range(len(ns)):
                frame.sv.update(float(ts[k]), values[k])
        frame.last_ns = max(frame.last_ns, int(ns[-1]))
        return len(ns)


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
