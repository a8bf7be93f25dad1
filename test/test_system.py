"""The nodes together: parameters, remapping, the ROS graph, bring-up, lockstep."""

import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from twomr_control.contracts.interfaces import ROS_INFRASTRUCTURE, expected_graph
from twomr_sim.analysis import metrics
from twomr_sim.bags.bag_source import custom_data
from twomr_sim.bags.reader import read_run
from twomr_sim.engine.simulator import simulate

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, child_processes, next_domain, ros_env, ros_node,
                         service_answer, start_node, stop_bringup, wait_for,
                         wait_until_controlling, write_params)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402


def _call(spin, request):
    """The answer to ``request()`` (sent again if a response is lost: service_answer)."""
    return service_answer(spin, request, "controller_node's parameter service")


def test_parameters_validated_at_run_time(tmp_path):
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    try:
        with ros_node(d) as (node, spin):
            client = AsyncParameterClient(node, "/controller_node")
            assert spin(15.0, until=lambda: client.services_are_ready())
            cases = [
                (Parameter("rho", value=[1.0, 2.0]), "a list of 3 floats"),
                (Parameter("delta", value=[0.1, 0.0, 0.1]), "[1e-09, 1000]"),
                (Parameter("delta", value=[0.1, float("nan"), 0.1]), "delta"),
                (Parameter("rho", value="fast"), ""),              # wrong type
                (Parameter("a_min", value=[100.0, 0.1, 1.0]), "a_max >= a_min"),
                (Parameter("nominal_mass", value=10.0), "read-only"),
                (Parameter("controller", value="ismc"), "read-only"),
            ]
            for param, fragment in cases:
                res = _call(spin, lambda: client.set_parameters([param])).results[0]
                assert not res.successful, param.name
                assert fragment in res.reason, (param.name, res.reason)
            res = _call(spin, lambda: client.set_parameters(
                [Parameter("rho", value=[2.0, 2.0, 6.0])])).results[0]
            assert res.successful, res.reason
            got = _call(spin, lambda: client.get_parameters(["rho", "delta"])).values
            assert list(got[0].double_array_value) == [2.0, 2.0, 6.0]
            assert list(got[1].double_array_value) == [0.05, 0.05, 0.6]   # kept
            desc = _call(spin, lambda: client.describe_parameters(["delta", "nominal_mass"]))
            assert "[m/s, m/s, rad/s]" in desc.descriptors[0].description
            assert desc.descriptors[1].read_only
            assert desc.descriptors[1].floating_point_range[0].to_value == 1e4
        assert ctrl.alive()
    finally:
        ctrl.stop()
    assert "gains changed: rho = [2.0, 2.0, 6.0]" in ctrl.log()


def test_bad_params_file_logs_and_keeps_running(tmp_path):
    d = next_domain()
    params = write_params(tmp_path / "bad.yaml", {
        "planner_node": {"x": "1.0"},
        "controller_node": {"rho": "[1.0]", "voltage_limit": "24", "speed": "1.0",
                            "delta": "[0.05, 0.05, -1.0]"},
    })
    ctrl = start_node("controller_node", d, tmp_path, params)
    try:
        assert wait_for(lambda: "controller_node: aismc" in ctrl.log(), 15.0), ctrl.log()
        time.sleep(0.5)
        assert ctrl.alive()
    finally:
        ctrl.stop()
    log = ctrl.log()
    assert "unknown node 'planner_node'" in log
    assert "unknown parameter controller_node.speed" in log
    assert "controller_node.rho" in log and "using the default" in log
    assert "voltage_limit" in log and "delta" in log


def test_namespace_and_remapping(tmp_path):
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG,
                      ["-r", "__ns:=/robot1", "-r", "odom:=odometry/filtered"])
    try:
        with ros_node(d) as (node, spin):
            def topics():
                return dict(node.get_topic_names_and_types())
            want = {"/robot1/odometry/filtered", "/robot1/cmd_vel", "/robot1/wheel_voltages",
                    "/robot1/controller_node/u", "/robot1/controller_node/status"}
            assert spin(15.0, until=lambda: want <= set(topics())), topics()
            assert "/odom" not in topics() and "/robot1/odom" not in topics()
    finally:
        ctrl.stop()


def test_graph_is_exactly_the_documented_interface(tmp_path):
    d = next_domain()
    bringup = subprocess.Popen([str(BIN / "twomr"), "bringup", "--lockstep",
                                "--params", str(PAPER_CONFIG)], env=ros_env(d),
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    want = expected_graph("/", stamped_cmd_vel=True, lockstep=True)
    try:
        with ros_node(d) as (node, spin):
            def graph():
                return {n: sorted(t) for n, t in node.get_topic_names_and_types()
                        if n not in ROS_INFRASTRUCTURE}
            spin(20.0, until=lambda: set(want) <= set(graph()))
            time.sleep(0.5)
            spin(0.5)
            assert graph() == {n: [t] for n, t in want.items()}
            names = {"plant_node", "trajectory_node", "controller_node"}
            assert spin(15.0, until=lambda: names <= set(node.get_node_names())), \
                node.get_node_names()
    finally:
        stop_bringup(bringup)


def _children(pid):
    return sorted(child_processes(pid))


def test_bringup_stops_everything_on_sigint_and_reports_a_death(tmp_path):
    d = next_domain()
    argv = [str(BIN / "twomr"), "bringup", "--params", str(PAPER_CONFIG)]
    b = subprocess.Popen(argv, env=ros_env(d), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: len(_children(b.pid)) == 3, 20.0)
    kids = _children(b.pid)
    time.sleep(2.0)
    b.send_signal(signal.SIGINT)
    rc = b.wait(30)                      # Ctrl-C: every node stopped, then 128 + SIGINT
    assert rc == 130, b.stderr.read()[-3000:]     # (which death bring-up counted, if any)
    assert not any(_alive(k) for k in kids)
    # a node that dies makes bring-up stop the rest and fail, naming it
    b = subprocess.Popen(argv, env=ros_env(d), stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True)
    assert wait_for(lambda: len(_children(b.pid)) == 3, 20.0)
    kids = _children(b.pid)
    time.sleep(1.5)
    victim = kids[2]                     # controller_node, started last
    subprocess.run(["kill", "-9", str(victim)])
    assert b.wait(30) == 1
    assert "controller_node exited with status -9" in b.stderr.read()
    assert not any(_alive(k) for k in kids)


def _alive(pid):
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def test_bag_finalized_on_sigterm_and_never_overwritten(tmp_path):
    d = next_domain()
    bag = tmp_path / "bag"
    argv = [str(BIN / "twomr"), "bringup", "--lockstep", "--params", str(PAPER_CONFIG),
            "--record", str(bag), "--storage", "sqlite3"]
    log = tmp_path / "bringup.log"
    with open(log, "w") as fh:
        b = subprocess.Popen(argv, env=ros_env(d), stdout=fh, stderr=subprocess.STDOUT,
                             text=True)
    assert wait_until_controlling(log, b), log.read_text()[-2000:]
    time.sleep(1.0)                        # a second of stepping
    b.send_signal(signal.SIGTERM)
    assert b.wait(30) == 143, log.read_text()[-2000:]    # 128 + SIGTERM, bag closed
    run, info = read_run(bag)
    assert run["t"].size > 50 and info["controller"] == "aismc"
    meta = custom_data(bag)
    assert "controller_node:" in meta["twomr.params"] and meta["twomr.version"]
    again = subprocess.run(argv, env=ros_env(d), capture_output=True, text=True, timeout=30)
    assert again.returncode == 2 and "exists" in again.stderr


@pytest.mark.slow
def test_lockstep_over_dds_matches_offline(tmp_path, paper_scenario):
    """The 50-s paper run through the three nodes equals the offline run.

    No wall-time bound: how fast lockstep runs is a benchmark (bench/), not a
    test; the wall time is printed for the log.
    """
    d = next_domain()
    bag = tmp_path / "bag"
    t0 = time.monotonic()
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "50.0",
                        "--params", str(PAPER_CONFIG), "--record", str(bag)],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    wall = time.monotonic() - t0
    assert r.returncode == 0, r.stderr[-3000:]
    dds, _ = read_run(bag)
    off = simulate(paper_scenario, "aismc")
    assert dds["t"].size == off["t"].size == 10001
    md, mo = metrics.compute(dds), metrics.compute(off)
    for w in ("friction", "disturbance", "after"):
        for ch in ("vx", "vy", "w"):
            a, b = md["windows"][w]["rms_e_" + ch], mo["windows"][w]["rms_e_" + ch]
            assert abs(a - b) <= 0.02 * b + 1e-12, (w, ch, a, b)
    assert np.hypot(dds["x"][-1] - off["x"][-1], dds["y"][-1] - off["y"][-1]) <= 1e-3
    for u in ("u1", "u2", "u3"):            # the same arithmetic, step for step
        assert np.max(np.abs(dds[u][:-1] - off[u][:-1])) <= 1e-9, u
    print(f"lockstep 50 s over DDS: {wall:.1f} s wall ({50 / wall:.1f}x real time); "
          f"max |u| difference {np.max(np.abs(dds['u1'] - off['u1'])):.2e} V")


#: Wheel 1 at the front-left: 60, 180, 300 deg [rad].
KIWI_ANGLES = [math.pi / 3.0, math.pi, 5.0 * math.pi / 3.0]

KIWI_OVERRIDES = {
    # a base with wheel 1 at the front-left, encoders, two periods of delay, a slewing
    # driver with a dead band, and the controller told the same layout and delay, with
    # the pose integral (the odometry's pose through its quaternion, as offline)
    "plant_node": {"wheel_angles": KIWI_ANGLES, "odom_delay_steps": 2,
                   "voltage_slew_rate": 200.0, "voltage_dead_band": 0.3},
    "controller_node": {"nominal_wheel_angles": KIWI_ANGLES,
                        "twist_delay_steps": 2, "integral_error": "pose",
                        "disturbance_compensation": "observer"},
}


def test_lockstep_real_base_sensors_match_offline(tmp_path):
    """Encoders, delay, slew, dead band, layout and observer through the three nodes
    (5 s of config/kiwi_encoders.yaml): the nodes' arithmetic equals the offline run's."""
    from twomr_control.parameters.config import load_scenario
    d = next_domain()
    bag = tmp_path / "bag"
    kiwi = PAPER_CONFIG.parent / "kiwi_encoders.yaml"
    args = []
    for node, over in KIWI_OVERRIDES.items():
        for k, v in over.items():
            args += ["-p", f"{node}.{k}:={v}"]
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "5.0",
                        "--params", str(kiwi), "--record", str(bag), *args],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    dds, _ = read_run(bag)
    off = simulate(load_scenario(kiwi, overrides=KIWI_OVERRIDES), "aismc", duration=5.0)
    assert dds["t"].size == off["t"].size == 1001
    for col in ("vx", "vy", "w", "u1", "u2", "u3"):     # quantized twist and voltages
        assert np.max(np.abs(dds[col][:-1] - off[col][:-1])) <= 1e-9, col
    assert len(np.unique(np.round(dds["vx"] / 1e-6))) < 200   # it is quantized
    again = subprocess.run([str(BIN / "twomr"), "rerun", str(bag)], capture_output=True,
                           text=True, timeout=120)
    assert again.returncode == 0 and "max |diff| 0.000e+00 V" in again.stdout, \
        again.stdout + again.stderr


def test_executables_help():
    for name in ("plant_node", "trajectory_node", "controller_node"):
        r = subprocess.run([str(BIN / name), "--help"], capture_output=True, text=True,
                           timeout=30)
        assert r.returncode == 0 and "parameters:" in r.stdout, name
        # one notion of read-only: what the descriptor, the callback and the docs use
        from twomr_control.parameters.table import NODES
        text = " ".join(r.stdout.split())
        for spec in NODES[name]:
            assert f"{spec.name} ({spec.type}, default {spec.default!r}; run-time change: " \
                f"{spec.change_text()})" in text, (name, spec.name)
    r = subprocess.run([str(BIN / "trajectory_node"), "--help"], capture_output=True,
                       text=True, timeout=30)
    assert "profile (string, default 'paper_uturn'; run-time change: read-only" in \
        " ".join(r.stdout.split())
    r = subprocess.run([sys.executable, "-m", "twomr_sim.cli", "bringup", "--help"],
                       capture_output=True, text=True, timeout=30)
    assert "--lockstep" in r.stdout and "--record" in r.stdout


def test_real_time_mode_steps_on_wall_clock(tmp_path):
    """Without lockstep: every state has a new wall-clock stamp and the robot follows.

    No rate bound and no inference from gaps between received stamps (a reliable
    keep-last-10 writer may drop samples for a slow reader on a busy machine): the
    deadline-miss rule itself is tested with a controlled clock in
    test_node_logic.py; rates are in bench/.
    """
    d = next_domain()
    b = subprocess.Popen([str(BIN / "twomr"), "bringup", "--params", str(PAPER_CONFIG),
                          "--duration", "30"], env=ros_env(d), stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    from nav_msgs.msg import Odometry
    got = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Odometry, "odom", got.append, 1000)
            assert spin(30.0, until=lambda: len(got) > 0)
            assert spin(30.0, until=lambda: got[-1].pose.pose.position.x > 0.02)
            t_wall = time.time()
            stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got]
    finally:
        stop_bringup(b)
    assert (np.diff(stamps) > 0.0).all(), "odometry stamps must increase strictly"
    assert abs(stamps[-1] - t_wall) < 5.0                   # wall-clock stamps
    ys = [m.pose.pose.position.y for m in got]
    assert max(abs(y) for y in ys) < 0.01                   # straight ahead on [0, 10) s


@pytest.mark.slow
def test_namespaced_blocks_mean_the_same_offline_and_in_lockstep(tmp_path):
    """One multi-robot file: root nodes take the controller_node block, /robot1's nodes
    the /robot1/controller_node block (ROS 2 matches blocks by fully qualified name),
    in lockstep as offline; rerun of each bag agrees exactly."""
    from twomr_control.parameters.config import load_scenario
    f = tmp_path / "robots.yaml"
    f.write_text(PAPER_CONFIG.read_text() + "\n/robot1/controller_node:\n  ros__parameters:\n"
                 "    rho: [2.0, 2.0, 5.0]\n")
    us = {}
    for ns in ("", "/robot1"):
        bag = tmp_path / f"bag{ns.replace('/', '_')}"
        r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "1.0",
                            "--params", str(f), "--record", str(bag),
                            *(["--namespace", ns] if ns else [])],
                           env=ros_env(next_domain()), capture_output=True, text=True,
                           timeout=300)
        assert r.returncode == 0, r.stderr[-3000:]
        dds, _ = read_run(bag)
        off = simulate(load_scenario(f, namespace=ns), "aismc", duration=1.0)
        assert dds["t"].size == off["t"].size == 201
        for u in ("u1", "u2", "u3"):
            assert np.max(np.abs(dds[u][:-1] - off[u][:-1])) <= 1e-9, (ns, u)
        again = subprocess.run([str(BIN / "twomr"), "rerun", str(bag)], capture_output=True,
                               text=True, timeout=120)
        assert again.returncode == 0 and "max |diff| 0.000e+00 V" in again.stdout, \
            again.stdout + again.stderr
        us[ns] = dds["u2"][:-1]
    assert np.max(np.abs(us[""] - us["/robot1"])) > 1e-3        # the blocks differ
