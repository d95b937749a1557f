"""gsv.io.read_urdf: forward kinematics against pinocchio on example-robot-data URDFs, joint
types, mimic joints, limits, interpolation in joint space, and safe XML."""

from __future__ import annotations

import math
import sysconfig
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import gsv
import gsv.io

pin = pytest.importorskip("pinocchio")


def _robots_dir() -> Path:
    """Where example-robot-data installs its URDFs (under cmeel.prefix in site-packages; not
    found through ``import cmeel``, which leaves a temporary directory behind)."""
    site = Path(sysconfig.get_paths()["purelib"])
    return site / "cmeel.prefix" / "share" / "example-robot-data" / "robots"


ROBOTS = {
    "panda": "panda_description/urdf/panda.urdf",  # revolute, prismatic, mimic finger
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "talos": "talos_data/robots/talos_full_v2.urdf",  # 100 joints, mimic gripper joints
    "solo12": "solo_description/robots/solo12.urdf",
    "tiago": "tiago_description/robots/tiago.urdf",  # continuous wheels, prismatic torso
    "pr2": "pr2_description/urdf/pr2.urdf",  # continuous, prismatic, mimic
    "pendulum_continuous": "double_pendulum_description/urdf/double_pendulum_continuous.urdf",
}


def urdf_path(key: str) -> Path:
    p = _robots_dir() / ROBOTS[key]
    if not p.exists():
        pytest.skip(f"{p} not installed")
    return p


def random_positions(robot: gsv.io.Robot, n: int, rng: np.random.Generator) -> dict:
    out = {}
    for name in robot.joint_names:
        j = robot.joints[name]
        lo, hi = j.limit.lower, j.limit.upper
        if not (math.isfinite(lo) and math.isfinite(hi)):
            lo, hi = -math.pi, math.pi
        out[name] = rng.uniform(lo, hi, n)
    return out


def pinocchio_poses(model, robot: gsv.io.Robot, positions: dict, n: int) -> dict:
    """Every link's pose in the root link's frame from pinocchio, (n, 4, 4) per link."""
    data = model.createData()
    values = dict(positions)
    for name, m in robot.mimic_joints.items():
        leader = m.joint
        while leader in robot.mimic_joints:  # chains resolve to a settable joint
            lm = robot.mimic_joints[leader]
            values[name] = m.multiplier * lm.multiplier  # not used by these robots
            leader = lm.joint
        values[name] = m.multiplier * positions[leader] + m.offset
    links = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    out = {ln: np.empty((n, 4, 4)) for ln in links}
    for k in range(n):
        q = pin.neutral(model)
        for jid in range(1, model.njoints):
            jm = model.joints[jid]
            v = values[model.names[jid]][k]
            if jm.nq == 1:
                q[jm.idx_q] = v
            else:  # continuous: (cos, sin)
                q[jm.idx_q:jm.idx_q + 2] = (math.cos(v), math.sin(v))
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for ln in links:
            out[ln][k] = data.oMf[model.getFrameId(ln, pin.FrameType.BODY)].homogeneous
    return out


@pytest.mark.parametrize("key", sorted(ROBOTS))
def test_forward_kinematics_equals_pinocchio(key):
    """Every link frame at 20 random configurations (one batch query per link) agrees with
    pinocchio's forwardKinematics + updateFramePlacements to 1e-9 (measured: <= 2e-15 on these
    robots)."""
    path = urdf_path(key)
    robot = gsv.io.read_urdf(path)
    model = pin.buildModelFromUrdf(str(path))
    rng = np.random.default_rng(11)
    n = 20
    positions = random_positions(robot, n, rng)
    times = np.arange(n, dtype=float)
    robot.set_joint_positions(times, positions)
    expected = pinocchio_poses(model, robot, positions, n)
    assert set(expected) <= set(robot.links)
    worst = 0.0
    for ln, m in expected.items():
        got = robot.gsv.relationship(robot.root, ln, t=times).as_matrix()
        worst = max(worst, float(np.max(np.abs(got - m))))
    assert worst <= 1e-9


def test_panda_contract_shape():
    robot = gsv.io.read_urdf(urdf_path("panda"))
    assert robot.joint_names == tuple(f"panda_joint{i}" for i in range(1, 8)) + (
        "panda_finger_joint1",)
    assert robot.mimic_joints["panda_finger_joint2"].joint == "panda_finger_joint1"
    assert robot.root == "panda_link0"
    lim = robot.limits["panda_joint1"]
    assert (lim.lower, lim.upper, lim.velocity, lim.effort) == (-2.8973, 2.8973, 2.175, 87.0)
    assert set(robot.gsv.nodes) == set(robot.links)
    assert len(robot.gsv.edges) == len(robot.joints)


def test_one_time_and_between_times_is_linear_in_joint_space():
    """A revolute, a prismatic and a planar joint at the midpoint of two recorded times: the
    pose at the midpoint configuration (slerp = linear angle; lerp = linear distance)."""
    robot = gsv.io.read_urdf(PLANAR_FLOATING)
    qa = {"rev": 0.2, "pri": 0.1, "pla": [0.1, -0.2, 0.3]}
    qb = {"rev": 2.9, "pri": 0.5, "pla": [0.5, 0.4, -2.5]}  # 2.7 and 2.8 rad steps
    robot.set_joint_positions(1.0, qa)
    robot.set_joint_positions(3.0, qb)
    ref = gsv.io.read_urdf(PLANAR_FLOATING)
    ts = np.linspace(1.0, 3.0, 9)
    s = (ts - 1.0) / 2.0
    mid = {k: np.asarray(qa[k]) * (1 - s[:, None] if np.ndim(qa[k]) else 1 - s)
           + np.asarray(qb[k]) * (s[:, None] if np.ndim(qb[k]) else s) for k in qa}
    ref.set_joint_positions(np.arange(9.0), mid)
    for link in ("l_rev", "l_pri", "l_pla"):
        got = robot.gsv.relationship("base", link, t=ts).as_matrix()
        exp = ref.gsv.relationship("base", link, t=np.arange(9.0)).as_matrix()
        assert np.max(np.abs(got - exp)) < 1e-12


PLANAR_FLOATING = """<?xml version="1.0"?>
<robot name="kinds">
  <link name="base"/><link name="l_rev"/><link name="l_pri"/><link name="l_pla"/>
  <link name="l_flo"/><link name="l_fix"/>
  <joint name="rev" type="revolute"><parent link="base"/><child link="l_rev"/>
    <origin xyz="0.1 0.2 0.3" rpy="0.3 -0.2 0.1"/><axis xyz="0 2 0"/>
    <limit lower="-3" upper="3" effort="5" velocity="2"/></joint>
  <joint name="pri" type="prismatic"><parent link="l_rev"/><child link="l_pri"/>
    <origin xyz="0 0 0.5" rpy="0 1.0 0"/><axis xyz="1 1 0"/>
    <limit lower="0" upper="0.6" effort="5" velocity="2"/></joint>
  <joint name="pla" type="planar"><parent link="l_pri"/><child link="l_pla"/>
    <origin xyz="0.3 0 0" rpy="0.5 0.5 0.5"/><axis xyz="0 0 1"/></joint>
  <joint name="flo" type="floating"><parent link="l_pla"/><child link="l_flo"/>
    <origin xyz="0 0.1 0" rpy="0 0 0.2"/></joint>
  <joint name="fix" type="fixed"><parent link="l_flo"/><child link="l_fix"/>
    <origin xyz="1 2 3" rpy="3.0 0.1 -1.2"/></joint>
</robot>
"""


def test_planar_and_floating_equal_pinocchio(tmp_path):
    """Planar (x, y, theta) and floating (x, y, z, qx, qy, qz, qw) joints against pinocchio's
    JointModelPlanar (x, y, cos, sin) and JointModelFreeFlyer, with a non-unit revolute axis
    and a diagonal prismatic axis (normalized), to 1e-9 (measured ~1e-15)."""
    f = tmp_path / "kinds.urdf"
    f.write_text(PLANAR_FLOATING)
    robot = gsv.io.read_urdf(f)
    model = pin.buildModelFromUrdf(str(f))
    data = model.createData()
    rng = np.random.default_rng(5)
    n = 10
    pose = np.concatenate([rng.normal(size=(n, 3)), Rotation.random(n, rng=rng).as_quat()], 1)
    pos = {"rev": rng.uniform(-3, 3, n), "pri": rng.uniform(0, 0.6, n),
           "pla": np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-3, 3, n)]),
           "flo": pose}
    times = np.arange(n, dtype=float)
    robot.set_joint_positions(times, pos)
    got = {ln: robot.gsv.relationship("base", ln, t=times).as_matrix()
           for ln in ("l_rev", "l_pri", "l_pla", "l_flo", "l_fix")}
    for k in range(n):
        q = np.zeros(model.nq)
        for jid in range(1, model.njoints):
            jm, name = model.joints[jid], model.names[jid]
            v = pos[name][k]
            if name == "pla":
                v = [v[0], v[1], math.cos(v[2]), math.sin(v[2])]
            q[jm.idx_q:jm.idx_q + jm.nq] = v
        pin.forwardKinematics(model, data, q)
        pin.updateFramePlacements(model, data)
        for ln, m in got.items():
            exp = data.oMf[model.getFrameId(ln, pin.FrameType.BODY)].homogeneous
            assert np.max(np.abs(m[k] - exp)) < 1e-9


def test_floating_joint_takes_a_transform():
    robot = gsv.io.read_urdf(PLANAR_FLOATING)
    T = gsv.Transform.from_components([1.0, 2.0, 3.0], Rotation.from_euler("z", 0.4))
    robot.set_joint_positions(0.0, {"flo": T, "rev": 0.0, "pri": 0.0, "pla": [0, 0, 0]})
    e = next(e for e in robot.gsv.edges if e.to == "l_flo")
    got = robot.gsv.relationship("l_pla", "l_flo", t=0.0).as_matrix()
    exp = robot.joints["flo"].origin.as_matrix() @ T.as_matrix()
    assert e.frm == "l_pla"
    assert np.max(np.abs(got - exp)) < 1e-14


def test_rpy_is_fixed_axis_roll_pitch_yaw():
    """<origin rpy="r p y"/> is R = Rz(y) Ry(p) Rx(r), as URDF (and urdfdom) define it."""
    robot = gsv.io.read_urdf(PLANAR_FLOATING)
    r, p, y = 3.0, 0.1, -1.2
    rz = Rotation.from_euler("z", y).as_matrix()
    ry = Rotation.from_euler("y", p).as_matrix()
    rx = Rotation.from_euler("x", r).as_matrix()
    got = robot.gsv.relationship("l_flo", "l_fix").as_matrix()
    assert np.max(np.abs(got[:3, :3] - rz @ ry @ rx)) < 1e-15
    assert np.array_equal(got[:3, 3], [1.0, 2.0, 3.0])


def test_axis_is_normalized():
    robot = gsv.io.read_urdf(PLANAR_FLOATING)
    assert np.allclose(robot.joints["rev"].axis, [0, 1, 0])
    assert np.allclose(robot.joints["pri"].axis, [2 ** -0.5, 2 ** -0.5, 0])
    T = robot.joints["pri"].transform(0.5)
    exp = robot.joints["pri"].origin.apply(0.5 * np.array([2 ** -0.5, 2 ** -0.5, 0]))
    assert np.allclose(T.translation, exp, atol=1e-15)


def test_mimic_follows_leader():
    robot = gsv.io.read_urdf(urdf_path("panda"))
    q = {n: 0.0 for n in robot.joint_names}
    q["panda_finger_joint1"] = 0.03
    robot.set_joint_positions(0.0, q, check_limits=False)
    a = robot.gsv.relationship("panda_hand", "panda_leftfinger", t=0.0).translation
    b = robot.gsv.relationship("panda_hand", "panda_rightfinger", t=0.0).translation
    assert abs(a[1] - 0.03) < 1e-15 and abs(b[1] + 0.03) < 1e-15
    assert robot.joint_positions()["panda_finger_joint2"] == pytest.approx(0.03)
    with pytest.raises(gsv.InvalidArgumentError, match="mimics 'panda_finger_joint1'"):
        robot.set_joint_positions(1.0, {"panda_finger_joint2": 0.01})


def test_limits_refused_with_opt_out():
    robot = gsv.io.read_urdf(urdf_path("panda"))
    with pytest.raises(gsv.InvalidArgumentError, match=r"panda_joint4.*-3\.5.*\[-3\.0718, "
                                                         r"-0\.0698\].*check_limits=False"):
        robot.set_joint_positions([0.0, 1.0], {"panda_joint4": [-1.0, -3.5]})
    assert len(robot.state_variables["panda_joint4"]) == 0  # nothing recorded
    robot.set_joint_positions([0.0, 1.0], {"panda_joint4": [-1.0, -3.5]}, check_limits=False)
    # a 2.5 rad step: recorded with one intermediate sample (see the subdivision test)
    assert robot.state_variables["panda_joint4"].times.tolist() == [0.0, 0.5, 1.0]


def test_bad_arguments_change_nothing():
    robot = gsv.io.read_urdf(urdf_path("panda"))
    with pytest.raises(gsv.InvalidArgumentError, match="no joint 'panda_joint9'.*panda_joint1"):
        robot.set_joint_positions(0.0, {"panda_joint1": 0.0, "panda_joint9": 0.0})
    with pytest.raises(gsv.InvalidArgumentError, match="3 positions for 2 times"):
        robot.set_joint_positions([0.0, 1.0], {"panda_joint1": [0.0, 0.1, 0.2]})
    with pytest.raises(gsv.InvalidArgumentError, match="is fixed"):
        robot.set_joint_positions(0.0, {"panda_joint8": 0.0})
    with pytest.raises(gsv.ArgumentTypeError, match="mapping"):
        robot.set_joint_positions(0.0, [0.0] * 7)
    with pytest.raises(gsv.ArgumentTypeError):
        robot.set_joint_positions(0.0, {"panda_joint1": "zero"})
    assert all(len(sv) == 0 for sv in robot.state_variables.values())
    robot.set_joint_positions(1.0, {"panda_joint1": 0.0})
    with pytest.raises(gsv.InvalidArgumentError, match="after the latest time"):
        robot.set_joint_positions(0.5, {"panda_joint1": 0.1, "panda_joint2": 0.1})
    assert len(robot.state_variables["panda_joint2"]) == 0


def test_unset_joint_raises_at_query():
    """A joint never set has no value: the query names its state variable."""
    robot = gsv.io.read_urdf(urdf_path("ur5"))
    robot.set_joint_positions(0.0, {n: 0.1 for n in robot.joint_names[:-1]})
    robot.gsv.relationship("base_link", "forearm_link", t=0.0)
    with pytest.raises(gsv.TimelineRangeError, match="wrist_3_joint"):
        robot.gsv.relationship("base_link", "tool0", t=0.0)


def test_revolute_long_step_is_subdivided():
    """A continuous joint going 0 -> 3*pi between two times passes through pi/2 at a quarter
    of the interval (a single slerp would have turned the other way)."""
    robot = gsv.io.read_urdf(urdf_path("pendulum_continuous"))
    j1, j2 = robot.joint_names
    robot.set_joint_positions([0.0, 4.0], {j1: [0.0, 3 * math.pi], j2: [0.0, 0.0]})
    ts = np.linspace(0.0, 4.0, 41)
    joint = robot.joints[j1]
    got = robot.gsv.relationship(joint.parent, joint.child, t=ts).as_matrix()
    exp = joint.transform(ts * 3 * math.pi / 4.0).as_matrix()
    assert np.max(np.abs(got - exp)) < 1e-12


def test_source_may_be_text_or_path(tmp_path):
    f = tmp_path / "r.urdf"
    f.write_text(PLANAR_FLOATING)
    a = gsv.io.read_urdf(f)
    b = gsv.io.read_urdf(str(f))
    c = gsv.io.read_urdf(PLANAR_FLOATING)
    assert a.links == b.links == c.links
    assert a.path == str(f) and c.path is None
    with pytest.raises(FileNotFoundError):
        gsv.io.read_urdf(tmp_path / "missing.urdf")
    with pytest.raises(gsv.ArgumentTypeError):
        gsv.io.read_urdf(42)


def test_link_poses_equal_relationship():
    """link_poses (the whole tree in one pass) gives relationship()'s values, from the root and
    from another base link, at one time and at many."""
    robot = gsv.io.read_urdf(urdf_path("talos"))
    rng = np.random.default_rng(2)
    times = np.arange(5.0)
    robot.set_joint_positions(times, random_positions(robot, 5, rng))
    poses = robot.link_poses(times)
    assert set(poses) == set(robot.links)
    for ln in robot.links[::7]:
        exp = robot.gsv.relationship(robot.root, ln, t=times).as_matrix()
        assert np.max(np.abs(poses[ln].as_matrix() - exp)) < 1e-12
    base = robot.links[10]
    one = robot.link_poses(2.0, base=base)
    for ln in robot.links[::9]:
        exp = robot.gsv.relationship(base, ln, t=2.0).as_matrix()
        assert np.max(np.abs(one[ln].as_matrix() - exp)) < 1e-12
    with pytest.raises(gsv.InvalidArgumentError, match="not a link"):
        robot.link_poses(2.0, base="nowhere")


def test_forward_kinematics_without_recording():
    """forward_kinematics(positions) equals pinocchio directly (no state variables written),
    for N configurations and for one."""
    path = urdf_path("panda")
    robot = gsv.io.read_urdf(path)
    model = pin.buildModelFromUrdf(str(path))
    rng = np.random.default_rng(4)
    pos = random_positions(robot, 6, rng)
    poses = robot.forward_kinematics(pos)
    exp = pinocchio_poses(model, robot, pos, 6)
    for ln, m in exp.items():
        assert np.max(np.abs(poses[ln].as_matrix() - m)) < 1e-9
    one = robot.forward_kinematics({k: float(v[2]) for k, v in pos.items()}, base="panda_hand")
    assert one["panda_hand"].shape == ()
    hand = exp["panda_hand"][2]
    assert np.max(np.abs(one["panda_link3"].as_matrix()
                         - np.linalg.inv(hand) @ exp["panda_link3"][2])) < 1e-9
    assert all(len(sv) == 0 for sv in robot.state_variables.values())
    with pytest.raises(gsv.InvalidArgumentError, match="no position for joint"):
        robot.forward_kinematics({"panda_joint1": 0.0})


MIMIC = """<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
<joint name="lead" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="m" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/>
<mimic joint="lead" multiplier="-2"/><limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
</joint></robot>"""


def test_a_mimic_joint_follows_its_leader_whatever_its_own_limits():
    """A mimic joint takes the value its leader gives it; its own <limit> is not checked (real
    files contradict their leader's range: PR2's r_gripper_r_parallel_root_joint mimics with
    multiplier -1 and limits [0, 0.548]), as pinocchio and MoveIt follow the leader; the
    leader's limits are."""
    robot = gsv.io.read_urdf(MIMIC)
    robot.set_joint_positions(0.0, {"lead": 0.9})
    assert robot.joint_positions()["m"] == pytest.approx(-1.8)
    with pytest.raises(gsv.InvalidArgumentError, match="joint 'lead' position 1.5"):
        robot.set_joint_positions(1.0, {"lead": 1.5})


def test_a_batch_of_no_times_records_nothing():
    """set_joint_positions with zero times (a raw IndexError before) checks the joints and
    records nothing."""
    robot = gsv.io.read_urdf(MIMIC)
    robot.set_joint_positions(np.array([]), {"lead": np.array([])})
    assert all(len(sv) == 0 for sv in robot.state_variables.values())
    with pytest.raises(gsv.InvalidArgumentError, match="no joint .nope."):
        robot.set_joint_positions(np.array([]), {"nope": np.array([])})


def _stream_robot():
    """The panda and one message of every settable joint (positions inside the limits)."""
    robot = gsv.io.read_urdf(urdf_path("panda"))
    msg = {n: 0.1 * (i + 1) for i, n in enumerate(robot.joint_names)}
    msg["panda_joint4"] = -1.0
    msg["panda_finger_joint1"] = 0.02
    return robot, msg


def test_one_message_takes_the_streaming_path_and_records_what_a_batch_does(monkeypatch):
    """One joint-state message at a time (robot_state_publisher) appends one sample per joint
    (no batch machinery: subdivision, (N, 4, 4) edge batches, update_many), and the history it
    records is exactly the one the same messages recorded as one batch give; forward_kinematics
    of one configuration equals the batch's link poses."""
    import gsv.io._urdf as urdf
    from gsv.timelines import StateVariable

    robot, msg = _stream_robot()
    batch = gsv.io.read_urdf(urdf_path("panda"))
    rng = np.random.default_rng(8)
    msgs = [{k: v + 0.05 * rng.uniform(-1, 1) for k, v in msg.items()} for _ in range(4)]
    for m in msgs:
        m["panda_finger_joint1"] = 0.02 + 0.01 * rng.uniform(-1, 1)
    times = np.arange(4.0)
    batch.set_joint_positions(times, {k: np.array([m[k] for m in msgs]) for k in msg})
    poses = batch.link_poses(times)

    def refuse(*args, **kwargs):
        raise AssertionError("a single message took the batch path")

    monkeypatch.setattr(urdf, "_subdivide", refuse)
    monkeypatch.setattr(urdf, "_edge_matrices", refuse)
    monkeypatch.setattr(StateVariable, "update_many", refuse)
    for t, m in zip(times, msgs, strict=True):
        robot.set_joint_positions(float(t), m)
        one = robot.forward_kinematics(m)
        for ln in robot.links:
            assert one[ln].shape == ()
            assert np.max(np.abs(one[ln].as_matrix() - poses[ln].as_matrix()[int(t)])) < 1e-15
    for name, sv in robot.state_variables.items():
        ref = batch.state_variables[name]
        assert np.array_equal(sv.times, ref.times)
        assert np.array_equal(sv.at(times).as_matrix(), ref.at(times).as_matrix()), name
    assert robot.joint_positions()["panda_finger_joint2"] == msgs[-1]["panda_finger_joint1"]
    assert isinstance(robot.joint_positions()["panda_joint1"], float)


@pytest.mark.parametrize("bad, error, match", [
    ({"panda_joint1": math.nan}, gsv.InvalidArgumentError, "finite"),
    ({"panda_joint1": math.inf}, gsv.InvalidArgumentError, "finite"),
    ({"panda_joint1": np.float64(-math.inf)}, gsv.InvalidArgumentError, "finite"),
    ({"panda_joint4": -3.5}, gsv.InvalidArgumentError, r"panda_joint4.*-3\.5.*limits"),
    ({"panda_joint4": 1}, gsv.InvalidArgumentError, "panda_joint4.*limits"),
    ({"panda_finger_joint1": 0.05}, gsv.InvalidArgumentError, "finger_joint1.*limits"),
    ({"panda_joint9": 0.0}, gsv.InvalidArgumentError, "no joint 'panda_joint9'"),
    ({"panda_finger_joint2": 0.01}, gsv.InvalidArgumentError, "mimics 'panda_finger_joint1'"),
    ({"panda_joint8": 0.0}, gsv.InvalidArgumentError, "is fixed"),
    ({"panda_joint1": True}, gsv.ArgumentTypeError, "number"),
    ({"panda_joint1": "0.1"}, gsv.ArgumentTypeError, "number"),
    ({"panda_joint1": 10 ** 400}, gsv.ArgumentTypeError, "number"),
    ({1: 0.0}, gsv.ArgumentTypeError, "strings"),
])
def test_one_message_is_checked_like_a_batch(bad, error, match):
    """Every check of the general path holds for a single message too, whatever joint of the
    message is bad, and a refused message records nothing (not even its good joints), in
    set_joint_positions and forward_kinematics alike."""
    robot, msg = _stream_robot()
    robot.set_joint_positions(0.0, msg)
    before = {k: sv.version for k, sv in robot.state_variables.items()}
    rest = {k: v for k, v in msg.items() if k not in bad}
    for message in ({**rest, **bad}, {**bad, **rest}):  # the bad joint last, then first
        with pytest.raises(error, match=match):
            robot.set_joint_positions(1.0, message)
        with pytest.raises(error, match=match):
            robot.forward_kinematics(message)
    assert {k: sv.version for k, sv in robot.state_variables.items()} == before
    assert robot.joint_positions()["panda_joint1"] == msg["panda_joint1"]


def test_one_message_keeps_time_order_and_writer_checks():
    robot, msg = _stream_robot()
    robot.set_joint_positions(1.0, msg)
    for t in (1.0, 0.5, np.float64(1.0)):
        with pytest.raises(gsv.InvalidArgumentError, match="after the latest time"):
            robot.set_joint_positions(t, msg)
    with pytest.raises(gsv.InvalidTimeError):
        robot.set_joint_positions(math.nan, msg)
    # a joint written behind the robot's back: its own latest time counts
    sv = robot.state_variables["panda_joint3"]
    sv.update(5.0, sv.latest())
    with pytest.raises(gsv.InvalidArgumentError, match="panda_joint3.*t=5.0"):
        robot.set_joint_positions(2.0, msg)
    assert len(robot.state_variables["panda_joint1"]) == 1
    robot.set_joint_positions(6.0, msg)
    assert len(robot.state_variables["panda_joint1"]) == 2
    robot.state_variables["panda_joint2"].claim_writer("someone")
    with pytest.raises(gsv.WriteAccessError):
        robot.set_joint_positions(7.0, msg)


def test_one_message_continuous_joint_long_step_is_subdivided():
    """Single messages of a continuous joint: unlimited positions are taken, and a step of more
    than a quarter turn between two messages is recorded with the intermediate samples the
    batch path inserts (so the slerp does not take the short way)."""
    robot = gsv.io.read_urdf(urdf_path("pendulum_continuous"))
    j1, j2 = robot.joint_names
    assert robot.joints[j1].type == "continuous"
    robot.set_joint_positions(0.0, {j1: 0.0, j2: 0.0})
    robot.set_joint_positions(1.0, {j1: 100.0, j2: 0.1})  # unlimited; 100 rad in one step
    robot.set_joint_positions(2.0, {j1: 100.5, j2: 0.2})
    ref = gsv.io.read_urdf(urdf_path("pendulum_continuous"))
    ref.set_joint_positions(np.arange(3.0), {j1: [0.0, 100.0, 100.5], j2: [0.0, 0.1, 0.2]})
    sv, rv = robot.state_variables[j1], ref.state_variables[j1]
    assert len(sv) == len(rv) > 60
    assert np.array_equal(sv.times, rv.times)
    ts = np.linspace(0.0, 2.0, 23)
    assert np.array_equal(sv.at(ts).as_matrix(), rv.at(ts).as_matrix())
    joint = robot.joints[j1]
    exp = joint.transform(np.interp(ts, [0.0, 1.0, 2.0], [0.0, 100.0, 100.5])).as_matrix()
    assert np.max(np.abs(sv.at(ts).as_matrix() - exp)) < 1e-12


def test_a_broken_mimic_is_refused_or_with_invalid_warn_dropped():
    """example-robot-data's alex_psyonic_hands.urdf has eight <mimic>s whose leaders are no
    joints of it ('index_q1' for 'Left_index_q1'...). By default the file is refused, naming
    the joint and its line; with invalid="warn" each broken <mimic> is dropped with a warning
    naming its joint, that joint moves on its own, and the robot equals pinocchio's model
    (which also loads those joints as independent ones)."""
    path = _robots_dir() / "alex_description/urdf/alex_psyonic_hands.urdf"
    if not path.exists():
        pytest.skip(f"{path} not installed")
    with pytest.raises(gsv.io.FormatError, match=r"line \d+: joint 'Left_index_q2' mimics "
                                                 r"'index_q1', which is no joint"):
        gsv.io.read_urdf(path)
    with pytest.raises(gsv.InvalidArgumentError, match="'raise' or 'warn'"):
        gsv.io.read_urdf(path, invalid="skip")
    with pytest.warns(gsv.io.FormatWarning) as caught:
        robot = gsv.io.read_urdf(path, invalid="warn")
    messages = [str(w.message) for w in caught]
    assert len(messages) == 8
    assert any("joint 'Left_index_q2' mimics 'index_q1', which is no joint" in m
               and "dropped" in m and str(path) in m for m in messages)
    assert robot.mimic_joints == {}
    assert "Left_index_q2" in robot.joint_names
    model = pin.buildModelFromUrdf(str(path))
    assert len(robot.joint_names) == model.nq
    rng = np.random.default_rng(3)
    n = 4
    positions = random_positions(robot, n, rng)
    times = np.arange(n, dtype=float)
    robot.set_joint_positions(times, positions)
    expected = pinocchio_poses(model, robot, positions, n)
    for ln, m in expected.items():
        got = robot.gsv.relationship(robot.root, ln, t=times).as_matrix()
        assert np.max(np.abs(got - m)) <= 1e-9


@pytest.mark.parametrize("mimic, why, dropped, line", [
    ('<mimic joint="nope"/>', "mimics 'nope', which is no joint", "b", 5),
    ('<mimic joint="a"/>', "mimic joints form a cycle", "a", 3),  # the first one read
    ('<mimic joint="fix"/>', "mimic needs two revolute", "b", 5),
])
def test_invalid_warn_drops_each_kind_of_broken_mimic(mimic, why, dropped, line):
    text = f"""<robot name="r"><link name="l0"/><link name="l1"/><link name="l2"/>
<link name="l3"/>
<joint name="a" type="revolute"><parent link="l0"/><child link="l1"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="b" multiplier="2"/></joint>
<joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/>{mimic}</joint>
<joint name="fix" type="fixed"><parent link="l2"/><child link="l3"/></joint></robot>"""
    with pytest.raises(gsv.io.FormatError, match=why):
        gsv.io.read_urdf(text)
    with pytest.warns(gsv.io.FormatWarning,
                      match=f"line {line}: .*{why}.*joint '{dropped}' moves on its own"):
        robot = gsv.io.read_urdf(text, invalid="warn")
    if dropped == "b":
        assert robot.joint_names == ("b",)
        assert robot.mimic_joints == {"a": gsv.io.Mimic("b", 2.0, 0.0)}
        robot.set_joint_positions(0.0, {"b": 0.25})
        assert robot.joint_positions()["a"] == 0.5
    else:
        assert robot.joint_names == ("a",)
        assert robot.mimic_joints == {"b": gsv.io.Mimic("a", 1.0, 0.0)}
        robot.set_joint_positions(0.0, {"a": 0.25})
        assert robot.joint_positions()["b"] == 0.25
