"""Two hosts: the plant in one Linux network namespace, controller and trajectory in
another, joined by a veth pair.  DDS discovery is SUBNET *inside* these namespaces
(nothing leaves them: they have no other interface); the test removes them after.
"""

import os
import shutil
import subprocess
import sys
import time
import uuid

import pytest

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain

pytestmark = [pytest.mark.dds, pytest.mark.slow]

#: The test's probe, not a node under test: it leaves at once on SIGTERM (its file is
#: line-buffered; it waits at most 0.1 s at a time, so the handler runs with no odometry
#: coming), and the exit check below judges the three nodes alone. With rclpy's
#: default handlers the probe once outlived SIGTERM by more than 20 s after the cut link
#: (a CI run), while the three nodes left in time.
OBSERVER = """
import os, signal, sys, time, rclpy
from rclpy.signals import SignalHandlerOptions
from nav_msgs.msg import Odometry
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
n = rclpy.create_node('observer')
out = open(sys.argv[1], 'w', buffering=1)
last = [0.0]
def cb(m):
    now = time.monotonic()
    if now - last[0] > 0.05:
        last[0] = now
        out.write(f"{now:.3f} {m.twist.twist.linear.x:.6f}\\n")
n.create_subscription(Odometry, 'odom', cb, 10)
while True:                     # short waits: the Python handler runs between them
    rclpy.spin_once(n, timeout_sec=0.1)
"""


def _ip(*args, check=True):
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    if shutil.which("ip") is None or os.geteuid() != 0:
        pytest.skip("needs iproute2 and root to create network namespaces")
    tag = uuid.uuid4().hex[:6]
    a, b = f"twomr_a_{tag}", f"twomr_b_{tag}"
    va, vb = f"twa{tag}", f"twb{tag}"
    try:
        _ip("netns", "add", a)
        _ip("netns", "add", b)
    except subprocess.CalledProcessError as exc:
        pytest.skip(f"cannot create network namespaces here: {exc.stderr.strip()}")
    try:
        _ip("link", "add", va, "type", "veth", "peer", "name", vb)
        _ip("link", "set", va, "netns", a)
        _ip("link", "set", vb, "netns", b)
        for ns, dev, addr in ((a, va, "10.77.0.1/24"), (b, vb, "10.77.0.2/24")):
            _ip("-n", ns, "addr", "add", addr, "dev", dev)
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)
        yield {"a": a, "b": b, "dev_a": va}
    finally:
        _ip("netns", "del", a, check=False)
        _ip("netns", "del", b, check=False)


def _in_ns(ns, argv, domain, peer, log):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET",
               ROS_STATIC_PEERS=peer, PYTHONUNBUFFERED="1")
    return subprocess.Popen(["ip", "netns", "exec", ns, *argv], env=env, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT)


def _speeds(path):
    try:
        return [tuple(map(float, ln.split())) for ln in open(path) if ln.strip()]
    except FileNotFoundError:
        return []


def _wait(pred, timeout):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.1)
    return pred()


def test_closed_loop_across_two_hosts_and_a_cut_link(tmp_path, two_hosts):
    d = next_domain()
    params = tmp_path / "p.yaml"
    params.write_text(PAPER_CONFIG.read_text().replace("profile: paper_uturn",
                                                       "profile: constant").replace(
        "duration: 50.0", "duration: 1000.0"))
    ns_a, ns_b = two_hosts["a"], two_hosts["b"]
    obs_file = tmp_path / "speeds.txt"
    procs = {
        "plant": _in_ns(ns_a, [str(BIN / "plant_node"), "--ros-args", "--params-file",
                               str(params)], d, "10.77.0.2", tmp_path / "plant.log"),
        "observer": _in_ns(ns_a, [sys.executable, "-c", OBSERVER, str(obs_file)], d,
                           "10.77.0.2", tmp_path / "observer.log"),
        "trajectory": _in_ns(ns_b, [str(BIN / "trajectory_node"), "--ros-args",
                                    "--params-file", str(params)], d, "10.77.0.1",
                             tmp_path / "trajectory.log"),
        "controller": _in_ns(ns_b, [str(BIN / "controller_node"), "--ros-args",
                                    "--params-file", str(params)], d, "10.77.0.1",
                             tmp_path / "controller.log"),
    }

    def log(name):
        return (tmp_path / f"{name}.log").read_text()

    def tracking():
        s = _speeds(obs_file)
        return len(s) > 20 and all(abs(v - 0.05) < 0.005 for _, v in s[-10:])
    try:
        assert _wait(tracking, 60.0), (log("plant"), log("controller"))
        _ip("-n", ns_a, "link", "set", two_hosts["dev_a"], "down")      # cut the link
        t_cut = time.monotonic()
        assert _wait(lambda: "applying 0 V" in log("plant"), 5.0), log("plant")
        assert _wait(lambda: "odometry timed out" in log("controller"), 5.0), \
            log("controller")
        time.sleep(1.5)
        stopped = [v for t, v in _speeds(obs_file) if t > t_cut + 1.0]
        _ip("-n", ns_a, "link", "set", two_hosts["dev_a"], "up")         # restore it
        _ip("-n", ns_a, "route", "add", "224.0.0.0/4", "dev", two_hosts["dev_a"],
            check=False)
        t_back = time.monotonic()
        assert _wait(lambda: "valid again" in log("plant"), 30.0), log("plant")
        assert _wait(lambda: tracking() and _speeds(obs_file)[-1][0] > t_back + 1.0, 30.0)
    finally:
        for p in procs.values():
            p.terminate()
        killed = []
        for name, p in procs.items():
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                killed.append(name)
                p.kill()
                p.wait(10)
    assert stopped and max(abs(v) for v in stopped) < 0.01, stopped[-5:]
    assert not killed, f"{killed} did not exit within 20 s of SIGTERM: " + \
        " / ".join(log(k)[-1500:] for k in killed if k != "observer")
