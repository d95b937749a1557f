"""tf2 peer, run under the system python3 (Debian's python3-tf2). Prints JSON timings.

Usage: /usr/bin/python3 peer_tf2.py CASE REPEATS
Cases: chain10 — lookup of a 10-edge chain of static transforms, per call.
"""

import json
import sys
import timeit


def chain10(repeats: int) -> dict:
    import rospy
    import tf2_py
    from geometry_msgs.msg import TransformStamped

    buf = tf2_py.BufferCore(rospy.Duration(10.0))
    for i in range(10):
        m = TransformStamped()
        m.header.frame_id = f"f{i}"
        m.child_frame_id = f"f{i + 1}"
        m.transform.translation.x = 0.1 * (i + 1)
        m.transform.translation.y = 0.05
        m.transform.rotation.z = 0.0499792
        m.transform.rotation.w = 0.9987503
        buf.set_transform_static(m, "bench")
    t0 = rospy.Time(0)
    res = buf.lookup_transform_core("f0", "f10", t0)
    number = 2000
    times = timeit.repeat(
        lambda: buf.lookup_transform_core("f0", "f10", t0), number=number, repeat=repeats
    )
    tr = res.transform.translation
    return {"per_call_s": sorted(times)[len(times) // 2] / number,
            "translation": [tr.x, tr.y, tr.z]}


if __name__ == "__main__":
    case, repeats = sys.argv[1], int(sys.argv[2])
    print(json.dumps({"chain10": chain10}[case](repeats)))
