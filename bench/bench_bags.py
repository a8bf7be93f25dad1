"""Benchmark: ``twomr report`` of long bags (``bench/run_all.py --only bags``).

Goal: the report of a one-hour real-time bag with every topic
recorded in at most 2 minutes and 1 GB of memory.  The bag is synthetic but
shaped as ``twomr bringup --record`` plus ``/tf`` and ``joint_states`` writes
it: 16 topics, 15 of them at 200 Hz (odometry, ground truth, cmd_vel, the
controller's eight state topics and its status, joint states, /tf, the wheel
commands, /clock) and /diagnostics at 1 Hz, mcap storage, each message a
real serialized message of its type whose stamps are advanced step by step.
Measured in one run: writing the bag, then ``twomr report`` on it in a new
process (wall time and peak resident memory), and for comparison the
message-object reader (``load_messages``, what the report used before) on a
bag of ``--compare-minutes``.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import resource  # noqa: F401  (the children's)
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RATE = 200          # [Hz]


def _templates():
    """``[(topic, type, cdr bytes, stamped)]``: one serialized message per topic."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    st = get_typestore(Stores.ROS2_JAZZY)
    T = st.types
    time0 = T["builtin_interfaces/msg/Time"](sec=0, nanosec=0)

    def header(frame):
        return T["std_msgs/msg/Header"](stamp=time0, frame_id=frame)

    def v3(a, b, c):
        return T["geometry_msgs/msg/Vector3"](x=a, y=b, z=c)

    def twist(a, b, c):
        return T["geometry_msgs/msg/Twist"](linear=v3(a, b, 0.0), angular=v3(0.0, 0.0, c))

    def odom(frame):
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=0.3, y=0.1, z=0.0),
            orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.1, w=0.995))
        return T["nav_msgs/msg/Odometry"](
            header=header("odom"), child_frame_id=frame,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose,
                                                           covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(0.2, 0.0, 0.1),
                                                             covariance=np.zeros(36)))

    def status(name, values):
        kv = [T["diagnostic_msgs/msg/KeyValue"](key=k, value=v) for k, v in values]
        s = T["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name=name,
                                                      message="ok", hardware_id="twomr",
                                                      values=kv)
        return T["diagnostic_msgs/msg/DiagnosticArray"](header=header(""), status=[s])

    ts = T["geometry_msgs/msg/TwistStamped"]
    vs = T["geometry_msgs/msg/Vector3Stamped"]
    tf = T["geometry_msgs/msg/TransformStamped"](
        header=header("odom"), child_frame_id="base_link",
        transform=T["geometry_msgs/msg/Transform"](
            translation=v3(0.3, 0.1, 0.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.1, w=0.995)))
    msgs = [
        ("/odom", "nav_msgs/msg/Odometry", odom("base_link"), True),
        ("/ground_truth/odom", "nav_msgs/msg/Odometry", odom("base_link_true"), True),
        ("/cmd_vel", "geometry_msgs/msg/TwistStamped",
         ts(header=header(""), twist=twist(0.2, 0.0, 0.1)), True),
        *[(f"/controller_node/{k}", "geometry_msgs/msg/TwistStamped",
           ts(header=header("base_link"), twist=twist(0.01, 0.0, 0.02)), True)
          for k in ("reference", "error", "sigma")],
        ("/controller_node/gain", "geometry_msgs/msg/AccelStamped",
         T["geometry_msgs/msg/AccelStamped"](header=header("base_link"),
                                             accel=T["geometry_msgs/msg/Accel"](
                                                 linear=v3(1.0, 1.0, 0.0),
                                                 angular=v3(0.0, 0.0, 5.0))), True),
        *[(f"/controller_node/{k}", "geometry_msgs/msg/Vector3Stamped",
           vs(header=header("base_link"), vector=v3(1.0, 2.0, 3.0)), True)
          for k in ("u", "u_eq", "u_sw")],
        ("/controller_node/status", "diagnostic_msgs/msg/DiagnosticArray",
         status("controller_node", [("controller", "aismc"), ("state", "running")]), True),
        ("/joint_states", "sensor_msgs/msg/JointState",
         T["sensor_msgs/msg/JointState"](header=header(""), name=["w1", "w2", "w3"],
                                         position=np.zeros(3), velocity=np.ones(3),
                                         effort=np.zeros(0)), True),
        ("/tf", "tf2_msgs/msg/TFMessage", T["tf2_msgs/msg/TFMessage"](transforms=[tf]), False),
        ("/wheel_voltages", "std_msgs/msg/Float64MultiArray",
         T["std_msgs/msg/Float64MultiArray"](layout=T["std_msgs/msg/MultiArrayLayout"](
             dim=[], data_offset=0), data=np.array([1.0, 2.0, 3.0])), False),
        ("/clock", "rosgraph_msgs/msg/Clock", T["rosgraph_msgs/msg/Clock"](clock=time0), True),
    ]
    out = [(topic, typ, bytes(st.serialize_cdr(m, typ)), stamped)
           for topic, typ, m, stamped in msgs]
    diag = ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray",
            bytes(st.serialize_cdr(status("plant_node", [("rate", "200")]),
                                   "diagnostic_msgs/msg/DiagnosticArray")), True)
    return st, out, diag


def write_bag(path: Path, minutes: float, zstd: bool = False) -> int:
    """Write the synthetic bag (``zstd``: its chunks compressed); return its message count."""
    from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
    st, topics, diag = _templates()
    stamp = struct.Struct("<iI")
    n_steps = int(minutes * 60 * RATE)
    count = 0
    w = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    if zstd:
        w.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
    with w:
        conns = [(w.add_connection(t, typ, typestore=st), bytearray(raw), stamped)
                 for t, typ, raw, stamped in topics]
        dconn = w.add_connection(diag[0], diag[1], typestore=st)
        draw = bytearray(diag[2])
        for k in range(n_steps):
            t_ns = 1_000_000_000 + k * (1_000_000_000 // RATE)
            sec, nsec = divmod(t_ns, 1_000_000_000)
            for conn, raw, stamped in conns:
                if stamped:
                    stamp.pack_into(raw, 4, sec, nsec)
                w.write(conn, t_ns + 100_000, bytes(raw))
            count += len(conns)
            if k % RATE == 0:
                stamp.pack_into(draw, 4, sec, nsec)
                w.write(dconn, t_ns + 100_000, bytes(draw))
                count += 1
    return count


def _child(code: str) -> tuple:
    """Run ``code`` in a new Python; return ``(wall [s], its peak RSS [MB], stdout)``."""
    wrapped = ("import resource, sys\ntry:\n" + "".join(f"    {line}\n" for line in
                                                        code.split("; "))
               + "finally:\n    print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF)"
               ".ru_maxrss, file=sys.stderr)\n")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", wrapped], capture_output=True, text=True,
                       cwd=ROOT)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"bench child failed ({r.returncode}): {r.stderr[-2000:]}")
    kb = [int(x.split()[1]) for x in r.stderr.splitlines() if x.startswith("MAXRSS")]
    return wall, kb[-1] / 1024.0, r.stdout


def measure(minutes: float = 60.0, compare_minutes: float = 5.0, quick: bool = False) -> dict:
    """Write the bags, time the report and the old reader; return the figures."""
    res = {"date": time.strftime("%Y-%m-%d %H:%M"), "minutes": minutes,
           "compare_minutes": compare_minutes,
           "machine": f"{platform.node()}, Python {platform.python_version()}"}
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        small = Path(tmp) / "small"
        res["compare_messages"] = write_bag(small, compare_minutes)
        if quick:               # the smoke test: the long bag's report only
            res["old_reader_s"] = res["old_reader_mb"] = math.nan
            res["small_report_s"] = res["small_report_mb"] = math.nan
        else:
            res["old_reader_s"], res["old_reader_mb"], _ = _child(
                "from twomr_sim.bags.reader import load_messages; "
                f"b = load_messages({str(small)!r}); print(len(b['odom']))")
            res["small_report_s"], res["small_report_mb"], _ = _child(
                "from twomr_sim.cli import main; import sys; sys.exit(main(['report', "
                f"{str(small)!r}, '--out', {str(Path(tmp) / 'rs')!r}]))")
        big = Path(tmp) / "big"
        t0 = time.perf_counter()
        res["messages"] = write_bag(big, minutes)
        res["write_s"] = time.perf_counter() - t0
        res["bag_mb"] = sum(f.stat().st_size for f in big.iterdir()) / 1e6
        print(f"wrote a {minutes:g}-min bag: {res['messages']} messages, "
              f"{res['bag_mb']:.0f} MB in {res['write_s']:.0f} s", flush=True)
        res["report_s"], res["report_mb"], _ = _child(
            "from twomr_sim.cli import main; import sys; sys.exit(main(['report', "
            f"{str(big)!r}, '--out', {str(Path(tmp) / 'rb')!r}]))")
        print(f"twomr report: {res['report_s']:.1f} s, {res['report_mb']:.0f} MB", flush=True)
    return res


def measure_compression(minutes: float = 15.0) -> dict:
    """Size and ``twomr report`` time of one bag written plain and with zstd chunks.

    The same synthetic messages both ways (twomr bringup --record --compression
    zstd compresses the chunks the same way, through rosbags); the report reads
    a compressed chunk after decompressing it, on the same column path.
    """
    res = {"minutes": minutes}
    with tempfile.TemporaryDirectory(dir="/tmp") as tmp:
        for kind in ("plain", "zstd"):
            bag = Path(tmp) / kind
            t0 = time.perf_counter()
            res[f"{kind}_messages"] = write_bag(bag, minutes, zstd=kind == "zstd")
            res[f"{kind}_write_s"] = time.perf_counter() - t0
            res[f"{kind}_mb"] = sum(f.stat().st_size for f in bag.iterdir()) / 1e6
            res[f"{kind}_report_s"], res[f"{kind}_report_mb"], _ = _child(
                "from twomr_sim.cli import main; import sys; sys.exit(main(['report', "
                f"{str(bag)!r}, '--out', {str(Path(tmp) / ('r' + kind))!r}]))")
            print(f"{minutes:g}-min bag, {kind}: {res[f'{kind}_mb']:.0f} MB, report "
                  f"{res[f'{kind}_report_s']:.1f} s", flush=True)
    return res


def section(argv=None) -> dict:
    """Run :func:`measure` and return its figures as a section of bench/run_all.py."""
    quick = bool(argv) and "--quick" in argv
    res = measure(0.05, 0.02, quick=True) if quick else measure()
    comp = measure_compression(0.05 if quick else 15.0)
    res["compression"] = comp
    m, c = res["minutes"], res["compare_minutes"]
    table = [["case", "wall [s]", "peak memory [MB]"],
             [f"{c:g}-min bag ({res['compare_messages']} messages): message objects "
              "(load_messages)", f"{res['old_reader_s']:.1f}", f"{res['old_reader_mb']:.0f}"],
             [f"{c:g}-min bag: twomr report (columns)", f"{res['small_report_s']:.1f}",
              f"{res['small_report_mb']:.0f}"],
             [f"{m:g}-min bag ({res['messages']} messages, {res['bag_mb']:.0f} MB): written",
              f"{res['write_s']:.1f}", ""],
             [f"{m:g}-min bag: twomr report (columns)", f"{res['report_s']:.1f}",
              f"{res['report_mb']:.0f}"]]
    cm = comp["minutes"]
    for kind in ("plain", "zstd"):
        table.append([f"{cm:g}-min bag, {kind} chunks ({comp[kind + '_mb']:.0f} MB): twomr "
                      "report", f"{comp[kind + '_report_s']:.1f}",
                      f"{comp[kind + '_report_mb']:.0f}"])
    goals = [{"goal": f"twomr report of a {m:g}-min bag <= 120 s",
              "value": f"{res['report_s']:.1f} s", "met": res["report_s"] <= 120.0},
             {"goal": f"twomr report of a {m:g}-min bag <= 1 GB",
              "value": f"{res['report_mb']:.0f} MB", "met": res["report_mb"] <= 1024.0}]
    return {"title": "Long bags (twomr report)", "table": table, "goals": goals, "raw": res,
            "notes": ["synthetic bag shaped as twomr bringup --record with /tf and "
                      "joint_states (16 topics, 200 Hz); peak memory = the child's max RSS",
                      "zstd: the same bag with its chunks compressed (rosbags' zstd, as "
                      "--compression zstd writes them); the synthetic messages repeat "
                      "more than a robot's, so a real bag shrinks less (a 10-s lockstep "
                      "bag of twomr bringup: 6.7 MB plain, 1.1 MB zstd, 1.5 MB lz4)"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0, help="length of the long bag [min]")
    ap.add_argument("--compare-minutes", type=float, default=5.0,
                    help="length of the bag the old reader is measured on [min]")
    args = ap.parse_args(argv)
    print(json.dumps(measure(args.minutes, args.compare_minutes), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
