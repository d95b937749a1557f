"""URDF robots (``gsv.io.read_urdf``): links become nodes, joints become edges.

Each joint is one edge ``parent link -> child link`` holding ``T_parent_child(q) = origin @
motion(q)``, with the origin's ``rpy`` as URDF defines it (fixed axes: ``R = Rz(y) Ry(p) Rx(r)``)
and the motion of the joint type:

========== ================================ =================================================
type       position ``q``                    motion
========== ================================ =================================================
fixed      (none)                            identity: the edge is a constant
revolute   angle (rad), limited             rotation by ``q`` about the unit axis
continuous angle (rad), unlimited           rotation by ``q`` about the unit axis
prismatic  distance (m), limited            translation by ``q`` along the unit axis
planar     ``(x, y, theta)``                 translation ``x e1 + y e2`` in the plane normal to
                                             the axis, then rotation by ``theta`` about it
floating   ``(x, y, z, qx, qy, qz, qw)``     the pose itself (or a :class:`gsv.Transform`)
========== ================================ =================================================

For the planar joint, ``e1, e2`` are the images of x and y under the smallest rotation taking z
to the axis (so the default-looking ``axis="0 0 1"`` gives plain ``x, y``). Moving joints are
:class:`~gsv.timelines.StateVariable` edges: :meth:`Robot.set_joint_positions` records their
values, and a query between recorded times interpolates linearly in joint space (a revolute
step larger than a quarter turn is recorded with intermediate samples, so the slerp between
samples never takes the short way round where the joint went the long way).

Mimic joints (``<mimic joint= multiplier= offset=>``) follow their leader: ``q = multiplier *
q_leader + offset``, recorded whenever the leader is; a broken ``<mimic>`` (no such leader)
is refused, or with ``read_urdf(..., invalid="warn")`` dropped with a warning. XML is parsed
with ``defusedxml`` (entity declarations and external references are refused); xacro files
must be expanded first.
"""

from __future__ import annotations

import math
import os
import re
import warnings
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from .._arrays import FloatArray
from ..api import BasisGSV
from ..errors import ArgumentTypeError, InvalidArgumentError
from ..relations import Transform
from ..timelines import StateVariable, as_times
from ._format import FormatError, FormatWarning

__all__ = ["JOINT_TYPES", "Joint", "JointLimit", "Mimic", "Robot", "read_urdf"]

#: What read_urdf does with a broken <mimic>: raise, or drop it with a FormatWarning.
InvalidMimic = Literal["raise", "warn"]

#: The joint types URDF defines, all supported.
JOINT_TYPES = ("fixed", "revolute", "continuous", "prismatic", "planar", "floating")

#: Joint position sizes per type.
_NQ = {"fixed": 0, "revolute": 1, "continuous": 1, "prismatic": 1, "planar": 3, "floating": 7}

#: How far outside its limits a position may be (rounding of a value read back from a file).
LIMIT_TOL = 1e-9

#: The root link's pose in its own frame (read-only: values may share it)
_EYE4 = np.eye(4)
_EYE4.flags.writeable = False

#: Largest joint-space step between two recorded samples of a rotating joint (see the module
#: docstring): a quarter turn, well inside the half turn at which slerp turns the short way.
_MAX_ANGLE_STEP = math.pi / 2


@dataclass(frozen=True)
class JointLimit:
    """A joint's ``<limit>``: position bounds (``-inf``/``inf`` where the file gives none, and
    for continuous joints), velocity (rad/s or m/s) and effort (N m or N) limits (``inf`` where
    absent)."""

    lower: float = -math.inf
    upper: float = math.inf
    velocity: float = math.inf
    effort: float = math.inf


@dataclass(frozen=True)
class Mimic:
    """``q = multiplier * q_leader + offset``."""

    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True, eq=False)
class Joint:
    """One URDF joint: its edge ``parent -> child``, origin ``T_parent_joint``, unit axis (in the
    joint frame), limits and mimic; ``line`` is where the file declares it."""

    name: str
    type: str
    parent: str
    child: str
    origin: Transform
    axis: FloatArray
    limit: JointLimit
    mimic: Mimic | None
    line: int | None = None

    @property
    def nq(self) -> int:
        """Number of position coordinates (0 fixed, 1 revolute/continuous/prismatic, 3 planar,
        7 floating)."""
        return _NQ[self.type]

    @property
    def movable(self) -> bool:
        """True for every type but fixed."""
        return self.type != "fixed"

    def transform(self, q: Any = None) -> Transform:
        """``T_parent_child`` at position(s) ``q``: (N,) or a scalar for one-coordinate joints,
        (..., 3) planar, (..., 7) or a Transform floating; ignored for fixed joints."""
        if self.type == "fixed":
            return self.origin
        m = _motion(self, _positions(self, q, "Joint.transform"))
        return Transform.from_matrix(self.origin.as_matrix() @ m)


@dataclass(eq=False)
class Robot:
    """A URDF robot: :attr:`gsv` (a :class:`gsv.BasisGSV` of :class:`gsv.Transform`, nodes the
    link names, one edge per joint), its joints and limits, and :meth:`set_joint_positions`.

    ``joint_names`` lists the movable joints a user sets, in file order; mimic joints are not
    among them (they follow their leaders; :attr:`mimic_joints` lists them). Joints never set
    have no value: a query through one raises :class:`gsv.TimelineRangeError` naming its state
    variable (``"<robot>/<joint>"``).
    """

    name: str
    gsv: BasisGSV[Transform]
    root: str
    links: tuple[str, ...]
    joints: dict[str, Joint]
    state_variables: dict[str, StateVariable[Transform]] = field(repr=False)
    path: str | None = None
    _last: dict[str, FloatArray | float] = field(default_factory=dict, init=False,
                                                 repr=False)
    _order: list[Joint] | None = field(default=None, init=False, repr=False)
    _origins: dict[str, FloatArray] = field(default_factory=dict, init=False, repr=False)
    _chain: dict[str, Mimic] = field(default_factory=dict, init=False, repr=False)
    _kin: _Kinematics | None = field(default=None, init=False, repr=False)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Movable, non-mimic joints in file order: the ones :meth:`set_joint_positions` takes."""
        return tuple(j.name for j in self.joints.values() if j.movable and j.mimic is None)

    @property
    def mimic_joints(self) -> dict[str, Mimic]:
        """Mimic joint name -> its :class:`Mimic` (leader, multiplier, offset)."""
        return {j.name: j.mimic for j in self.joints.values() if j.mimic is not None}

    @property
    def limits(self) -> dict[str, JointLimit]:
        """Movable joint name -> its :class:`JointLimit` (mimic joints included)."""
        return {j.name: j.limit for j in self.joints.values() if j.movable}

    def set_joint_positions(
        self, t: Any, positions: Mapping[str, Any], *, check_limits: bool = True
    ) -> None:
        """Record joint positions at time ``t`` (a float) or at N times (``t`` (N,), strictly
        increasing and after every time already recorded for these joints; each position then
        (N,), or (N, 3) planar, (N, 7) floating).

        Mimic joints of the joints given are recorded too. With ``check_limits`` (the default),
        a position outside a joint's ``[lower, upper]`` is refused with
        :class:`~gsv.errors.InvalidArgumentError` naming the joint, the value and the limit
        (``check_limits=False`` records it anyway). Everything is checked before anything is
        recorded: a refused call changes nothing.
        """
        if self._record_one(t, positions, check_limits):
            return
        where = f"Robot {self.name!r}.set_joint_positions"
        tt = _times(t, where)
        times = np.atleast_1d(tt)
        n = len(times)
        resolved = self._resolve(positions, None if tt.ndim == 0 else n, check_limits, where)
        if n == 0:
            return  # a batch of no times: nothing to record
        for name in resolved:
            sv = self.state_variables[name]
            if len(sv) and not times[0] > sv.latest_time():
                raise InvalidArgumentError(
                    f"{where}: times must come after the latest time already recorded for "
                    f"joint {name!r} (t={float(sv.latest_time())!r}); got t={float(times[0])!r}"
                )
        if n > 1 and np.any(np.diff(times) <= 0):
            raise InvalidArgumentError(f"{where}: times must increase strictly")
        writes = []
        for name, qq in resolved.items():
            joint = self.joints[name]
            sv = self.state_variables[name]
            st, sq = times, qq
            if joint.type in ("revolute", "continuous", "planar") and n:
                st, sq = _subdivide(sv, times, qq, self._last.get(name))
            m = _edge_matrices(joint, self._origin_matrix(joint), sq)
            writes.append((sv, st, _trusted(m)))
        for sv, st, value in writes:  # validated above: these cannot fail
            sv.update_many(st, value)
        self._last.update({k: v[-1] for k, v in resolved.items()})

    def _record_one(self, t: Any, positions: Any, check_limits: bool) -> bool:
        """The streaming path of :meth:`set_joint_positions` (one joint-state message): one
        float time and a dict of float positions of one-coordinate joints, checked with scalar
        comparisons, each joint's edge appended by one ``StateVariable.update``. Returns False,
        having changed nothing, for anything else (other types, a check that fails, a step
        that needs subdivision): the general path then records it or says what is wrong."""
        kin = self._kin
        if kin is None or type(positions) is not dict:
            return False
        if type(t) is not float:
            if type(t) is not np.float64:
                return False
            t = float(t)
        if not math.isfinite(t):
            return False
        one = kin.one_sample(positions, check_limits)
        if one is None:
            return False
        vals, rows = one
        svs, cache, names, last = kin.svs, kin.latest, kin.names, self._last
        for r in rows:  # every check before the first write: a refused call changes nothing
            sv = svs[r]
            assert sv is not None
            if sv.writer is not None:
                return False
            seen = cache[r]
            if seen is not None and seen[0] == sv.version:
                latest: float | None = seen[1]
            else:
                latest = sv.latest_time() if len(sv) else None
            if latest is None:
                continue
            if not t > latest:
                return False
            if kin.rotating[r]:
                prev = last.get(names[r])
                if prev is not None and math.ceil(abs(vals[r] - float(prev))
                                                  / _MAX_ANGLE_STEP) > 1:
                    return False  # a long step: _subdivide's intermediate samples
        edges = kin.matrices(vals)
        new = Transform.core.new
        for r in rows:
            sv = svs[r]
            assert sv is not None
            sv.update(t, new(edges[r], None))
            cache[r] = (sv.version, t)
            last[names[r]] = vals[r]
        return True

    def _resolve(self, positions: Any, n: int | None, check_limits: bool,
                 where: str) -> dict[str, FloatArray]:
        """Validated positions per joint, (N,) or (N, nq) (N = 1 for one time: ``n`` None),
        mimic joints added."""
        if not isinstance(positions, Mapping):
            raise ArgumentTypeError(
                f"{where}: positions must be a mapping joint name -> position(s); got "
                f"{type(positions).__name__}"
            )
        resolved: dict[str, FloatArray] = {}
        for name, q in positions.items():
            joint = self._settable(name, where)
            qq = _positions(joint, q, f"{where}: joint {name!r}")
            if n is None:
                if qq.shape[0] != 1 or qq.ndim != (1 if joint.nq == 1 else 2):
                    raise InvalidArgumentError(
                        f"{where}: joint {name!r}: one time takes one position; got "
                        f"{qq.shape[0]}"
                    )
            elif qq.shape[0] != n:
                raise InvalidArgumentError(
                    f"{where}: joint {name!r} has {qq.shape[0]} positions for {n} times; give "
                    f"one position per time (shape ({n},)"
                    + (")" if joint.nq == 1 else f", {joint.nq}))")
                )
            if check_limits:
                _check_limits(joint, qq, where)
            resolved[name] = qq
        for jname, mimic in self._chain.items():
            leader = mimic.joint
            if leader in resolved:
                # (a mimic joint's own <limit> is not checked: real files contradict their
                # leader's range, e.g. PR2's r_gripper_r_parallel_root_joint, multiplier -1 with
                # limits [0, 0.548]; pinocchio and MoveIt follow the leader too)
                resolved[jname] = mimic.multiplier * resolved[leader] + mimic.offset
        return resolved

    def forward_kinematics(
        self, positions: Mapping[str, Any], base: str | None = None, *,
        check_limits: bool = True,
    ) -> dict[str, Transform]:
        """Every link's pose ``T_base_link`` at the given joint positions, without recording
        anything: each position a scalar (batch shape ``()``) or (N,) (batch ``(N,)``; (N, 3)
        planar, (N, 7) floating), every movable non-mimic joint given. ``base``: the root link
        by default. Vectorized over the N configurations."""
        kin = self._kin
        if (kin is not None and kin.one_dof_only and type(positions) is dict
                and (base is None or base in kin.link_index)):
            one = kin.one_sample(positions, check_limits)
            if one is not None and len(one[1]) == kin.n_rows:  # every joint given
                return kin.poses(one[0], base)
        where = f"Robot {self.name!r}.forward_kinematics"
        sizes = {np.shape(q)[0] if np.ndim(q) > (0 if self.joints[k].nq == 1 else 1) else None
                 for k, q in positions.items() if k in self.joints}
        n = next(iter(sizes)) if len(sizes) == 1 else None
        if len(sizes) > 1:
            raise InvalidArgumentError(f"{where}: every joint needs the same number of "
                                       f"positions; got {sorted(map(str, sizes))}")
        resolved = self._resolve(positions, n, check_limits, where)
        missing = [j for j in self.joint_names if j not in resolved]
        if missing:
            raise InvalidArgumentError(f"{where}: no position for joint(s) {', '.join(missing)}")
        shape = () if n is None else (n,)

        def value(j: Joint) -> Transform:
            if not j.movable:
                return j.origin
            m = _edge_matrices(j, self._origins[j.name], resolved[j.name])
            return _trusted(m if n is not None else m[0])

        return self._walk(value, shape, base, where)

    def _walk(self, value: Any, shape: tuple[int, ...], base: str | None,
              where: str) -> dict[str, Transform]:
        root_poses: dict[str, Transform] = {self.root: Transform.identity(shape)}
        for j in self._tree_order():
            root_poses[j.child] = root_poses[j.parent] @ value(j)
        if base is None or base == self.root:
            return root_poses
        if base not in root_poses:
            raise InvalidArgumentError(
                f"{where}: base {base!r} is not a link of this robot; links: "
                f"{', '.join(self.links)}"
            )
        inv = root_poses[base].inv()
        return {ln: inv @ T for ln, T in root_poses.items()}

    def link_poses(self, t: Any, base: str | None = None) -> dict[str, Transform]:
        """Every link's pose ``T_base_link`` at ``t`` (a float or (N,) times: batch shape
        ``t.shape``), ``base`` the root link by default: forward kinematics of the whole tree in
        one pass (each joint edge sampled once, composed from the root down), the same values
        as ``gsv.relationship(base, link, t=t)`` for each link."""
        where = f"Robot {self.name!r}.link_poses"
        tt = _times(t, where)

        def value(j: Joint) -> Transform:
            src = self.state_variables.get(j.name)
            return j.origin if src is None else src.at(tt)

        return self._walk(value, tt.shape, base, where)

    def _tree_order(self) -> list[Joint]:
        """Joints ordered so that each parent link's pose is known before its children's."""
        order = self._order
        if order is None:
            children: dict[str, list[Joint]] = {}
            for j in self.joints.values():
                children.setdefault(j.parent, []).append(j)
            order = []
            stack = [self.root]
            while stack:
                link = stack.pop()
                for j in children.get(link, ()):
                    order.append(j)
                    stack.append(j.child)
            self._order = order
        return order

    def joint_positions(self) -> dict[str, Any]:
        """The latest position recorded for each joint (mimic joints included)."""
        return {k: (float(v) if np.ndim(v) == 0 else np.array(v))
                for k, v in self._last.items()}

    # ------------------------------------------------------------------ internal
    def __post_init__(self) -> None:
        self._origins = {j.name: j.origin.as_matrix() for j in self.joints.values()}
        self._chain = self._mimic_chain()
        self._kin = _Kinematics(self)

    def _origin_matrix(self, joint: Joint) -> FloatArray:
        return self._origins[joint.name]

    def _settable(self, name: Any, where: str) -> Joint:
        if not isinstance(name, str):
            raise ArgumentTypeError(f"{where}: joint names are strings; got {name!r}")
        joint = self.joints.get(name)
        if joint is None:
            raise InvalidArgumentError(
                f"{where}: no joint {name!r} in robot {self.name!r}; its movable joints: "
                f"{', '.join(self.joint_names)}"
            )
        if not joint.movable:
            raise InvalidArgumentError(
                f"{where}: joint {name!r} is fixed; it has no position"
            )
        if joint.mimic is not None:
            raise InvalidArgumentError(
                f"{where}: joint {name!r} mimics {joint.mimic.joint!r}; set {joint.mimic.joint!r}"
                " and it follows"
            )
        return joint

    def _mimic_chain(self) -> dict[str, Mimic]:
        """Each mimic joint as a function of a settable (non-mimic) joint, chains resolved, in
        an order where a leader comes before its followers."""
        out: dict[str, Mimic] = {}
        for name, m in self.mimic_joints.items():
            mult, off, leader = m.multiplier, m.offset, m.joint
            while self.joints[leader].mimic is not None:  # acyclic: read_urdf checked
                lm = self.joints[leader].mimic
                assert lm is not None
                mult, off, leader = mult * lm.multiplier, mult * lm.offset + off, lm.joint
            out[name] = Mimic(leader, mult, off)
        return out


class _Kinematics:
    """What one configuration at a time needs, built once per robot: a row per joint in tree
    order (parents first), holding its edge's parts ``L, S, C`` and origin (:func:`_edge_parts`;
    fixed joints: the origin alone), the settable one-coordinate joints with their bounds,
    the mimic chains resolved, and the tree as (parent link, child link) indices."""

    __slots__ = ("const", "cos", "first", "latest", "link_index", "links", "mimics", "n_rows",
                 "names", "one_dof_only", "prismatic", "q0", "rotating", "settable", "svs",
                 "walk")

    def __init__(self, robot: Robot) -> None:
        order = robot._tree_order()
        n = len(order)
        self.names = [j.name for j in order]
        lin, sin = np.zeros((n, 16)), np.zeros((n, 16))
        self.cos, self.const = np.zeros((n, 16)), np.zeros((n, 16))
        self.svs: list[StateVariable[Transform] | None] = [None] * n
        self.rotating = [False] * n
        #: settable joint -> (row, lower - LIMIT_TOL, upper + LIMIT_TOL)
        self.settable: dict[str, tuple[int, float, float]] = {}
        #: per row: (version, latest time) of its state variable after this robot's last write
        self.latest: list[tuple[int, float] | None] = [None] * n
        rows: dict[str, int] = {}
        for r, j in enumerate(order):
            origin = robot._origins[j.name]
            self.const[r] = origin.ravel()
            if j.nq != 1:
                continue
            rows[j.name] = r
            lin[r], sin[r], self.cos[r] = _edge_parts(j, origin)
            self.svs[r] = robot.state_variables[j.name]
            self.rotating[r] = j.type != "prismatic"
            if j.mimic is None:
                lim = j.limit
                self.settable[j.name] = (r, lim.lower - LIMIT_TOL, lim.upper + LIMIT_TOL)
        self.prismatic = np.array([j.type == "prismatic" for j in order], dtype=bool)
        self.first = np.where(self.prismatic[:, None], lin, sin)
        self.one_dof_only = all(j.nq <= 1 for j in order)
        self.n_rows = len(rows)  # one-coordinate joints, mimic joints included
        #: (row, leader's row, multiplier, offset), the leader a settable joint
        self.mimics = [(rows[name], rows[m.joint], m.multiplier, m.offset)
                       for name, m in robot._chain.items() if name in rows]
        self.q0 = [0.0] * n
        self.links = [robot.root] + [j.child for j in order]
        self.link_index = {ln: i for i, ln in enumerate(self.links)}
        #: (child link, parent link) per joint not from the root, parents first (a link's
        #: index is its joint's row + 1)
        self.walk = [(self.link_index[j.child], self.link_index[j.parent]) for j in order
                     if j.parent != robot.root]

    def one_sample(self, positions: dict[Any, Any],
                   check_limits: bool) -> tuple[list[float], list[int]] | None:
        """Positions per row (zero where not given) and the rows given (mimic joints added),
        if every key is a settable one-coordinate joint and every value a finite float (or
        int) inside its limits; None otherwise (the general path says what is wrong)."""
        vals = self.q0.copy()
        rows = []
        settable = self.settable
        for name, v in positions.items():
            entry = settable.get(name)
            if entry is None:
                return None
            tv = type(v)
            if tv is not float:
                if tv is not np.float64 and (tv is not int or not -2**53 <= v <= 2**53):
                    return None
                v = float(v)
            if not math.isfinite(v):
                return None
            r, lo, hi = entry
            if check_limits and not lo <= v <= hi:
                return None
            vals[r] = v
            rows.append(r)
        if self.mimics and rows:
            given = set(rows)
            for r, lead, mult, off in self.mimics:
                if lead in given:
                    vals[r] = mult * vals[lead] + off
                    rows.append(r)
        return vals, rows

    def matrices(self, vals: list[float]) -> FloatArray:
        """(rows, 4, 4): every joint's edge at positions ``vals``, with the arithmetic of
        :func:`_edge_matrices` (a row's linear part is ``L q`` for a prismatic joint, ``S sin q``
        otherwise: one of the two parts is zero)."""
        q = np.array(vals)
        m = self.first * np.where(self.prismatic, q, np.sin(q))[:, None]
        m += self.cos * (1.0 - np.cos(q))[:, None]
        m += self.const
        return m.reshape(-1, 4, 4)

    def poses(self, vals: list[float], base: str | None) -> dict[str, Transform]:
        """Every link's pose ``T_base_link`` (the root link by default): the tree walked from
        the root down, one 4x4 product per joint."""
        poses: list[FloatArray] = [_EYE4, *self.matrices(vals)]  # the root's children: edges
        for child, parent in self.walk:
            poses[child] = poses[parent].dot(poses[child])
        if base is not None and base != self.links[0]:
            inv = Transform.core.new(poses[self.link_index[base]], None).inv().as_matrix()
            poses = [inv.dot(p) for p in poses]
        new = Transform.core.new
        return {ln: new(p, None) for ln, p in zip(self.links, poses, strict=True)}


# ---------------------------------------------------------------------- joint motion


def _trusted(m: FloatArray) -> Transform:
    """A Transform of (N, 4, 4) matrices built here from validated rotations (a URDF origin
    checked by ``Transform.from_matrix`` times exact joint motions): the unchecked internal
    constructor, as gsv's own layers use it (checking 1000 rotations costs more than making
    them)."""
    return Transform.core.new(m, None)  # takes the array and makes it read-only


def _times(t: Any, where: str) -> FloatArray:
    if t is None:
        raise ArgumentTypeError(f"{where}: t must be a float time or an array of times; got {t!r}")
    tt = as_times(t, where)  # the checks of every gsv time (no strings, bools, NaN, datetimes)
    if tt.ndim > 1:
        raise InvalidArgumentError(f"{where}: t must be a scalar or (N,); got shape {tt.shape}")
    return tt


def _positions(joint: Joint, q: Any, where: str) -> FloatArray:
    """Positions as (N,) (one coordinate) or (N, nq); a scalar or one (nq,) row is N = 1."""
    if joint.type == "floating" and isinstance(q, Transform):
        quat = q.as_quat().reshape(-1, 4)
        return np.concatenate([q.translation.reshape(-1, 3), quat], axis=1)
    if isinstance(q, bool):
        raise ArgumentTypeError(f"{where}: a position must be a number; got {q!r}")
    try:
        raw = np.asarray(q)
    except (TypeError, ValueError):
        raw = None
    if raw is None or raw.dtype.kind not in "iuf":  # strings ("0.3") and bools are refused
        raise ArgumentTypeError(
            f"{where}: a position must be a number or an array of numbers; got "
            f"{type(q).__name__} {q!r}"
        )
    qq = raw.astype(float)
    nq = joint.nq
    if nq == 1:
        if qq.ndim > 1:
            raise InvalidArgumentError(
                f"{where}: a {joint.type} joint takes a scalar or (N,) positions; got shape "
                f"{qq.shape}"
            )
        qq = np.atleast_1d(qq)
    else:
        if qq.ndim not in (1, 2) or qq.shape[-1] != nq:
            what = "(x, y, theta)" if nq == 3 else "(x, y, z, qx, qy, qz, qw) or a gsv.Transform"
            raise InvalidArgumentError(
                f"{where}: a {joint.type} joint takes {what}: shape ({nq},) or (N, {nq}); got "
                f"shape {qq.shape}"
            )
        qq = qq.reshape(-1, nq)
    if not np.all(np.isfinite(qq)):
        raise InvalidArgumentError(f"{where}: positions must be finite; got {q!r}")
    if joint.type == "floating":
        norm = np.linalg.norm(qq[:, 3:], axis=1)
        if np.any(np.abs(norm - 1.0) > 1e-6):
            raise InvalidArgumentError(
                f"{where}: a floating joint's quaternion (qx, qy, qz, qw) must be unit; got "
                f"norm {float(norm[np.argmax(np.abs(norm - 1.0))])!r}"
            )
    return qq


def _check_limits(joint: Joint, qq: FloatArray, where: str) -> None:
    lim = joint.limit
    if joint.nq != 1 or (lim.lower == -math.inf and lim.upper == math.inf):
        return
    bad = (qq < lim.lower - LIMIT_TOL) | (qq > lim.upper + LIMIT_TOL)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InvalidArgumentError(
            f"{where}: joint {joint.name!r} position {float(qq[i])!r} (index {i}) is outside "
            f"its limits [{lim.lower!r}, {lim.upper!r}]; pass check_limits=False to use it "
            "anyway"
        )


def _rotation_about(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """(N, 3, 3) rotations by ``angle`` (N,) about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    out: FloatArray = np.eye(3) + s * k + (1.0 - c) * (k @ k)
    return out


def _edge_parts(joint: Joint, origin: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(L, S, C)``, each (16,): a one-coordinate joint's edge ``origin @ motion(q)`` is
    ``L q + S sin q + C (1 - cos q) + origin`` (flattened 4x4): ``C_o R(q) = C_o + sin q (C_o K)
    + (1 - cos q) (C_o K^2)`` (Rodrigues) for rotating joints, ``t = t_o + q C_o a`` for
    prismatic ones (the other two parts zero)."""
    lin, sin_part, cos_part = np.zeros((4, 4)), np.zeros((4, 4)), np.zeros((4, 4))
    a = joint.axis
    if joint.type == "prismatic":
        lin[:3, 3] = origin[:3, :3] @ a
    else:
        k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        sin_part[:3, :3] = origin[:3, :3] @ k
        cos_part[:3, :3] = sin_part[:3, :3] @ k
    return lin.ravel(), sin_part.ravel(), cos_part.ravel()


def _edge_matrices(joint: Joint, origin: FloatArray, qq: FloatArray) -> FloatArray:
    """(N, 4, 4) ``origin @ motion(q)``, for one-coordinate joints without forming the motion
    (three contiguous (N, 16) operations, see :func:`_edge_parts`)."""
    if joint.nq != 1:
        return origin @ _motion(joint, qq)
    n = qq.shape[0]
    lin, sin_part, cos_part = _edge_parts(joint, origin)
    if joint.type == "prismatic":
        m = qq[:, None] * lin
    else:
        m = np.sin(qq)[:, None] * sin_part
        m += (1.0 - np.cos(qq))[:, None] * cos_part
    m += origin.ravel()
    return m.reshape(n, 4, 4)


def _plane_basis(axis: FloatArray) -> FloatArray:
    """(3, 3) columns e1, e2, axis: the smallest rotation taking z to ``axis``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, axis)
    s, c = float(np.linalg.norm(v)), float(axis @ z)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    out: FloatArray = Rotation.from_rotvec(v / s * math.atan2(s, c)).as_matrix()
    return out


def _motion(joint: Joint, qq: FloatArray) -> FloatArray:
    """(N, 4, 4) joint motions at positions ``qq`` ((N,) or (N, nq))."""
    n = qq.shape[0]
    m = np.zeros((n, 4, 4))
    m[:, 3, 3] = 1.0
    a = joint.axis
    if joint.type in ("revolute", "continuous"):
        m[:, :3, :3] = _rotation_about(a, qq)
    elif joint.type == "prismatic":
        m[:, :3, :3] = np.eye(3)
        m[:, :3, 3] = qq[:, None] * a
    elif joint.type == "planar":
        b = _plane_basis(a)
        m[:, :3, :3] = _rotation_about(a, qq[:, 2])
        m[:, :3, 3] = qq[:, :1] * b[:, 0] + qq[:, 1:2] * b[:, 1]
    elif joint.type == "floating":
        m[:, :3, :3] = Rotation.from_quat(qq[:, 3:]).as_matrix()
        m[:, :3, 3] = qq[:, :3]
    else:
        m[:, :3, :3] = np.eye(3)
    return m


def _subdivide(
    sv: StateVariable[Transform], times: FloatArray, qq: FloatArray,
    prev: FloatArray | float | None,
) -> tuple[FloatArray, FloatArray]:
    """Insert samples where an angle steps more than a quarter turn between recorded times
    (``prev``: the latest position already recorded), so the edge's slerp equals linear
    interpolation in joint space."""
    if not len(sv):
        prev = None
    full_t = times if prev is None else np.concatenate([[sv.latest_time()], times])
    full_q = qq if prev is None else np.concatenate([np.reshape(prev, (1, *qq.shape[1:])), qq])
    full_a = full_q if full_q.ndim == 1 else full_q[:, 2]
    if len(full_t) < 2:
        return times, qq
    k = np.maximum(1, np.ceil(np.abs(np.diff(full_a)) / _MAX_ANGLE_STEP).astype(int))
    if np.all(k == 1):
        return times, qq
    seg = np.repeat(np.arange(len(k)), k)  # which interval each new sample ends
    j = np.arange(len(seg)) - np.repeat(np.cumsum(k) - k, k) + 1  # 1..k within its interval
    s = j / k[seg]
    t_new = full_t[seg] + s * (full_t[seg + 1] - full_t[seg])
    t_new[np.cumsum(k) - 1] = full_t[1:]  # the recorded times exactly
    if full_q.ndim == 1:
        q_new = full_q[seg] + s * (full_q[seg + 1] - full_q[seg])
        q_new[np.cumsum(k) - 1] = full_q[1:]
    else:
        q_new = full_q[seg] + s[:, None] * (full_q[seg + 1] - full_q[seg])
        q_new[np.cumsum(k) - 1] = full_q[1:]
    if prev is None:
        t_new = np.concatenate([full_t[:1], t_new])
        q_new = np.concatenate([full_q[:1], q_new])
    return t_new, q_new


# ---------------------------------------------------------------------- parsing


class _LineBuilder(ET.TreeBuilder):
    """A tree builder that remembers the line where each element starts."""

    def __init__(self) -> None:
        super().__init__()
        self.lines: dict[ET.Element, int] = {}
        self.parser: Any = None

    def start(self, tag: Any, attrs: Any) -> ET.Element:
        elem = super().start(tag, attrs)
        if self.parser is not None:
            self.lines[elem] = int(self.parser.parser.CurrentLineNumber)
        return elem


_XACRO = re.compile(r"xacro[:}]|\$\{|\$\(")


def _parse_xml(text: str, path: str | None) -> tuple[ET.Element, dict[ET.Element, int]]:
    try:
        import defusedxml  # type: ignore[import-untyped]
        from defusedxml.ElementTree import DefusedXMLParser  # type: ignore[import-untyped]
    except ModuleNotFoundError:  # pragma: no cover - depends on the environment
        raise ModuleNotFoundError("reading URDF needs defusedxml: pip install "
                                  "'graph-state-variables[io]'") from None

    target = _LineBuilder()
    parser = DefusedXMLParser(target=target, forbid_dtd=False, forbid_entities=True,
                              forbid_external=True)
    target.parser = parser
    try:
        parser.feed(text)
        root: ET.Element = parser.close()
    except defusedxml.EntitiesForbidden as exc:
        line = getattr(parser.parser, "CurrentLineNumber", None)
        if exc.sysid or exc.pubid:
            raise FormatError(
                f"external entity {exc.name!r} ({exc.sysid or exc.pubid!r}) refused: a URDF "
                "must be self-contained (no external entities)", path=path, line=line) from None
        raise FormatError(
            f"entity declaration {exc.name!r} refused: URDF needs no entities, and expanding "
            "untrusted ones is how XML bombs work", path=path, line=line) from None
    except defusedxml.ExternalReferenceForbidden as exc:
        line = getattr(parser.parser, "CurrentLineNumber", None)
        raise FormatError(
            f"external reference {exc.sysid!r} refused: a URDF must be self-contained",
            path=path, line=line) from None
    except defusedxml.DefusedXmlException as exc:
        line = getattr(parser.parser, "CurrentLineNumber", None)
        raise FormatError(f"refused unsafe XML: {exc}", path=path, line=line) from None
    except SyntaxError as exc:  # ParseError (of the pure-Python ElementTree defusedxml uses)
        pos = getattr(exc, "position", None)
        line = pos[0] if pos else getattr(exc, "lineno", None)
        if _XACRO.search(text):
            raise FormatError(
                "this is a xacro file (xacro: elements or ${...} substitutions), which gsv does "
                "not expand: run `xacro robot.urdf.xacro > robot.urdf` first", path=path,
                line=line) from None
        raise FormatError(f"not well-formed XML ({exc.msg if hasattr(exc, 'msg') else exc}); "
                          "expected a URDF <robot> document", path=path, line=line) from None
    return root, target.lines


def _floats(text: str | None, n: int, default: tuple[float, ...], what: str,
            fail: Any) -> FloatArray:
    if text is None:
        return np.array(default, dtype=float)
    parts = text.split()
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(parts) != n or len(vals) != n or not all(math.isfinite(v) for v in vals):
        raise fail(f"{what} must be {n} finite numbers separated by spaces; got {text!r}")
    return np.array(vals)


def _float(text: str | None, default: float, what: str, fail: Any) -> float:
    if text is None:
        return default
    try:
        v = float(text)
    except ValueError:
        v = math.nan
    if math.isnan(v):
        raise fail(f"{what} must be a number; got {text!r}")
    return v


def read_urdf(source: Any, *, name: str | None = None, invalid: InvalidMimic = "raise") -> Robot:
    """Read a URDF robot from a file path (str or ``os.PathLike``) or from the XML text itself
    (a string starting with ``<``).

    Returns a :class:`Robot` whose :attr:`~Robot.gsv` has the link names as nodes and one edge
    ``parent -> child`` per joint: a constant for fixed joints, a
    :class:`~gsv.timelines.StateVariable` (named ``"<robot>/<joint>"``) for moving ones.
    ``name`` names the GSV (default: the robot's name). A missing file raises
    ``FileNotFoundError``; a bad one :class:`~gsv.io.FormatError` with its line.

    ``invalid`` says what a broken ``<mimic>`` does (one whose leader is no joint of the
    robot, is not a one-coordinate joint, or closes a cycle of mimic joints): ``"raise"``
    (default) raises :class:`~gsv.io.FormatError` with its line; ``"warn"`` drops that
    ``<mimic>`` with a :class:`~gsv.io.FormatWarning` naming the joint, and the joint then
    moves on its own (it is among :attr:`Robot.joint_names`), as pinocchio loads such files.
    Everything else in the file is checked as before.

    >>> robot = read_urdf('''<robot name="r"><link name="a"/><link name="b"/>
    ... <joint name="j" type="revolute"><parent link="a"/><child link="b"/>
    ... <axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
    ... </robot>''')
    >>> robot.joint_names
    ('j',)
    >>> robot.set_joint_positions(0.0, {"j": 0.5})
    >>> round(float(robot.gsv.relationship("a", "b", t=0.0).rotation.magnitude()), 12)
    0.5
    """
    path: str | None
    if isinstance(source, str) and source.lstrip().startswith("<"):
        text, path = source, None
    elif isinstance(source, str | os.PathLike):
        path = os.fspath(source)
        raw = Path(path).read_bytes()
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            line = raw[: exc.start].count(b"\n") + 1
            raise FormatError("not UTF-8 text; expected a URDF XML document", path=path,
                              line=line) from None
    else:
        raise ArgumentTypeError(
            f"read_urdf: source must be a file path or URDF XML text; got {type(source).__name__}"
        )
    if name is not None and (not isinstance(name, str) or not name):
        raise ArgumentTypeError(f"read_urdf: name must be a non-empty string; got {name!r}")
    if not isinstance(invalid, str) or invalid not in ("raise", "warn"):
        raise InvalidArgumentError(f"read_urdf: invalid must be 'raise' or 'warn'; got "
                                   f"{invalid!r}")
    root, lines = _parse_xml(text, path)
    return _build(root, lines, path, name, invalid)


def _build(root: ET.Element, lines: dict[ET.Element, int], path: str | None,
           gsv_name: str | None, invalid: InvalidMimic = "raise") -> Robot:
    def err(msg: str, elem: ET.Element | None) -> FormatError:
        return FormatError(msg, path=path, line=None if elem is None else lines.get(elem))

    for elem in root.iter():
        tag = elem.tag if isinstance(elem.tag, str) else ""
        if "xacro" in tag or any("xacro" in k for k in elem.attrib):
            raise err("xacro elements found: gsv does not expand xacro; run `xacro "
                      "robot.urdf.xacro > robot.urdf` first", elem)
    if root.tag != "robot":
        raise err(f"expected a URDF document with a <robot> root element; got <{root.tag}>",
                  root)
    robot_name = root.get("name") or "robot"
    links: list[str] = []
    for le in root.findall("link"):
        ln = le.get("name")
        if not ln:
            raise err("<link> without a name attribute; every link needs a name", le)
        if ln in links:
            raise err(f"link {ln!r} declared twice; link names must be unique", le)
        links.append(ln)
    if not links:
        raise err("the robot has no <link>; expected at least one", root)
    link_set = set(links)
    joints: dict[str, Joint] = {}
    parent_of: dict[str, str] = {}
    for je in root.findall("joint"):
        joint = _joint(je, err, link_set)
        if joint.name in joints:
            raise err(f"joint {joint.name!r} declared twice; joint names must be unique", je)
        if joint.child in parent_of:
            other = next(j for j in joints.values() if j.child == joint.child)
            raise err(f"link {joint.child!r} has two parents: joint {other.name!r} (line "
                      f"{other.line}) and joint {joint.name!r}; a URDF is a tree", je)
        parent_of[joint.child] = joint.parent
        joints[joint.name] = joint
    roots = [ln for ln in links if ln not in parent_of]
    if len(roots) != 1:
        if not roots:
            raise err("no root link: every link is some joint's child, so the joints form a "
                      "loop; a URDF is a tree", root)
        raise err(f"{len(roots)} root links ({', '.join(roots)}); a URDF is one tree with one "
                  "root link", root)
    for ln in links:  # a loop not through the root leaves links unreachable from it
        seen = {ln}
        cur = ln
        while cur in parent_of:
            cur = parent_of[cur]
            if cur in seen:
                je = next(k for k, j in zip(root.findall("joint"), joints.values(), strict=True)
                          if j.child == cur)
                raise err(f"the joints form a loop through link {cur!r}; a URDF is a tree", je)
            seen.add(cur)
    def broken(j: Joint, why: str, je: ET.Element) -> None:
        """A broken <mimic>: raised, or (invalid="warn") dropped with a warning."""
        if invalid == "raise":
            raise err(why, je)
        joints[j.name] = replace(j, mimic=None)
        warnings.warn(FormatWarning(
            f"{err('', je)}{why}; its <mimic> is dropped (invalid='warn'): joint {j.name!r} "
            "moves on its own, set like any other joint"), stacklevel=4)

    for j in list(joints.values()):
        if j.mimic is None:
            continue
        leader = joints.get(j.mimic.joint)
        je = next(e for e in root.findall("joint") if e.get("name") == j.name)
        if leader is None:
            broken(j, f"joint {j.name!r} mimics {j.mimic.joint!r}, which is no joint of this "
                   "robot", je)
            continue
        if leader.nq != 1 or j.nq != 1:
            broken(j, f"joint {j.name!r} mimics {leader.name!r}: mimic needs two revolute, "
                   f"continuous or prismatic joints; got {j.type} and {leader.type}", je)
            continue
        seen_m = {j.name}
        cur_j: Joint = leader
        while cur_j.mimic is not None:
            if cur_j.name in seen_m:
                broken(j, f"mimic joints form a cycle through {cur_j.name!r}", je)
                break
            seen_m.add(cur_j.name)
            nxt = joints.get(cur_j.mimic.joint)
            if nxt is None or (invalid == "warn" and (nxt.nq != 1 or cur_j.nq != 1)):
                break  # reported (or dropped) at that joint
            cur_j = nxt
    g = BasisGSV(gsv_name or robot_name, Transform)
    svs: dict[str, StateVariable[Transform]] = {}
    for ln in links:
        g.add_node(ln)
    for j in joints.values():
        if j.movable:
            sv: StateVariable[Transform] = StateVariable(f"{robot_name}/{j.name}", Transform)
            svs[j.name] = sv
            g.add_edge(j.parent, j.child, sv)
        else:
            g.add_edge(j.parent, j.child, j.origin)
    return Robot(robot_name, g, roots[0], tuple(links), joints, svs, path)


def _joint(je: ET.Element, err: Any, links: set[str]) -> Joint:
    name = je.get("name")
    if not name:
        raise err("<joint> without a name attribute; every joint needs a name", je)
    jtype = je.get("type")
    if jtype not in JOINT_TYPES:
        raise err(f"joint {name!r} has type {jtype!r}; supported types: "
                  f"{', '.join(JOINT_TYPES)}", je)
    ends = {}
    for which in ("parent", "child"):
        e = je.find(which)
        link = None if e is None else e.get("link")
        if e is None or not link:
            raise err(f"joint {name!r} has no <{which} link=...>; expected one", je)
        if link not in links:
            raise err(f"joint {name!r}: {which} link {link!r} is not declared as a <link>", e)
        ends[which] = link
    if ends["parent"] == ends["child"]:
        raise err(f"joint {name!r} joins link {ends['parent']!r} to itself", je)
    oe = je.find("origin")

    def at(e: ET.Element | None) -> Any:
        return lambda msg: err(msg, e if e is not None else je)

    xyz = _floats(None if oe is None else oe.get("xyz"), 3, (0.0, 0.0, 0.0),
                  f"joint {name!r} <origin xyz>", at(oe))
    rpy = _floats(None if oe is None else oe.get("rpy"), 3, (0.0, 0.0, 0.0),
                  f"joint {name!r} <origin rpy>", at(oe))
    m = np.eye(4)
    m[:3, :3] = Rotation.from_euler("xyz", rpy).as_matrix()  # extrinsic: Rz(y) Ry(p) Rx(r)
    m[:3, 3] = xyz
    ae = je.find("axis")
    axis = _floats(None if ae is None else ae.get("xyz"), 3, (1.0, 0.0, 0.0),
                   f"joint {name!r} <axis xyz>", at(ae))
    norm = float(np.linalg.norm(axis))
    if jtype != "fixed" and jtype != "floating" and norm < 1e-12:
        raise err(f"joint {name!r} has a zero <axis xyz>; expected a non-zero direction", ae)
    if norm > 0:
        axis = axis / norm
    axis.flags.writeable = False
    le = je.find("limit")
    limit = JointLimit()
    if le is not None:
        def num(key: str, default: float) -> float:
            return _float(le.get(key), default, f"joint {name!r} <limit {key}>", at(le))

        has_bounds = le.get("lower") is not None or le.get("upper") is not None
        lower = num("lower", 0.0) if has_bounds else -math.inf
        upper = num("upper", 0.0) if has_bounds else math.inf
        if jtype == "continuous":
            lower, upper = -math.inf, math.inf
        if lower > upper:
            raise err(f"joint {name!r} <limit>: lower {lower!r} is above upper {upper!r}", le)
        limit = JointLimit(lower, upper, num("velocity", math.inf), num("effort", math.inf))
    me = je.find("mimic")
    mimic = None
    if me is not None and jtype != "fixed":  # a fixed joint's mimic means nothing (talos has)
        lead = me.get("joint")
        if not lead:
            raise err(f"joint {name!r} <mimic> has no joint attribute; expected the leader's "
                      "name", me)
        mimic = Mimic(lead, _float(me.get("multiplier"), 1.0, f"joint {name!r} <mimic "
                                   "multiplier>", at(me)),
                      _float(me.get("offset"), 0.0, f"joint {name!r} <mimic offset>", at(me)))
    return Joint(name, jtype, ends["parent"], ends["child"], Transform.from_matrix(m), axis,
                 limit, mimic, err("", je).line)
