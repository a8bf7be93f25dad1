"""Two systems on one ROS domain: refused or reported, never mixed silently; no hang.

Over DDS, each test on a domain of its own (LOCALHOST discovery).
"""

import json
import subprocess
import time

import pytest

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, next_domain, node_children, ros_env, ros_node, start_node,
                         stop_bringup, wait_for, wait_until_controlling)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

TWOMR = str(BIN / "twomr")


def test_a_second_lockstep_run_on_the_domain_is_refused_and_the_first_stays_exact(tmp_path):
    d = next_domain()
    bag_a, bag_b = tmp_path / "a", tmp_path / "b"
    a = subprocess.Popen([TWOMR, "bringup", "--lockstep", "--duration", "8",
                          "--params", str(PAPER_CONFIG), "--record", str(bag_a)],
                         env=ros_env(d), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        # start the second once the first is stepping (its bag folder exists then)
        assert wait_for(lambda: bag_a.exists(), 30.0)
        time.sleep(3.0)
        t0 = time.monotonic()
        # the default discovery window (the tests' ros_env shortens it)
        env_b = {k: v for k, v in ros_env(d).items() if k != "TWOMR_FOREIGN_CHECK"}
        b = subprocess.run([TWOMR, "bringup", "--lockstep", "--duration", "8",
                            "--params", str(PAPER_CONFIG), "--record", str(bag_b)],
                           env=env_b, capture_output=True, text=True, timeout=60)
        refused_in = time.monotonic() - t0
        assert b.returncode == 2, b.stderr[-2000:]
        lines = b.stderr.strip().splitlines()
        assert len(lines) == 1 and "another system is on this run's topics" in lines[0]
        nodes = ("plant_node", "trajectory_node", "controller_node")
        assert any(f"/{n} on /" in lines[0] for n in nodes), lines[0]
        assert refused_in < 15.0
        assert not bag_b.exists()            # refused before recording anything
        assert a.wait(120) == 0, a.stderr.read()[-2000:]
    finally:
        stop_bringup(a)
    # the first run was not touched: its voltages are the controller core's, exactly
    r = subprocess.run([TWOMR, "rerun", str(bag_a)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_stalled_lockstep_run_stops_with_the_reason_and_keeps_its_bag(tmp_path):
    d = next_domain()
    bag = tmp_path / "bag"
    log = tmp_path / "bringup.log"
    with open(log, "w") as fh:
        b = subprocess.Popen([TWOMR, "bringup", "--lockstep", "--params", str(PAPER_CONFIG),
                              "--record", str(bag), "--stall-timeout", "3"], env=ros_env(d),
                             stdout=fh, stderr=subprocess.STDOUT, text=True)
    ctrl = None
    try:
        assert wait_until_controlling(log, b), log.read_text()[-2000:]
        time.sleep(2.0)                                 # well into the run
        ctrl = node_children(b.pid)["controller_node"]
        subprocess.run(["kill", "-STOP", str(ctrl)])
        rc = b.wait(60)
    finally:
        if ctrl is not None:
            subprocess.run(["kill", "-CONT", str(ctrl)])
        stop_bringup(b)
    err = log.read_text()
    assert rc == 1, err[-2000:]
    assert "stalled: sim time stuck at" in err
    assert "no wheel_voltages from controller_node answering the odometry" in err
    assert "controller_node is stopped" in err
    assert (bag / "metadata.yaml").exists()             # finalized
    from twomr_sim.bags.reader import read_run
    run, info = read_run(bag)
    assert not info["recovered"] and run["t"].size > 100


def _diagnostics(msgs, suffix):
    for m in reversed(msgs):
        for st in m.status:
            if st.name.endswith(suffix):
                return st
    return None


def test_second_publishers_on_the_inputs_are_reported_by_name_and_on_diagnostics(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    diags, odom = [], []
    try:
        with ros_node(d, "intruder_one") as (one, spin1), \
                ros_node(d, "intruder_two") as (two, spin2):
            one.create_subscription(DiagnosticArray, "/diagnostics", diags.append, 50)
            one.create_subscription(Odometry, "odom", odom.append, 50)
            pubs = [n.create_publisher(t, name, 10) for n in (one, two)
                    for t, name in ((Float64MultiArray, "wheel_voltages"), (Odometry, "odom"),
                                    (Twist, "cmd_vel"))]

            def spin(seconds, until=None):
                end = time.monotonic() + seconds
                while time.monotonic() < end:
                    for p in pubs[::3]:              # 5 V on every wheel, twice over
                        p.publish(Float64MultiArray(data=[5.0, 5.0, 5.0]))
                    spin2(0.01)
                    if spin1(0.02, until) and until is not None:
                        return True
                return until() if until is not None else True

            def plant_says():
                st = _diagnostics(diags, ": plant")
                return st is not None and st.level == DiagnosticStatus.ERROR

            def controller_says():
                st = _diagnostics(diags, ": controller")
                kv = {} if st is None else {kv.key: kv.value for kv in st.values}
                return "intruder" in kv.get("extra_publishers", "")
            assert spin(30.0, until=lambda: plant_says() and controller_says())
            spin(2.0)                # what moved before the plant saw them has stopped
            n0 = len(odom)
            spin(1.0)
            moving = [abs(m.twist.twist.angular.z) for m in odom[n0:]]
    finally:
        plant.stop()
        ctrl.stop()
    p_st, c_st = _diagnostics(diags, ": plant"), _diagnostics(diags, ": controller")
    p_kv, c_kv = ({kv.key: kv.value for kv in st.values} for st in (p_st, c_st))
    assert set(p_kv) == {"mode", "sim_time", "deadline_misses", "caught_up_steps",
                         "realtime_resets", "resends", "dropped_answers", "dropped_stale",
                         "dropped_early", "dropped_unsolicited", "dead_man", "ignored_inputs",
                         "extra_publishers", "paused"}
    assert set(c_kv) == {"controller", "holding", "saturated", "dropped", "extra_publishers",
                         "steps", "gain_min", "gain_max", "integral_term_max"}
    # the controller (holding 0 V: no cmd_vel from a trajectory) publishes there too
    assert "/wheel_voltages (3 publishers: /controller_node, /intruder_one, " \
        "/intruder_two)" in p_kv["extra_publishers"]
    assert "/odom (3 publishers: /intruder_one, /intruder_two, /plant_node)" in \
        c_kv["extra_publishers"]
    assert "/cmd_vel (2 publishers: /intruder_one, /intruder_two)" in c_kv["extra_publishers"]
    # the plant holds 0 V (the default action on wheel_voltages): 5 V would spin it
    assert moving and max(moving) < 1e-3, max(moving)
    assert "more than one publisher: /wheel_voltages (3 publishers: /controller_node, " \
        "/intruder_one, /intruder_two)" in plant.log()
    assert "more than one publisher: /odom (3 publishers:" in ctrl.log()


def test_a_namespaced_lockstep_bag_reports_and_reruns_without_topic_flags(tmp_path):
    d = next_domain()
    bag, out = tmp_path / "bag", tmp_path / "report"
    r = subprocess.run([TWOMR, "bringup", "--lockstep", "--duration", "2", "--namespace",
                        "/robot1", "--params", str(PAPER_CONFIG), "--record", str(bag)],
                       env=ros_env(d), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    from twomr_sim.bags.bag_source import custom_data
    assert custom_data(bag)["twomr.namespace"] == "/robot1"
    r = subprocess.run([TWOMR, "report", str(bag), "--out", str(out)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())["aismc"]
    assert m["final_distance_to_ideal_end"] < 0.01 and m["incomplete_rows"] <= 1
    r = subprocess.run([TWOMR, "rerun", str(bag)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_a_stall_blames_the_node_the_kernel_holds_stopped_not_the_arrival_ages():
    """A starved monitor has not seen the plant's resends: by the ages alone the last
    wheel_voltages came after the last odometry (the plant's fault). The stopped
    controller_node is the fact, and the reason names it."""
    from twomr_sim.system.clock import SimClock, diagnose_stall
    clock = SimClock(0.005)
    clock.at(2, 0)
    now = time.monotonic()
    clock.seen = now - 4.0                                   # sim time stuck 4 s
    clock.arrivals = {"/odom": now - 4.0, "/wheel_voltages": now - 3.99}
    said = diagnose_stall(clock, now - 10.0, 3.0, lambda: ["controller_node"])
    assert "no wheel_voltages from controller_node answering the odometry at t = 2.000 s" \
        in said and "controller_node is stopped" in said, said
    said = diagnose_stall(clock, now - 10.0, 3.0, lambda: [])     # nothing stopped: ages
    assert "no odometry from plant_node after the last wheel_voltages" in said, said


def test_the_refusal_says_a_namespace_cannot_separate_the_global_clock():
    """Two lockstep robots, each already in its own namespace, still share /clock: the
    advice is a domain each, not the namespace they already have."""
    from twomr_sim.system.foreign import refusal
    clock = str(refusal([("/clock", "publisher", "/robot2/plant_node")], False))
    assert "/clock is global" in clock and "ROS_DOMAIN_ID" in clock
    assert "--namespace or domain" not in clock
    odom = str(refusal([("/robot1/odom", "publisher", "/robot1/plant_node")], False))
    assert "--namespace or domain" in odom
