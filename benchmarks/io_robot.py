"""gsv.io robot readers against their peers, measured in the same run.

- panda (example-robot-data): forward kinematics of every link at 1 000 joint configurations
  (recorded at 1 000 times, one batch query per link) vs pinocchio's forwardKinematics +
  updateFramePlacements in a Python loop; one FK query (base -> hand at one time) vs one
  pinocchio call;
- a 1-hour 100 Hz bag of 10 dynamic frames (360 000 TFMessages of 10 transforms, rosbag1):
  read_rosbag's load time and peak Python memory (tracemalloc) vs rosbags alone opening the bag
  and deserializing every message.

Run: ``.venv/bin/python benchmarks/io_robot.py [--minutes M]`` (``--minutes`` shortens the bag;
default 60). Times are the best of several repeats (timeit); the bag rows run once each (a
load takes seconds). Prints Markdown tables and writes benchmarks/results/io_robot.json (layout
in record.py).
"""

from __future__ import annotations

import argparse
import math
import sys
import sysconfig
import tempfile
import time
import timeit
import tracemalloc
from pathlib import Path

import numpy as np

import gsv
import gsv.io

sys.path.insert(0, str(Path(__file__).resolve().parent))
import record  # benchmarks/record.py, beside this script

REPEATS = 5
SETUP = ["panda from example-robot-data", f"best of {REPEATS} repeats",
         "the bag's load times best of 2, its memory from one traced load"]


def best(fn, number: int, repeats: int = REPEATS) -> float:
    return min(timeit.repeat(fn, number=number, repeat=repeats)) / number


def fmt(seconds: float) -> str:
    for unit, scale in (("s", 1.0), ("ms", 1e-3), ("us", 1e-6)):
        if seconds >= scale:
            return f"{seconds / scale:.3g} {unit}"
    return f"{seconds / 1e-9:.3g} ns"


def table(title: str, rows: list[tuple[str, float, float]]) -> None:
    """rows: (case, gsv seconds, peer seconds)."""
    print(f"\n### {title}\n")
    print("| case | gsv | peer | peer / gsv |")
    print("| --- | ---: | ---: | ---: |")
    for name, g, p in rows:
        print(f"| {name} | {fmt(g)} | {fmt(p)} | {p / g:.2f}x |")


def panda_rows() -> tuple[list[tuple[str, float, float]], float]:
    """(case, gsv seconds, pinocchio seconds) per row, and the largest difference from
    pinocchio's link poses."""
    import pinocchio as pin

    site = Path(sysconfig.get_paths()["purelib"])
    path = site / "cmeel.prefix/share/example-robot-data/robots/panda_description/urdf/panda.urdf"
    model = pin.buildModelFromUrdf(str(path))
    data = model.createData()
    robot = gsv.io.read_urdf(path)
    n = 1000
    rng = np.random.default_rng(0)
    q = {}
    for name in robot.joint_names:
        lim = robot.limits[name]
        q[name] = rng.uniform(lim.lower, lim.upper, n)
    times = np.arange(n, dtype=float)
    robot.set_joint_positions(times, q)
    links = [ln for ln in robot.links if ln != robot.root]
    qs = np.zeros((n, model.nq))
    for jid in range(1, model.njoints):
        name = model.names[jid]
        leader = robot.mimic_joints.get(name)
        v = q[name] if leader is None else leader.multiplier * q[leader.joint] + leader.offset
        qs[:, model.joints[jid].idx_q] = v

    def gsv_batch():
        return [robot.gsv.relationship(robot.root, ln, t=times) for ln in links]

    def gsv_tree():
        return robot.link_poses(times)

    def gsv_fk():
        return robot.forward_kinematics(q)

    def pin_loop():
        for k in range(n):
            pin.forwardKinematics(model, data, qs[k])
            pin.updateFramePlacements(model, data)

    def gsv_record_and_batch():
        r = gsv.io.read_urdf(path)
        r.set_joint_positions(times, q)
        return [r.gsv.relationship(r.root, ln, t=times) for ln in links]

    # agreement, so the rows compare the same numbers
    got = gsv_batch()
    pin.forwardKinematics(model, data, qs[-1])
    pin.updateFramePlacements(model, data)
    err = max(float(np.max(np.abs(got[i].as_matrix()[-1]
                                  - data.oMf[model.getFrameId(ln)].homogeneous)))
              for i, ln in enumerate(links))
    hand = "panda_hand"
    t0 = float(times[500])

    def gsv_one():
        return robot.gsv.relationship(robot.root, hand, t=t0)

    def pin_one():
        pin.forwardKinematics(model, data, qs[500])
        pin.updateFramePlacements(model, data)

    rows = [
        (f"FK of {len(links)} links at {n} configurations: Robot.forward_kinematics(q)",
         best(gsv_fk, 5), best(pin_loop, 3)),
        ("  the same from the recorded joint state variables: Robot.link_poses(t)",
         best(gsv_tree, 3), best(pin_loop, 3)),
        (f"  the same as {len(links)} relationship() batch queries", best(gsv_batch, 3),
         best(pin_loop, 3)),
        ("  the same, including read_urdf + set_joint_positions", best(gsv_record_and_batch, 3),
         best(pin_loop, 3)),
        ("one FK query (panda_link0 -> panda_hand, one time)", best(gsv_one, 2000),
         best(pin_one, 2000)),
    ]
    table(f"panda forward kinematics (max |gsv - pinocchio| = {err:.1e})", rows)
    return rows, err


def write_bag(path: Path, minutes: float) -> int:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                   "tf2_msgs/msg/TFMessage"))
    T = ts.types
    n = int(minutes * 60 * 100)
    frames = [("base", "f0")] + [(f"f{i}", f"f{i + 1}") for i in range(9)]
    with Writer(path) as w:
        conn = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        for k in range(n):
            ns = k * 10_000_000
            stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
            a = 0.001 * k
            c, s = math.cos(a / 2), math.sin(a / 2)
            msgs = [T["geometry_msgs/msg/TransformStamped"](
                header=T["std_msgs/msg/Header"](seq=k, stamp=stamp, frame_id=p),
                child_frame_id=ch,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](0.1 * i, math.sin(a), 0.0),
                    rotation=T["geometry_msgs/msg/Quaternion"](0.0, 0.0, s, c)))
                for i, (p, ch) in enumerate(frames)]
            data = ts.serialize_ros1(T["tf2_msgs/msg/TFMessage"](transforms=msgs),
                                     "tf2_msgs/msg/TFMessage")
            w.write(conn, ns + 1, data)
    return n


def rosbags_alone(path: Path) -> int:
    from rosbags.highlevel import AnyReader

    count = 0
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages(connections=reader.connections):
            msg = reader.deserialize(raw, conn.msgtype)
            count += len(msg.transforms)
    return count


def measured(fn, *args):
    tracemalloc.start()
    t = time.perf_counter()
    out = fn(*args)
    dt = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return out, dt, peak


def bag_rows(minutes: float) -> dict[str, float]:
    """Load time (s) and peak Python memory (B) of read_rosbag and of rosbags alone."""
    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / "tf.bag"
        t = time.perf_counter()
        n = write_bag(path, minutes)
        written = time.perf_counter() - t
        size = path.stat().st_size
        # untraced timings (tracemalloc slows allocation-heavy code), best of 2
        g_time = min(timeit.repeat(lambda: gsv.io.read_rosbag(path), number=1, repeat=2))
        r_time = min(timeit.repeat(lambda: rosbags_alone(path), number=1, repeat=2))
        g, _, g_peak = measured(gsv.io.read_rosbag, path)
        count, _, r_peak = measured(rosbags_alone, path)
        assert count == 10 * n
        q = g.relationship("base", "f9", t=np.linspace(0, (n - 1) * 0.01, 100_000))
        assert q.shape == (100_000,)
    print(f"\n### {minutes:g}-minute 100 Hz bag, 10 frames ({n} TFMessages, {10 * n} "
          f"transforms, {size / 1e6:.0f} MB rosbag1; written in {written:.0f} s)\n")
    print("| case | gsv read_rosbag | rosbags alone | rosbags / gsv |")
    print("| --- | ---: | ---: | ---: |")
    print(f"| load time | {fmt(g_time)} | {fmt(r_time)} | {r_time / g_time:.2f}x |")
    print(f"| peak Python memory (tracemalloc) | {g_peak / 1e6:.0f} MB | {r_peak / 1e6:.0f} MB "
          f"| {r_peak / g_peak:.2f}x |")
    return {"minutes": minutes, "transforms": 10 * n, "load_gsv": g_time, "load_rosbags": r_time,
            "peak_gsv": g_peak, "peak_rosbags": r_peak}


PANDA_CASES = [  # (what the case of panda_rows()'s row says, the docs' case, the peer)
    ("Robot.forward_kinematics(q)",
     "panda FK, 12 links × 1000 configurations: `Robot.forward_kinematics(q)`",
     "pinocchio loop"),
    ("Robot.link_poses(t)",
     "the same from the recorded joint state variables: `Robot.link_poses(t)`",
     "pinocchio loop"),
    ("relationship() batch queries", "the same as 12 `relationship()` batch queries",
     "pinocchio loop"),
    ("read_urdf + set_joint_positions",
     "the same, including `read_urdf` + `set_joint_positions`", "pinocchio loop"),
    ("one FK query", "panda, one FK query (`panda_link0` → `panda_hand`)", "pinocchio"),
]


def results(panda: list[tuple[str, float, float]], difference: float,
            bag: dict[str, float] | None, *, started: str | None, bag_note: str = "",
            **fields: object) -> dict[str, object]:
    """The content of io_robot.json: panda_rows()'s rows and difference, bag_rows()'s
    numbers (None: the bag was skipped)."""
    rows = []
    for (case, ours, theirs), (says, name, peer) in zip(panda, PANDA_CASES, strict=True):
        if says not in case:
            raise ValueError(f"panda row {case!r} is not the one PANDA_CASES expects ({says})")
        rows.append(record.row(name, [("", ours, "s")], [(peer, theirs, "s")]))
    if bag is not None:
        transforms = f"{bag['transforms'] / 1e6:.1f} M transforms"
        rows += [
            record.row(f"{bag['minutes']:g}-minute 100 Hz bag (10 frames, {transforms}): load",
                       [("`read_rosbag`", bag["load_gsv"], "s")],
                       [("rosbags alone", bag["load_rosbags"], "s")], note=bag_note),
            record.row("the same bag: peak Python memory (tracemalloc)",
                       [("`read_rosbag`", bag["peak_gsv"], "B")],
                       [("rosbags alone", bag["peak_rosbags"], "B")]),
        ]
    checks = [record.check("pinocchio", difference, "", "link poses, 4×4 matrix entries")]
    return record.results("io_robot", rows, started=started, checks=checks, **fields)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="bag length (default 60)")
    ap.add_argument("--skip-bag", action="store_true", help="only the panda rows")
    args = ap.parse_args()
    started = record.now()
    panda, err = panda_rows()
    bag = None if args.skip_bag else bag_rows(args.minutes)
    record.write(results(panda, err, bag, started=started, finished=record.now(),
                         machine=record.machine("pin", "rosbags"),
                         setup=SETUP))


if __name__ == "__main__":
    main()
