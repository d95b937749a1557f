"""tf2 peer, run under the system python3 (Debian's python3-tf2). Prints JSON timings.

Usage: /usr/bin/python3 peer_tf2.py CASE REPEATS [DATA.json]
Cases:
  chain10     lookup of a 10-edge chain of static transforms, per call
  chain10_tv  10-edge chain of sampled transforms (DATA.json from run.py): one lookup at a
              random time, per call; and a loop of lookups at all the query times
"""

import json
import sys
import timeit


def _msg(frm, to, t, q, stamp=None):
    import rospy
    from geometry_msgs.msg import TransformStamped

    m = TransformStamped()
    m.header.frame_id = frm
    m.child_frame_id = to
    if stamp is not None:
        m.header.stamp = rospy.Time(0, stamp)
    m.transform.translation.x, m.transform.translation.y, m.transform.translation.z = t
    r = m.transform.rotation
    r.x, r.y, r.z, r.w = q
    return m


def median(times, number):
    return sorted(times)[len(times) // 2] / number


def chain10(repeats, _data=None):
    import rospy
    import tf2_py

    buf = tf2_py.BufferCore(rospy.Duration(10.0))
    for i in range(10):
        buf.set_transform_static(_msg(f"f{i}", f"f{i + 1}", (0.1 * (i + 1), 0.05, 0.0),
                                      (0.0, 0.0, 0.0499792, 0.9987503)), "bench")
    t0 = rospy.Time(0)
    res = buf.lookup_transform_core("f0", "f10", t0)
    number = 2000
    times = timeit.repeat(lambda: buf.lookup_transform_core("f0", "f10", t0), number=number,
                          repeat=repeats)
    tr = res.transform.translation
    return {"per_call_s": median(times, number), "translation": [tr.x, tr.y, tr.z]}


def chain10_tv(repeats, data_path):
    import rospy
    import tf2_py

    with open(data_path) as f:
        data = json.load(f)
    buf = tf2_py.BufferCore(rospy.Duration(1e6))
    for e in data["edges"]:
        for ns, t, q in zip(e["ns"], e["translation"], e["quat"], strict=True):
            buf.set_transform(_msg(e["frm"], e["to"], t, q, ns), "bench")
    stamps = [rospy.Time(0, ns) for ns in data["query_ns"]]
    n = len(stamps)
    state = {"i": 0}

    def one():
        i = state["i"]
        state["i"] = (i + 1) % n
        buf.lookup_transform_core("f0", "f10", stamps[i])

    number = 2000
    single = median(timeit.repeat(one, number=number, repeat=repeats), number)

    def loop():
        for s in stamps:
            buf.lookup_transform_core("f0", "f10", s)

    all_times = median(timeit.repeat(loop, number=1, repeat=max(1, repeats // 3)), 1)
    check = []
    for s in stamps[:5]:
        tr = buf.lookup_transform_core("f0", "f10", s).transform.translation
        check.append([tr.x, tr.y, tr.z])
    return {"per_call_s": single, "all_times_s": all_times, "n_times": n, "first": check}


def tree1000(repeats, data_path):
    import time

    import rospy
    import tf2_py

    with open(data_path) as f:
        data = json.load(f)
    parents, trans = data["parents"], data["translations"]
    pairs = data["pairs"]
    t0 = time.perf_counter()
    buf = tf2_py.BufferCore(rospy.Duration(10.0))
    for i, p in enumerate(parents, start=1):
        buf.set_transform_static(_msg(f"n{p}", f"n{i}", trans[i - 1], (0.0, 0.0, 0.0, 1.0)),
                                 "bench")
    buf.lookup_transform_core("n0", f"n{len(parents)}", rospy.Time(0))
    build_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for a, b in pairs:
        buf.lookup_transform_core(f"n{a}", f"n{b}", rospy.Time(0))
    cold = (time.perf_counter() - t0) / len(pairs)  # tf2 has no cache: every query walks
    a, b = pairs[0]
    warm = median(timeit.repeat(
        lambda: buf.lookup_transform_core(f"n{a}", f"n{b}", rospy.Time(0)),
        number=2000, repeat=repeats), 2000)
    return {"build_first_s": build_first, "cold_s": cold, "warm_s": warm}


if __name__ == "__main__":
    case, repeats = sys.argv[1], int(sys.argv[2])
    data = sys.argv[3] if len(sys.argv) > 3 else None
    cases = {"chain10": chain10, "chain10_tv": chain10_tv, "tree1000": tree1000}
    print(json.dumps(cases[case](repeats, data)))
