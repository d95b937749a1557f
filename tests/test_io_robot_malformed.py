"""The robot readers' malformed-file catalogue: broken URDFs and bags, each raising
gsv.io.FormatError (a ValueError) with its line (URDF) or record (bag) and what was expected;
the reader returns nothing, so nothing is half-built."""

from __future__ import annotations

import numpy as np
import pytest
from test_io_rosbag import BagWriter, _pose_msgs  # the bag writer of the oracle tests

import gsv
import gsv.io

HEAD = '<?xml version="1.0"?>\n'


def robot(body: str) -> str:
    return HEAD + '<robot name="r">\n<link name="a"/>\n<link name="b"/>\n' + body + "</robot>\n"


def joint(jtype: str = "revolute", inner: str = "", parent: str = "a", child: str = "b",
          name: str = "j") -> str:
    return (f'<joint name="{name}" type="{jtype}">\n<parent link="{parent}"/>\n'
            f'<child link="{child}"/>\n{inner}</joint>\n')


LIMIT = '<limit lower="-1" upper="1" effort="1" velocity="1"/>\n'

URDFS = {
    "not-xml": (HEAD + '<robot name="r">\n<link name="a">\n</robot>\n', 4,
                "not well-formed XML"),
    "entity-bomb": (HEAD + '<!DOCTYPE robot [\n<!ENTITY a "aaaaaaaaaa">\n'
                    '<!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">\n'
                    '<!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">\n]>\n'
                    '<robot name="&c;"><link name="a"/></robot>\n', 3, "entity declaration"),
    "external-entity": (HEAD + '<!DOCTYPE robot [\n<!ENTITY x SYSTEM "file:///etc/passwd">\n]>\n'
                        '<robot name="r"><link name="&x;"/></robot>\n', 3, "external entity"),
    "xacro-unbound": (HEAD + '<robot name="r">\n<xacro:property name="l" value="1"/>\n'
                      '<link name="a"/>\n</robot>\n', 3, "xacro"),
    "xacro-namespaced": (HEAD + '<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro">\n'
                         '<link name="a"/>\n<xacro:include filename="arm.xacro"/>\n</robot>\n',
                         4, "run `xacro"),
    "not-a-robot": (HEAD + "<model>\n<link name='a'/>\n</model>\n", 2, "<robot> root element"),
    "unknown-joint-type": (robot(joint("ball")), 5,
                           "supported types: fixed, revolute, continuous, prismatic, planar, "
                           "floating"),
    "missing-child-link": (robot(joint(child="c")), 7, "child link 'c' is not declared"),
    "missing-parent-element": (robot('<joint name="j" type="fixed">\n<child link="b"/>\n'
                                     "</joint>\n"), 5, "has no <parent link=...>"),
    "two-parents": (robot('<link name="c"/>\n' + joint("fixed", child="c") +
                          joint("fixed", parent="b", child="c", name="k")), 10,
                    "link 'c' has two parents"),
    "joint-loop": (robot(joint("fixed") + joint("fixed", parent="b", child="a", name="k")), 2,
                   "form a loop"),
    "two-roots": (robot('<link name="c"/>\n' + joint("fixed")), 2, "2 root links (a, c)"),
    "bad-xyz": (robot(joint("fixed", '<origin xyz="1 2" rpy="0 0 0"/>\n')), 8,
                "<origin xyz> must be 3 finite numbers"),
    "bad-rpy": (robot(joint("fixed", '<origin xyz="0 0 0" rpy="a b c"/>\n')), 8,
                "<origin rpy> must be 3 finite numbers"),
    "nan-xyz": (robot(joint("fixed", '<origin xyz="0 nan 0"/>\n')), 8, "3 finite numbers"),
    "zero-axis": (robot(joint("revolute", '<axis xyz="0 0 0"/>\n' + LIMIT)), 8,
                  "zero <axis xyz>"),
    "mimic-unknown": (robot(joint("revolute", LIMIT + '<mimic joint="ghost"/>\n')), 5,
                      "mimics 'ghost', which is no joint"),
    "bad-limit": (robot(joint("revolute", '<limit lower="1" upper="-1"/>\n')), 8,
                  "lower 1.0 is above upper -1.0"),
    "bad-limit-number": (robot(joint("prismatic", '<limit lower="x" upper="1"/>\n')), 8,
                         "<limit lower> must be a number"),
    "duplicate-link": (robot('<link name="a"/>\n'), 5, "link 'a' declared twice"),
    "no-links": (HEAD + '<robot name="r">\n</robot>\n', 2, "has no <link>"),
}


@pytest.mark.parametrize("case", sorted(URDFS))
def test_malformed_urdf(tmp_path, case):
    text, line, fragment = URDFS[case]
    f = tmp_path / f"{case}.urdf"
    f.write_text(text)
    with pytest.raises(gsv.io.FormatError) as info:
        gsv.io.read_urdf(f)
    e = info.value
    assert isinstance(e, ValueError) and isinstance(e, gsv.GSVError)
    assert e.path == str(f)
    assert e.line == line, str(e)
    assert fragment in str(e)
    assert str(e).startswith(f"{f}, line {line}: ")


def test_not_utf8(tmp_path):
    f = tmp_path / "latin1.urdf"
    f.write_bytes(b'<?xml version="1.0"?>\n<robot name="r\xe9">\n</robot>\n')
    with pytest.raises(gsv.io.FormatError, match="not UTF-8") as info:
        gsv.io.read_urdf(f)
    assert info.value.line == 2


def _tf(ns=1, frame="a", child="b", t=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 1.0)):
    return {"ns": ns, "frame_id": frame, "child_frame_id": child, "translation": list(t),
            "quat": list(q)}


def _ok(w, n=2):
    for k in range(n):
        w.tf("/tf", [_tf(ns=k + 1)])


def bag_wrong_type(w):
    _ok(w)
    w.write("/tf", "std_msgs/msg/String", w.ts.types["std_msgs/msg/String"](data="hi"))


def bag_corrupt_message(w):
    _ok(w)
    w.write("/tf", "tf2_msgs/msg/TFMessage", None, raw=b"\x05\x00\x00")


def bag_nan_quaternion(w):
    _ok(w)
    w.tf("/tf", [_tf(ns=9), _tf(ns=10, q=(0.0, float("nan"), 0.0, 1.0))])


def bag_zero_quaternion(w):
    _ok(w)
    w.tf("/tf", [_tf(ns=9, q=(0.0, 0.0, 0.0, 0.0))])


def bag_denormalized(w):
    _ok(w)
    w.tf("/tf", [_tf(ns=9, q=(0.0, 0.0, 0.0, 1.2))])


def bag_self_transform(w):
    _ok(w)
    w.tf("/tf", [_tf(ns=9, frame="b", child="/b")])


def bag_empty_child(w):
    _ok(w)
    w.tf("/tf", [_tf(ns=9, child="")])


def bag_pose_reparented(w):
    for k, parent in enumerate(("odom", "map")):
        w.write("/odom", "nav_msgs/msg/Odometry",
                _pose_msgs(w.ts, "odom", k, parent, "base", [0, 0, 0, 0, 0, 0, 1], np.eye(6)))


def bag_pose_without_child(w):
    w.write("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped",
            _pose_msgs(w.ts, "pwcs", 1, "map", "", [0, 0, 0, 0, 0, 0, 1], np.eye(6)))


def bag_pose_bad_covariance(w):
    for k in range(2):
        w.write("/odom", "nav_msgs/msg/Odometry",
                _pose_msgs(w.ts, "odom", k, "odom", "base", [0, 0, 0, 0, 0, 0, 1],
                           -np.eye(6) if k else np.eye(6)))


BAGS = {
    "wrong-message-type": (bag_wrong_type, 3, "a tf topic must hold tf2_msgs/msg/TFMessage"),
    "corrupt-message": (bag_corrupt_message, 3, "does not decode as tf2_msgs/msg/TFMessage"),
    "nan-quaternion": (bag_nan_quaternion, 3, "transform 1: a NaN"),
    "zero-quaternion": (bag_zero_quaternion, 3, "is not unit"),
    "denormalized-quaternion": (bag_denormalized, 3, "TF_DENORMALIZED_QUATERNION"),
    "self-transform": (bag_self_transform, 3, "TF_SELF_TRANSFORM"),
    "empty-child": (bag_empty_child, 3, "child_frame_id is empty"),
    "pose-reparented": (bag_pose_reparented, 2, "had parent 'odom' (record 1), now 'map'"),
    "pose-without-child": (bag_pose_without_child, 1, "give it as poses={topic: "),
    "pose-bad-covariance": (bag_pose_bad_covariance, 2, "not symmetric positive semi-definite"),
}


@pytest.mark.parametrize("kind", ["rosbag1", "mcap"])
@pytest.mark.parametrize("case", sorted(BAGS))
def test_malformed_bag(tmp_path, case, kind):
    make, record, fragment = BAGS[case]
    w = BagWriter(tmp_path / ("b.bag" if kind == "rosbag1" else "b"), kind)
    make(w)
    path = w.close()
    with pytest.raises(gsv.io.FormatError) as info:
        gsv.io.read_rosbag(path, poses={"/amcl_pose": None, "/odom": None})
    e = info.value
    assert isinstance(e, ValueError)
    assert e.record == record, str(e)
    assert fragment in str(e)
    assert f"record {record}: " in str(e)


def test_not_a_bag(tmp_path):
    f = tmp_path / "x.bag"
    f.write_bytes(b"#ROSBAG V9.9\n" + bytes(range(256)) * 4)
    with pytest.raises(gsv.io.FormatError, match="not a readable ROS 1 or ROS 2 bag") as info:
        gsv.io.read_rosbag(f)
    assert info.value.record == 0 and isinstance(info.value, ValueError)


def test_truncated_bag(tmp_path):
    w = BagWriter(tmp_path / "t.bag", "rosbag1")
    for k in range(200):
        w.tf("/tf", [_tf(ns=k + 1)])
    path = w.close()
    data = path.read_bytes()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(gsv.io.FormatError) as info:
        gsv.io.read_rosbag(cut)
    assert info.value.record is not None and isinstance(info.value, ValueError)


def test_topics_not_in_the_bag_are_refused_not_all_read(tmp_path):
    """rosbags reads every topic when given no connection: a topic list that matches nothing
    (a typo, or a bag without tf) is refused naming what the bag holds, instead of reading
    /tf_static as samples or failing on another topic's type."""
    w = BagWriter(tmp_path / "b.bag", "rosbag1")
    w.tf("/tf", [{"ns": 1, "frame_id": "a", "child_frame_id": "b", "translation": [0, 0, 0],
                  "quat": [0, 0, 0, 1]}])
    w.tf("/tf_static", [{"ns": 1, "frame_id": "b", "child_frame_id": "c",
                         "translation": [0, 0, 0], "quat": [0, 0, 0, 1]}])
    w.write("/chatter", "std_msgs/msg/String", w.ts.types["std_msgs/msg/String"](data="hi"))
    path = w.close()
    with pytest.raises(gsv.io.FormatError, match=r"none of the topics asked for \(/tf_typo\)"
                       r" is in this bag; it holds /chatter \[std_msgs/msg/String\], /tf "
                       r"\[tf2_msgs/msg/TFMessage\]") as info:
        gsv.io.read_rosbag(path, topics=["/tf_typo"], static_topics=[])
    assert info.value.record == 0
    g = gsv.io.read_rosbag(path, topics=["/tf", "/tf_static", "/not_there"])
    assert sorted(g.nodes) == ["a", "b", "c"]  # present topics read, an absent one skipped
    w = BagWriter(tmp_path / "c.bag", "rosbag1")
    w.write("/chatter", "std_msgs/msg/String", w.ts.types["std_msgs/msg/String"](data="hi"))
    with pytest.raises(gsv.io.FormatError, match=r"\(/tf, /tf_static\) is in this bag"):
        gsv.io.read_rosbag(w.close())


def test_stamps_with_a_fraction_of_a_second_in_sec_are_refused():
    """A dict stamp's ``sec`` with a fraction would be truncated (1.5 s read as 1 s): refused,
    as are non-finite and string stamps; a whole-number float is its integer."""
    def st(stamp):
        return {"header": {"stamp": stamp, "frame_id": "map"}, "child_frame_id": "base",
                "transform": {"translation": {"x": 0.0, "y": 0.0, "z": 0.0},
                              "rotation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}}
    ingest = gsv.io.TransformIngest()
    ingest.add(st({"sec": 1.0, "nanosec": 5e8}))
    for bad, error, fragment in [({"sec": 1.5, "nanosec": 0}, gsv.InvalidTimeError,
                                  "stamp.sec must be a whole number"),
                                 ({"sec": 3, "nanosec": 0.5}, gsv.InvalidTimeError,
                                  "stamp.nanosec must be a whole number"),
                                 (float("inf"), gsv.InvalidTimeError, "finite"),
                                 (float("nan"), gsv.InvalidTimeError, "finite"),
                                 ({"sec": "3", "nanosec": 0}, gsv.ArgumentTypeError,
                                  "stamp.sec must be an integer")]:
        with pytest.raises(error, match=fragment):
            ingest.add(st(bad))
    assert ingest.gsv.edges[0].source.times.tolist() == [1.5]  # the refused ones changed nothing


def test_joint_positions_and_times_as_strings_are_refused(tmp_path):
    """Numeric strings are no numbers (as for every gsv time): refused, recording nothing."""
    path = tmp_path / "r.urdf"
    path.write_text(robot(joint("revolute", LIMIT)))
    r = gsv.io.read_urdf(path)
    with pytest.raises(gsv.ArgumentTypeError, match="a position must be a number"):
        r.set_joint_positions(0.0, {"j": "0.3"})
    with pytest.raises(gsv.InvalidTimeError, match="string"):
        r.set_joint_positions("5", {"j": 0.1})
    with pytest.raises(gsv.ArgumentTypeError, match="bool"):
        r.set_joint_positions(True, {"j": 0.1})
    with pytest.raises(gsv.ArgumentTypeError, match="a position must be a number"):
        r.forward_kinematics({"j": "0.3"})
    assert len(r.state_variables["j"]) == 0
    r.set_joint_positions(np.float64(1.0), {"j": np.float32(0.25)})
    # (URDF's default axis is x)
    assert r.gsv.relationship("a", "b", t=1.0).as_matrix()[1, 1] == pytest.approx(np.cos(0.25))
