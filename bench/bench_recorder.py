"""Benchmark: the bag recorder at 1 kHz (``make bench-dds``): messages lost, CPU share.

A talker process publishes nav_msgs/Odometry at 1 kHz (busy-waiting for its
schedule, as a fast driver would) for ``--seconds``; this process records
them with :class:`twomr_sim.ros.recorder.BagRecorder` and reports how many
arrived and how much CPU the recorder used.  Moved here from the test suite:
on a busy 2-core machine a zero-loss count at 1 kHz is a speed figure, not a
property the tests can hold.
"""

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "58")

TALKER = """
import sys, time, rclpy
from nav_msgs.msg import Odometry
n_msgs = int(sys.argv[1])
rclpy.init()
n = rclpy.create_node('talker_1khz')
p = n.create_publisher(Odometry, '/odom', 10)
t0 = time.time()
while p.get_subscription_count() == 0 and time.time() - t0 < 30:
    time.sleep(0.01)
time.sleep(1.0)
m = Odometry()
start = time.perf_counter()
for k in range(n_msgs):
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(k * 1000000, 10**9)
    p.publish(m)
    due = start + (k + 1) * 0.001
    while time.perf_counter() < due:
        pass
time.sleep(1.0)
print('sent', n_msgs, 'in', round(time.perf_counter() - start, 3), 's')
"""


def measure(seconds: float = 60.0) -> dict:
    """Record a 1-kHz Odometry talker for ``seconds``; return a bench/run_all.py section."""
    from twomr_sim.ros.recorder import BagRecorder
    from twomr_sim.ros.session import private_node
    n = int(seconds * 1000)
    talker = subprocess.Popen([sys.executable, "-c", TALKER, str(n)], stdout=subprocess.PIPE,
                              text=True)
    with tempfile.TemporaryDirectory() as tmp, private_node("twomr_bench_rec") as (ctx, node):
        from rclpy.executors import SingleThreadedExecutor
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        rec = BagRecorder(node, Path(tmp) / "bag", [("/odom", "nav_msgs/msg/Odometry")])
        cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        while talker.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 2.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        cpu1, wall1 = resource.getrusage(resource.RUSAGE_SELF), time.monotonic()
        rec.close()
        ex.shutdown()
    got = rec.counts["/odom"]
    cpu = (cpu1.ru_utime + cpu1.ru_stime) - (cpu0.ru_utime + cpu0.ru_stime)
    share = 100 * cpu / (wall1 - wall0)
    sent = talker.stdout.read().strip()
    table = [["case", "sent", "recorded", "lost", "recorder CPU [% of one core]"],
             [f"nav_msgs/Odometry at 1 kHz for {seconds:g} s", str(n), str(got), str(n - got),
              f"{share:.0f}"]]
    return {"title": "Bag recorder at 1 kHz", "table": table,
            "goals": [{"goal": "no message lost", "value": f"{n - got} lost",
                       "met": got == n}],
            "notes": [f"talker: {sent}; CPU over {wall1 - wall0:.1f} s of wall time, "
                      "including the 2 s drain after the talker ends"],
            "raw": {"sent": n, "recorded": got, "cpu_share_pct": share}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="talker duration [s]")
    args = ap.parse_args(argv)
    from sections import print_section
    print_section(measure(args.seconds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
