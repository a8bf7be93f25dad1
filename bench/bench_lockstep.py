"""Benchmark: lockstep over DDS against the bare DDS round trip (``make bench-lockstep``).

Goal (the project's speed goal): the three nodes in lockstep at least 0.6x the rate of a
bare round trip (two rclpy processes, Odometry out, Float64MultiArray back, nothing
else) without recording, and at least 0.45x with ``--record`` of every topic, the
ratios measured in the same run.  Start-up is taken out of the lockstep figures by
running two durations and dividing the difference in steps by the difference in wall
time.  DDS stays on this machine (LOCALHOST, a domain of its own).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
sys.path.insert(0, str(ROOT / "bench"))
import waiting  # noqa: E402  (bench/, on the path above)

ECHO = r"""
import rclpy
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray
import sys
rclpy.init(args=sys.argv)
n = rclpy.create_node("bench_echo")
pub = n.create_publisher(Float64MultiArray, "wheel_voltages", 10)
out = Float64MultiArray()
def cb(m):
    out.data = [m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.angular.z]
    pub.publish(out)
n.create_subscription(Odometry, "odom", cb, 10)
from rclpy.executors import ExternalShutdownException
try:
    rclpy.spin(n)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def env(domain: int) -> dict:
    e = dict(os.environ)
    e["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    e["ROS_DOMAIN_ID"] = str(domain)
    return e


def bare_round_trips(domain: int, seconds: float) -> float:
    """Round trips per second between this process and an echo process."""
    os.environ.update(env(domain))
    from twomr_sim.ros.session import private_node
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    echo = subprocess.Popen([sys.executable, "-c", ECHO], env=env(domain))
    try:
        with private_node("bench_driver") as (ctx, node):
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            got = []
            pub = node.create_publisher(Odometry, "odom", 10)
            node.create_subscription(Float64MultiArray, "wheel_voltages",
                                     lambda m: got.append(1), 10)
            waiting.wait_until(ex, {
                "the echo subscribed to odom": lambda: pub.get_subscription_count() > 0,
                "the echo publishes wheel_voltages":
                    lambda: node.count_publishers("wheel_voltages") > 0})
            for _ in range(20):
                ex.spin_once(timeout_sec=0.05)
            msg = Odometry()
            n, t0 = 0, time.monotonic()
            while time.monotonic() - t0 < seconds:
                before = len(got)
                msg.twist.twist.linear.x = float(n)
                pub.publish(msg)
                lost = time.monotonic() + waiting.MATCH_BOUND
                while len(got) == before:
                    if time.monotonic() > lost:
                        raise RuntimeError(f"the echo did not answer message {n} within "
                                           f"{waiting.MATCH_BOUND:g} s")
                    ex.spin_once(timeout_sec=0.5)
                n += 1
            rate = n / (time.monotonic() - t0)
            return rate
    finally:
        waiting.stop([echo])


def lockstep_rate(domain: int, duration: float, record: bool) -> float:
    """Steps per wall second of a lockstep paper run, as bring-up reports it."""
    import re
    args = [str(BIN / "twomr"), "bringup", "--lockstep", "--duration", str(duration),
            "--params", str(ROOT / "config" / "paper_uturn.yaml")]
    with tempfile.TemporaryDirectory() as tmp:
        if record:
            args += ["--record", str(Path(tmp) / "bag")]
        r = subprocess.run(args, env=env(domain), capture_output=True, text=True, timeout=900)
    m = re.search(r"; (\d+) steps/s once stepping", r.stderr)
    if r.returncode != 0:
        raise RuntimeError(r.stderr[-2000:])
    # no rate when bring-up saw only the final /clock (a run shorter than its look
    # at /clock, or discovery that outlasted it: the --quick smoke test's tiny runs)
    return float(m.group(1)) if m else float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="bare round-trip window [s]")
    ap.add_argument("--duration", type=float, default=25.0, help="lockstep run [s sim]")
    ap.add_argument("--repeat", type=int, default=2, help="runs of each case")
    ap.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", 77)),
                    help="ROS_DOMAIN_ID of the runs (default: the environment's, else 77)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "lockstep_results.md"))
    args = ap.parse_args(argv)
    import statistics
    bare, plain, rec = [], [], []
    for _ in range(args.repeat):      # interleaved, so a slow minute hits every case
        bare.append(bare_round_trips(args.domain, args.seconds))
        plain.append(lockstep_rate(args.domain, args.duration, False))
        rec.append(lockstep_rate(args.domain, args.duration, True))
    b, p, r = (statistics.median(x) for x in (bare, plain, rec))
    cmd = " ".join([".venv/bin/python bench/bench_lockstep.py",
                    *(argv if argv is not None else sys.argv[1:])])
    lines = [f"# Lockstep against the bare DDS round trip ({time.strftime('%Y-%m-%d %H:%M')})",
             "", f"`{cmd}` (make bench-lockstep) on {os.cpu_count()} cores; medians of "
             f"{args.repeat} interleaved runs.", "",
             "| case | rate [1/s] | runs | ratio to bare | goal |", "|---|---|---|---|---|",
             f"| bare round trip (Odometry out, Float64MultiArray back) | {b:.0f} | "
             + ", ".join(f"{x:.0f}" for x in bare) + " | 1 | |",
             f"| lockstep paper run, no recording | {p:.0f} | "
             + ", ".join(f"{x:.0f}" for x in plain) + f" | {p / b:.2f} | 0.6 |",
             f"| lockstep paper run, --record | {r:.0f} | "
             + ", ".join(f"{x:.0f}" for x in rec) + f" | {r / b:.2f} | 0.45 |", ""]
    Path(args.out).write_text("\n".join(lines))
    print("\n".join(lines))
    return {"bare": bare, "plain": plain, "record": rec}


def section(argv=None) -> dict:
    """Run :func:`main` and return its figures as a section of bench/run_all.py."""
    import statistics
    res = main(argv)
    b, p, r = (statistics.median(res[k]) for k in ("bare", "plain", "record"))

    def row(label, key, med):
        return [label, f"{med:.0f}", ", ".join(f"{x:.0f}" for x in res[key]), f"{med / b:.2f}"]

    table = [["case", "median rate [1/s]", "runs", "ratio to bare"],
             row("bare round trip (Odometry out, Float64MultiArray back)", "bare", b),
             row("lockstep paper run, no recording", "plain", p),
             row("lockstep paper run, --record (every topic)", "record", r)]
    goals = [{"goal": "lockstep >= 0.6x bare, no recording", "value": f"{p / b:.2f}x",
              "met": p / b >= 0.6},
             {"goal": "lockstep >= 0.45x bare, with --record", "value": f"{r / b:.2f}x",
              "met": r / b >= 0.45}]
    return {"title": "Lockstep against the bare DDS round trip", "table": table, "goals": goals,
            "raw": res, "notes": ["where the time goes and what would close the gap: "
                                  "twomr_msgs_docs/lockstep.md, section Speed"]}


if __name__ == "__main__":
    main()
    sys.exit(0)
