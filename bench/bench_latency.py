"""Benchmark: controller_node's compute time and end-to-end latency beside a bare echo.

Goal (the project's speed goal): the end-to-end latency p50 from publishing an
odometry message to receiving controller_node's voltages at most 1.3x that of a
bare echo node (the same two message types, only the conversion).  Both run at
once as separate processes on their own topics, and this process pings them in
alternation at ``--rate`` (real time, stamps from the wall clock), so a slow
moment of the machine hits both alike.  The controller is the real node with
the paper's parameters (event mode, state topics on).  Compute time per update
is the control law alone (``update`` of the paper's AISMC over the paper run's
inputs), timed in this process.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(BENCH))
BIN = Path(sys.executable).parent

import waiting  # noqa: E402  (bench/, on the path above)


def percentile(values, q: float) -> float:
    """The ``q``-quantile (0..1) of ``values``, nearest rank."""
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(round(q * (len(s) - 1)))))]


def compute_times(n: int = 20000) -> list:
    """Seconds per ``update`` of the paper's AISMC over the paper run's inputs (at most ``n``)."""
    from twomr_control.parameters.config import load_scenario
    from twomr_control.laws.controllers import make_controller
    from twomr_sim.engine.simulator import simulate
    sc = load_scenario(ROOT / "config" / "paper_uturn.yaml")
    run = simulate(sc)
    ctrl = make_controller(dict(sc.controller))
    T = sc.plant["step_period"]
    zs = list(zip(run["vx"], run["vy"], run["w"]))[:n]
    zds = list(zip(run["vx_d"], run["vy_d"], run["w_d"]))[:n]
    out = []
    clock = time.perf_counter
    for z, z_d in zip(zs, zds):
        t0 = clock()
        ctrl.update(z, z_d, T)
        out.append(clock() - t0)
    return out


def ping(samples: int, blocks: int, rate: float) -> dict:
    """Round-trip latencies [s] of controller_node and of the bare echo, interleaved."""
    import bench_lockstep
    from twomr_sim.ros.session import private_node
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import Float64MultiArray
    procs = [subprocess.Popen([str(BIN / "controller_node"), "--ros-args", "--params-file",
                               str(ROOT / "config" / "paper_uturn.yaml")],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL),
             subprocess.Popen([sys.executable, "-c", bench_lockstep.ECHO, "--ros-args",
                               "-r", "odom:=echo_odom", "-r", "wheel_voltages:=echo_voltages"])]
    try:
        with private_node("bench_latency_probe") as (ctx, node):
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(node)
            got = {"controller": [], "echo": []}
            zero = {"controller": 0, "echo": 0}      # 0-V answers: a holding controller
            clock = time.perf_counter

            def on_volts(m, name):
                got[name].append(clock())
                zero[name] += not any(m.data)

            targets = {}
            for name, odom, volts in (("controller", "odom", "wheel_voltages"),
                                      ("echo", "echo_odom", "echo_voltages")):
                pub = node.create_publisher(Odometry, odom, 10)
                node.create_subscription(Float64MultiArray, volts,
                                         lambda m, name=name: on_volts(m, name), 10)
                targets[name] = (pub, volts)
            cmd = node.create_publisher(Twist, "cmd_vel", 10)
            ref = Twist()
            ref.linear.x = 0.05
            node.create_timer(0.05, lambda: cmd.publish(ref))
            waiting.wait_until(ex, {
                f"{name}'s odometry matched and its voltages published": (
                    lambda pub=pub, volts=volts: bool(pub.get_subscription_count() and
                                                      node.count_publishers(volts)))
                for name, (pub, volts) in targets.items()})
            for _ in range(20):
                ex.spin_once(timeout_sec=0.05)
            lat = {"controller": [], "echo": []}
            lost = {"controller": 0, "echo": 0}
            msg = Odometry()
            warmup = 100
            period = 1.0 / rate
            due = clock()
            for i in range(2 * (samples * blocks + warmup)):
                name = "controller" if i % 2 == 0 else "echo"
                pub = targets[name][0]
                due += period / 2
                while clock() < due:
                    ex.spin_once(timeout_sec=max(0.0, due - clock()))
                before = len(got[name])
                msg.header.stamp = node.get_clock().now().to_msg()
                msg.twist.twist.linear.x = 0.05
                t0 = clock()
                pub.publish(msg)
                end = t0 + 0.2
                while len(got[name]) == before and clock() < end:
                    ex.spin_once(timeout_sec=0.01)
                if i < 2 * warmup:
                    continue
                if len(got[name]) == before:
                    lost[name] += 1
                else:
                    lat[name].append(got[name][before] - t0)
            return {"latency": lat, "lost": lost, "zero_answers": zero}
    finally:
        waiting.stop(procs)


def measure(samples: int = 2000, blocks: int = 3, rate: float = 200.0) -> dict:
    """Run both measurements; return a bench/run_all.py section."""
    comp = compute_times()
    res = ping(samples, blocks, rate)
    us = 1e6
    table = [["case", "p50 [us]", "p99 [us]", "samples", "lost"],
             ["control law alone: AISMC update (this process)",
              f"{percentile(comp, 0.5) * us:.1f}", f"{percentile(comp, 0.99) * us:.1f}",
              str(len(comp)), ""]]
    p50 = {}
    for name, label in (("echo", "bare echo node: Odometry in, Float64MultiArray out"),
                        ("controller", "controller_node: odometry to wheel_voltages")):
        lat = res["latency"][name]
        p50[name] = percentile(lat, 0.5)
        table.append([label, f"{p50[name] * us:.0f}", f"{percentile(lat, 0.99) * us:.0f}",
                      str(len(lat)), str(res["lost"][name])])
    ratio = p50["controller"] / p50["echo"]
    goals = [{"goal": "controller_node end-to-end p50 <= 1.3x the bare echo's",
              "value": f"{ratio:.2f}x", "met": ratio <= 1.3}]
    notes = [f"controller_node answered {res['zero_answers']['controller']} pings with 0 V "
             "(holding: during start-up, before the first cmd_vel); the rest were "
             "control-law outputs",
             f"pings at {rate:g} Hz alternating between the two nodes, {samples * blocks} "
             "each after 100 warm-up pings; latency = publish to the probe's callback "
             "(one DDS hop each way plus the node's work)"]
    return {"title": "Controller node latency beside a bare echo", "table": table,
            "goals": goals, "notes": notes,
            "raw": {"compute_us": [percentile(comp, q) * us for q in (0.5, 0.99)],
                    "p50_us": {k: v * us for k, v in p50.items()}, "lost": res["lost"]}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=2000, help="pings per node and block")
    ap.add_argument("--blocks", type=int, default=3)
    ap.add_argument("--rate", type=float, default=200.0, help="pings per second per node")
    args = ap.parse_args(argv)
    import os
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", "79")
    from sections import print_section
    print_section(measure(args.samples, args.blocks, args.rate))
    return 0


if __name__ == "__main__":
    sys.exit(main())
