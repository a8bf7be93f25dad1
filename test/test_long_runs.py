"""Long runs: the paper's run in real time with 10% odometry lost, and a lockstep soak.

Both are slow.  The soak runs TWOMR_SOAK_MINUTES simulated minutes (1.5 by default,
which CI runs within its 30 minutes: the controller's extremes since start cover
every step, and 1.5 minutes already gave the hour's; 10 or 60 for longer).
"""

import json
import math
import os
import random
import subprocess
import time

import numpy as np
import pytest

from twomr_control.reference.trajectory import PAPER_UTURN, Profile, integrate_path

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, child_processes, next_domain, node_children, ros_env, ros_node,
                         service_answer, start_node, stop_bringup)

pytestmark = [pytest.mark.dds, pytest.mark.slow]
LOSS = float(os.environ.get("TWOMR_TEST_LOSS", "0.10"))
rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402


def test_paper_run_in_real_time_with_10_percent_odometry_lost(tmp_path):
    """A lossy relay between plant and controller drops 10% of odometry at random."""
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG, ["-r", "odom:=odom_raw"])
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    rng = random.Random(7)
    raw, passed, cmd = [], [0, 0], []
    traj = None
    try:
        with ros_node(d, "lossy_relay") as (node, spin):
            out = node.create_publisher(Odometry, "odom", 10)

            def relay(m):
                raw.append((time.monotonic(), m.pose.pose.position.x,
                            m.pose.pose.position.y))
                passed[1] += 1
                if rng.random() >= LOSS:
                    passed[0] += 1
                    out.publish(m)
            node.create_subscription(Odometry, "odom_raw", relay, 10)
            node.create_subscription(
                Twist, "cmd_vel",
                lambda m: cmd.append((time.monotonic(), m.linear.x, m.angular.z)), 10)
            assert spin(20.0, until=lambda: len(raw) > 10 and out.get_subscription_count())
            spin(1.0)
            # the profile starts when cmd_vel has a subscriber: start it last
            traj = start_node("trajectory_node", d, tmp_path, PAPER_CONFIG)
            assert spin(30.0, until=lambda: any(c[1] != 0.0 for c in cmd))
            t0 = next(t for t, vx, _ in cmd if vx != 0.0)
            assert spin(70.0, until=lambda: cmd[-1][1] == 0.0 and cmd[-1][0] > t0 + 40)
            t_end = next(t for t, vx, _ in cmd if t > t0 + 40 and vx == 0.0)
            spin(0.5)
    finally:
        for p in (plant, traj, ctrl):
            if p is not None:
                p.stop()
    ts = np.array([r[0] for r in raw])
    i = int(np.searchsorted(ts, t_end))
    x, y = raw[i][1], raw[i][2]
    _, xs, ys, _ = integrate_path(Profile(PAPER_UTURN, 50.0), 50.0, 0.001)
    dist = math.hypot(x - xs[-1], y - ys[-1])
    loss = 1 - passed[0] / passed[1]
    print(f"real time, {100 * loss:.1f}% of {passed[1]} odometry messages dropped: AISMC "
          f"ends {100 * dist:.2f} cm from the ideal end ({t_end - t0:.2f} s profile)")
    assert 0.08 < loss < 0.12
    # Measured here: 0.7 cm in one run, 10.4 cm in another, 47 cm in a CI run on a
    # slow day (0.8 cm without loss). In real time on this 2-core machine the plant
    # misses tick deadlines (it reports them) and the controller's odometry watchdog
    # fires now and then (0 V until odometry is back); with drops on top the result
    # varies from run to run. twomr_msgs_docs/reliability.md states this; the test
    # holds what is robust: the loop keeps driving the whole U-turn (out to 0.81 m from
    # the start in the ideal path, and back to 0.10 m from it) and ends near its end.
    reach = max(math.hypot(px - raw[0][1], py - raw[0][2]) for _, px, py in raw)
    assert reach > 0.6, f"the robot got only {reach:.2f} m from its start"
    assert dist <= 0.60, f"{100 * dist:.2f} cm from the ideal end with {100 * loss:.0f}% loss"


def _rss_kb(pid):
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def _extremes(msg):
    """The controller's status in a /diagnostics message as a dict, or None."""
    for st in msg.status:
        if st.name.endswith(": controller"):
            return {kv.key: kv.value for kv in st.values}
    return None


def test_lockstep_soak(tmp_path):
    """Memory, the adaptive gain and the integral term over a long lockstep run.

    Every step counts: the controller's /diagnostics report the extremes of a_hat and
    of the integral term since start (twomr_control.laws.extremes), so this test listens at
    1 Hz instead of to every 200-Hz state message (which cost a third of the run).
    """
    minutes = float(os.environ.get("TWOMR_SOAK_MINUTES", "1.5"))
    d = next_domain()
    params = tmp_path / "soak.yaml"
    params.write_text(PAPER_CONFIG.read_text().replace("    duration: 50.0",
                                                       "    duration: 50.0\n    loop: true"))
    b = subprocess.Popen([str(BIN / "twomr"), "bringup", "--lockstep", "--params",
                          str(params), "--duration", str(60.0 * minutes)], env=ros_env(d),
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    last = {}
    rss = {}
    try:
        with ros_node(d) as (node, spin):
            def diag(m):
                ex = _extremes(m)
                if ex is not None:
                    last.update(ex, t=m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec)
            node.create_subscription(DiagnosticArray, "/diagnostics", diag, 10)
            # one simulated minute of warm-up: ~30 s of wall time here
            if not spin(120.0, until=lambda: last.get("t", 0.0) > 60.0):
                stop_bringup(b)
                pytest.fail("the soak did not get going: " + b.stderr.read()[-3000:])
            kids = node_children(b.pid)
            assert len(kids) == 3, f"bring-up's node processes: {child_processes(b.pid)}"
            rss["warm"] = {n: _rss_kb(p) for n, p in kids.items()}
            end = 60.0 * minutes
            assert spin(60.0 * minutes + 120.0, until=lambda: last["t"] >= end - 1.5)
            rss["end"] = {n: _rss_kb(p) for n, p in kids.items()}
            # every node still answers parameter requests
            for name in kids:
                client = AsyncParameterClient(node, f"/{name}")
                assert spin(10.0, until=client.services_are_ready), name
                service_answer(spin, lambda: client.get_parameters(["use_sim_time"]), name)
    finally:
        stop_bringup(b)
    growth = {n: (rss["end"][n] - rss["warm"][n]) / 1024 for n in rss["end"]}
    lo, hi, term = (np.array(json.loads(last[k]))
                    for k in ("gain_min", "gain_max", "integral_term_max"))
    integ = term / np.array([4.0, 4.0, 8.0])          # |int e| = |sigma - e| / rho
    steps = int(last["steps"])
    print(f"soak {minutes:g} sim min: RSS growth after warm-up [MB] "
          + ", ".join(f"{n} {g:+.2f}" for n, g in growth.items())
          + f"; a_hat in [{lo.round(2).tolist()}, {hi.round(2).tolist()}]; |int e| max "
          f"{integ.round(4).tolist()} over {steps} steps")
    assert steps >= 0.99 * last["t"] / 0.005 - 1, (steps, last["t"])   # it controlled throughout
    assert all(g < 5.0 for g in growth.values()), growth
    assert np.all(hi <= np.array([5.0, 5.0, 60.0]) + 1e-12) and np.all(lo >= 0.1 - 1e-12)
    assert np.abs(integ).max() < 1.0          # the integral does not drift
