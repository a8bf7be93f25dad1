"""Bags: rerun, replay, report, recording without loss, compatibility, bad bags."""

import json
import math
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml

from twomr_sim.bags.bag_source import BagError
from twomr_sim.bags.reader import deserialize, read_run
from twomr_sim.ros.recorder import RecordError, check_target

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, child_processes, next_domain, node_children, ros_env, ros_node,
                         start_node, stop_processes, wait_for, write_params)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TWOMR = str(BIN / "twomr")
STORE = get_typestore(Stores.ROS2_JAZZY)


def twomr(*args, domain=None, timeout=300):
    return subprocess.run([TWOMR, *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, env=ros_env(domain or next_domain()))


@pytest.fixture(scope="module")
def lockstep_bag(tmp_path_factory):
    """A 10-s lockstep AISMC run recorded by twomr bringup (mcap)."""
    bag = tmp_path_factory.mktemp("bags") / "aismc"
    r = twomr("bringup", "--lockstep", "--duration", "10.0", "--params", PAPER_CONFIG,
              "--record", bag)
    assert r.returncode == 0, r.stderr[-2000:]
    return bag


def write_bag(path, messages, storage=StoragePlugin.MCAP):
    """A bag from ``[(topic, type, t_ns, cdr bytes)]`` written with rosbags."""
    with Writer(path, version=9, storage_plugin=storage) as w:
        conns = {}
        for topic, typ, t, raw in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=STORE)
            w.write(conns[topic], t, raw)
    return path


def raw_messages(bag):
    from rosbags.highlevel import AnyReader
    with AnyReader([Path(bag)], default_typestore=STORE) as r:
        return [(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in r.messages()]


# ------------------------------------------------------------------------ rerun

def test_rerun_is_exact_on_a_lockstep_bag(lockstep_bag, tmp_path):
    r = twomr("rerun", lockstep_bag, "--out", tmp_path / "rerun.json")
    assert r.returncode == 0, r.stdout + r.stderr
    res = json.loads((tmp_path / "rerun.json").read_text())
    assert res["steps"] == 2001 and res["max_abs_diff"] == [0.0, 0.0, 0.0]
    assert "exact" in res["mode"]


def test_rerun_does_not_depend_on_record_order(lockstep_bag, tmp_path):
    # Rewrite the bag with every state message recorded *before* the odometry
    # it answers and cmd_vel after it: a recorder receiving in another order.
    msgs = []
    for topic, typ, t, raw in raw_messages(lockstep_bag):
        shift = -3_000_000 if "/controller_node/" in topic else (
            4_000_000 if topic == "/cmd_vel" else 0)
        msgs.append((topic, typ, t + shift, raw))
    msgs.sort(key=lambda m: m[2])
    bag = write_bag(tmp_path / "reordered", msgs)
    r = twomr("rerun", bag, "--params", PAPER_CONFIG)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "max |diff| 0.000e+00 V" in r.stdout


def test_rerun_of_the_bare_topics_is_approximate_and_says_so(lockstep_bag, tmp_path):
    """ros2 bag record /odom /cmd_vel /wheel_voltages of this system: paired by record
    time, no false alarm at 1e-9 V, and the law it reran named."""
    keep = {"/odom", "/cmd_vel", "/wheel_voltages"}
    bag = write_bag(tmp_path / "bare", [m for m in raw_messages(lockstep_bag) if m[0] in keep])
    r = twomr("rerun", bag, "--params", PAPER_CONFIG, "--out", tmp_path / "r.json")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "approximate" in r.stdout and "not judged against --tolerance" in r.stdout
    assert json.loads((tmp_path / "r.json").read_text())["controller"] == "aismc"


def test_rerun_with_other_gains_reports_the_difference(lockstep_bag, tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text(PAPER_CONFIG.read_text().replace("rho: [4.0, 4.0, 8.0]",
                                                       "rho: [2.0, 2.0, 4.0]"))
    r = twomr("rerun", lockstep_bag, "--params", params)
    assert r.returncode == 1 and "differs from the recorded voltages" in r.stderr
    r = twomr("rerun", lockstep_bag, "--params", params, "--tolerance", "100.0")
    assert r.returncode == 0


# ----------------------------------------------------------------------- report

def test_report_of_a_real_time_recording_covers_the_profile_time_it_ran(tmp_path):
    """Real time: --duration is profile time; the report uses the complete rows and
    compares the run with the ideal path over the profile time it covered."""
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.engine.simulator import ideal_path
    d = next_domain()
    bag, out = tmp_path / "rt", tmp_path / "report"
    r = subprocess.run([TWOMR, "bringup", "--params", str(PAPER_CONFIG), "--duration", "4",
                        "--record", str(bag)], env=ros_env(d), capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "4 s of the profile elapsed" in r.stderr
    r = subprocess.run([TWOMR, "report", str(bag), "--out", str(out)], env=ros_env(d),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())["aismc"]
    t_a, t_b = m["profile_time_covered"]
    # start-up not counted; the end: bring-up stops the nodes as the 4 s elapse, and on
    # this busy machine the last few answers can miss the recording (3.97 s once)
    assert 0.0 <= t_a < 0.1 and 3.5 <= t_b < 6.0
    w = m["windows"]["friction"]                        # [2, 15): has rows in [2, 4]
    assert w["samples"] > 0 and None not in (w["rms_e_vx"], w["max_e_w"], w["max_sigma_w"])
    assert all(math.isfinite(c) for c in m["chattering_index"])
    # in real time a busy machine loses some answers (11 % in one CI run); a broken
    # join of answers to odometry rows would lose nearly all of them
    assert m["rows"] > 0 and m["incomplete_rows"] < m["rows"] // 3
    # the ideal end is the reference integrated over [t_a, t_b] from the first pose
    run = read_run(bag)[0]
    _, _, end = ideal_path(load_scenario(PAPER_CONFIG), t_b, t_a,
                           (run["x"][0], run["y"][0], run["theta"][0]))
    assert (m["ideal_end"]["x"], m["ideal_end"]["y"]) == pytest.approx(end[:2], abs=1e-12)
    # the end error is the ground truth at the last reference sample against that ideal
    # end (not the 50-s one, 0.28 m away), computed here from the bag on its own
    from twomr_sim.bags.bag_report import until_reference_ends
    ran, _ = until_reference_ends(run)
    ok = np.flatnonzero(np.isfinite(ran["x_true"]))
    assert m["final_distance_to_ideal_end"] == pytest.approx(
        np.hypot(ran["x_true"][ok[-1]] - end[0], ran["y_true"][ok[-1]] - end[1]), abs=1e-12)
    # how well it tracked depends on the load in real time (8 cm off once on a loaded
    # 2-core machine, 13.5 cm beside five busy loops: the late answers leave the plant on
    # stale voltages, as a starved controller would a real base); bounded only by the
    # robot having moved towards the end (a dead loop stays 0.2 m from it)
    print(f"4 s in real time: {100 * m['final_distance_to_ideal_end']:.1f} cm from the "
          "ideal end")
    assert m["final_distance_to_ideal_end"] < 0.9 * np.hypot(end[0] - run["x"][0],
                                                             end[1] - run["y"][0])
    text = (out / "report.md").read_text()
    friction_rows = [ln for ln in text.splitlines() if ln.startswith("| friction:")]
    assert friction_rows and not any("n/a" in ln for ln in friction_rows), friction_rows


def test_report_from_a_bag_and_from_a_bag_missing_topics(lockstep_bag, tmp_path):
    r = twomr("report", lockstep_bag, "--out", tmp_path / "rep")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "rep" / "fig7_adaptive_gains.png").is_file()
    run = read_run(lockstep_bag)[0]
    # only odometry, as a plain `ros2 bag record /odom` on a robot would give
    bag = write_bag(tmp_path / "odom_only", [m for m in raw_messages(lockstep_bag)
                                             if m[0] == "/odom"])
    r = twomr("report", bag, "--out", tmp_path / "rep2", "--config", PAPER_CONFIG)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "rep2" / "report.md").read_text()
    assert "no data for vx_d, e_vx, sigma_vx, u1" in text
    assert "skipped: no run has u1, u2, u3" in text
    assert (tmp_path / "rep2" / "fig8_xy_path.png").is_file()
    assert run["t"].size == 2001


# ----------------------------------------------------------------------- replay

def test_replay_odom_and_cmd_vel_into_a_controller_reproduces_its_voltages(
        lockstep_bag, tmp_path):
    from geometry_msgs.msg import Vector3Stamped
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG,
                      ["-p", "cmd_vel_stamped:=true", "-p", "reference_sync_period:=0.005",
                       "-p", "odom_timeout:=10.0"])
    got = {}
    try:
        with ros_node(d) as (node, spin):
            sub = node.create_subscription(
                Vector3Stamped, "controller_node/u",
                lambda m: got.__setitem__(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                          (m.vector.x, m.vector.y, m.vector.z)), 1000)
            assert spin(20.0, until=lambda: sub.get_publisher_count() > 0)
            spin(1.0)                   # the controller's writer matches us a moment later
            # the odometry at about 100 a second, half the controller's own rate: a
            # controller that falls 10 messages behind its keep-last-10 queues (a loaded
            # machine) would lose some and answer them differently.  The bag's own pace
            # is the lockstep's, which varies with the machine (0.7x to 2x real time).
            rate = min(1.0, _odom_span(lockstep_bag) / REPLAY_SECONDS)
            rep = subprocess.Popen([TWOMR, "replay", str(lockstep_bag), "--topics", "/odom",
                                    "/cmd_vel", "--rate", f"{rate:.4f}", "--wait", "10"],
                                   env=ros_env(d), stdout=subprocess.PIPE, text=True)
            spin(120.0, until=lambda: rep.poll() is not None)
            assert spin(5.0, until=lambda: len(got) >= 2001), \
                sorted(set(read_run_u(lockstep_bag)) - set(got))[:20]
            spin(0.5)
    finally:
        ctrl.stop()
    # 2001 odometry messages (0 ... 10 s) and 2002 references: in lockstep the trajectory
    # publishes each period's sample one period ahead, so the last /clock (10 s) also
    # brought the sample for 10.005 s, which no step used
    # (more if the plant resent an unanswered odometry under load: the same stamp
    # again, lockstep_resend_period; the bag's stamps are what the controller answers)
    n = int(re.search(r"replay: (\d+) messages", rep.stdout.read()).group(1))
    assert 4003 <= n <= 4003 + 20, n
    assert got == read_run_u(lockstep_bag)


#: How long the replay of the 10-s lockstep bag takes [s wall]: 2001 odometry messages.
REPLAY_SECONDS = 20.0


def _odom_span(bag) -> float:
    """Seconds of recording time between the bag's first and last odometry.

    Read by the project's BagSource, whose record times are what replay paces by.
    """
    from twomr_sim.bags.bag_source import BagSource
    src = BagSource(bag)
    try:
        stamps = [t for _, _, t, _ in src.messages({"/odom"})]
    finally:
        src.close()
    return (stamps[-1] - stamps[0]) / 1e9


def read_run_u(bag):
    from twomr_sim.bags.reader import load_messages
    u = load_messages(bag)["state"]["u"]
    return {s: (m.vector.x, m.vector.y, m.vector.z) for s, m in u.items()}


def test_replay_refuses_what_would_fail_half_way(tmp_path):
    """A remap to a bad name or onto a topic of another type, a --start after the end:
    one line, exit 2, before anything is published."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    msgs = [("/cmd_vel", "geometry_msgs/msg/Twist", 10**9 + k * 10**7, serialize_message(Twist()))
            for k in range(100)] + [
        ("/odom", "nav_msgs/msg/Odometry", 10**9 + k * 10**7, serialize_message(Odometry()))
        for k in range(100)]
    bag = write_bag(tmp_path / "b", sorted(msgs, key=lambda m: m[2]))
    env = ros_env(next_domain())
    for args, fragment in ((["--remap", "/odom:=bad name"], "is not a ROS topic name"),
                           (["--remap", "/odom:=/cmd_vel"], "/cmd_vel would carry"),
                           (["--remap", "/nothing:=/x"], "has no topic /nothing"),
                           (["--start", "5"], "--start 5: after the bag's end")):
        r = subprocess.run([TWOMR, "replay", str(bag), "--wait", "0", *args], env=env,
                           capture_output=True, text=True, timeout=60)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and fragment in lines[0], (args, r.stderr)


def test_replay_cmd_vel_drives_a_live_plant_and_controller(tmp_path):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    cmd = Twist()
    cmd.linear.x = 0.05
    msgs = [("/cmd_vel", "geometry_msgs/msg/Twist", 10**9 + k * 10**7, serialize_message(cmd))
            for k in range(400)]                                       # 4 s at 100 Hz
    bag = write_bag(tmp_path / "cmd", msgs, StoragePlugin.SQLITE3)
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    odom = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Odometry, "odom", odom.append, 100)
            spin(2.0)
            r = subprocess.Popen([TWOMR, "replay", str(bag), "--wait", "10"], env=ros_env(d),
                                 stdout=subprocess.PIPE, text=True)
            assert spin(60.0, until=lambda: r.poll() is not None)
            spin(0.2)
    finally:
        plant.stop()
        ctrl.stop()
    assert r.returncode == 0 and "replay: 400 messages" in r.stdout.read()
    x = [m.pose.pose.position.x for m in odom]
    assert max(x) > 0.1                                    # ~0.05 m/s for ~3 s
    # tracking: at least 2 s (400 odometry messages) within 1 cm/s of v_d
    good = [abs(m.twist.twist.linear.x - 0.05) < 0.01 for m in odom]
    longest = max(len(run) for run in "".join("1" if g else "0" for g in good).split("0"))
    assert longest >= 400, longest


# ------------------------------------------------------- recording, compatibility

def test_metadata_has_what_jazzy_ros2_bag_info_reads(lockstep_bag):
    info = yaml.safe_load((lockstep_bag / "metadata.yaml").read_text())
    m = info["rosbag2_bagfile_information"]
    assert m["version"] == 9 and m["storage_identifier"] == "mcap"
    for key in ("duration", "starting_time", "message_count", "topics_with_message_count",
                "compression_format", "compression_mode", "relative_file_paths", "files",
                "custom_data", "ros_distro"):
        assert key in m, key
    assert m["message_count"] == sum(t["message_count"] for t in m["topics_with_message_count"])
    for t in m["topics_with_message_count"]:
        tm = t["topic_metadata"]
        assert {"name", "type", "serialization_format", "offered_qos_profiles",
                "type_description_hash"} <= set(tm)
        assert tm["type_description_hash"].startswith("RIHS01_")
        if tm["name"] == "/diagnostics":   # 1 Hz per node on its own clock, not per step
            assert 1 <= t["message_count"] <= 2 * 11 + 2 * 10, t["message_count"]
        else:
            # one per step (2001; cmd_vel: each sample one period ahead, one past 10 s),
            # and again for a step the plant resends unanswered under load
            # (lockstep_resend_period: the same stamp again, the steps are not more)
            # (applied_voltages: one per step taken, 2000; the last state is not stepped)
            steps = {"/cmd_vel": 2002, "/applied_voltages": 2000}.get(tm["name"], 2001)
            assert steps <= t["message_count"] <= steps + 10, tm["name"]
    assert m["custom_data"]["twomr.version"]


def test_recorded_messages_deserialize_with_rclpy_equal_to_published(tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import AccelStamped, Twist, TwistStamped, Vector3Stamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from twomr_sim.ros.recorder import BagRecorder
    rng = np.random.default_rng(0)

    def filled(cls, k):
        m = cls()
        if cls is Odometry:
            m.header.stamp.sec, m.header.frame_id, m.child_frame_id = k, "odom", "base_link"
            m.pose.pose.position.x, m.twist.twist.angular.z = rng.normal(), rng.normal()
            m.pose.covariance = list(rng.normal(size=36))
        elif cls in (TwistStamped, AccelStamped):
            m.header.stamp.nanosec = k
            (m.twist if cls is TwistStamped else m.accel).linear.y = rng.normal()
        elif cls is Twist:
            m.linear.x = rng.normal()
        elif cls is Vector3Stamped:
            m.vector.z = rng.normal()
        elif cls is Float64MultiArray:
            m.data = list(rng.normal(size=k % 4))           # includes empty arrays
        elif cls is Clock:
            m.clock.sec = k
        elif cls is DiagnosticArray:
            m.status = [DiagnosticStatus(name="x", values=[KeyValue(key="k", value=str(k))])]
        return m

    types = {"/a": Odometry, "/b": TwistStamped, "/c": Twist, "/d": Vector3Stamped,
             "/e": Float64MultiArray, "/f": Clock, "/g": AccelStamped, "/h": DiagnosticArray}
    names = {t: f"{c.__module__.split('.')[0]}/msg/{c.__name__}" for t, c in types.items()}
    d = next_domain()
    sent = {t: [filled(c, k) for k in range(12)] for t, c in types.items()}
    bag = tmp_path / "bag"
    with ros_node(d, "recorder") as (rnode, rspin), ros_node(d, "talker") as (tnode, tspin):
        rec = BagRecorder(rnode, bag, sorted(names.items()))
        pubs = {t: tnode.create_publisher(c, t, 10) for t, c in types.items()}
        assert rspin(15.0, until=lambda: rec.all_matched() and all(
            p.get_subscription_count() for p in pubs.values()))
        rspin(0.5)
        for k in range(12):
            for t, p in pubs.items():
                p.publish(sent[t][k])
            rspin(0.02)
        rspin(3.0, until=lambda: sum(rec.counts.values()) == 12 * len(types))
        rec.close()
    got = {}
    for topic, typ, _, raw in raw_messages(bag):
        got.setdefault(topic, []).append(deserialize_message(raw, types[topic]))
    assert got == sent


def test_empty_float64_array_padding_is_read(tmp_path):
    from std_msgs.msg import Float64MultiArray
    raw = serialize_message(Float64MultiArray())
    from rosbags.serde import SerdeError
    with pytest.raises(SerdeError, match="size mismatch"):   # what rosbags alone does
        STORE.deserialize_cdr(raw, "std_msgs/msg/Float64MultiArray")
    msg = deserialize(STORE.deserialize_cdr, raw, "std_msgs/msg/Float64MultiArray")
    assert msg is not None and len(msg.data) == 0
    # in a bag, next to odometry: read_run keeps going
    from nav_msgs.msg import Odometry
    msgs = []
    for k in range(5):
        o = Odometry()
        o.header.stamp.nanosec = k * 5_000_000
        msgs.append(("/odom", "nav_msgs/msg/Odometry", 10 + k, serialize_message(o)))
        data = [] if k % 2 else [1.0, 2.0, 3.0]
        msgs.append(("/wheel_voltages", "std_msgs/msg/Float64MultiArray", 11 + k,
                     serialize_message(Float64MultiArray(data=data))))
    run, info = read_run(write_bag(tmp_path / "pad", msgs))
    assert run["t"].size == 5 and np.isfinite(run["u1"]).any()


def test_recorder_writes_every_message_it_is_sent(tmp_path):
    """Every message sent reaches the bag, once, in order, with its content.

    Reliable QoS with histories deeper than the whole burst (publisher and
    recorder both keep 1000) cannot drop a sample, so the count must match
    exactly whatever the machine's load; how fast the recorder keeps up (1 kHz
    for 60 s, CPU share) is a benchmark: bench/bench_recorder.py.
    """
    from twomr_sim.ros.recorder import BagRecorder
    d = next_domain()
    talker = subprocess.Popen([sys.executable, "-c", TALKER], env=ros_env(d),
                              stdout=subprocess.PIPE, text=True)
    bag = tmp_path / "bag"
    with ros_node(d, "recorder") as (node, spin):
        rec = BagRecorder(node, bag, [("/odom", "nav_msgs/msg/Odometry")])
        spin(90.0, until=lambda: talker.poll() is not None)
        spin(90.0, until=lambda: rec.counts["/odom"] >= 600)
        rec.close()
    sent = int(talker.stdout.read().split()[-1])
    assert sent == 600 and rec.counts["/odom"] == sent
    from nav_msgs.msg import Odometry
    stamps = [m.header.stamp.nanosec for m in
              (deserialize_message(raw, Odometry) for _, _, _, raw in raw_messages(bag))]
    assert stamps == [k * 1_000_000 for k in range(sent)]


TALKER = """
import time, rclpy
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile
rclpy.init()
n = rclpy.create_node('talker')
p = n.create_publisher(Odometry, '/odom', QoSProfile(depth=1000))
t0 = time.time()
while p.get_subscription_count() == 0 and time.time() - t0 < 30:
    time.sleep(0.01)
time.sleep(1.0)
m = Odometry()
for k in range(600):
    m.header.stamp.sec, m.header.stamp.nanosec = 0, k * 1000000
    p.publish(m)
    time.sleep(0.002)
from rclpy.duration import Duration
p.wait_for_all_acked(Duration(seconds=30.0))
print('sent', 600)
"""


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sigkilled_recorder_leaves_a_recoverable_bag(tmp_path, storage):
    d = next_domain()
    bag = tmp_path / "bag"
    log = tmp_path / "bringup.log"
    with open(log, "w") as fh:
        b = subprocess.Popen([TWOMR, "bringup", "--lockstep", "--params", str(PAPER_CONFIG),
                              "--record", str(bag), "--storage", storage], env=ros_env(d),
                             stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)
    assert wait_for(lambda: bag.exists() or b.poll() is not None, 60.0), log.read_text()
    assert b.poll() is None, log.read_text()[-3000:]
    # recording until something is on disk to recover: a finished 1-MiB chunk for mcap
    # (a fixed wait is too short when lockstep runs slowly on a busy machine); for
    # sqlite3 about 200 steps (12 messages a step, ~200 bytes each): at 200 kB the
    # recovered run held 88-110 odometry rows, as many as the test asks for
    need = 1.2 * 2 ** 20 if storage == "mcap" else 500_000

    suffix = "mcap" if storage == "mcap" else "db3"

    def on_disk():
        return sum(f.stat().st_size for f in bag.glob(f"*.{suffix}"))
    assert wait_for(lambda: on_disk() >= need or b.poll() is not None, 120.0), on_disk()
    assert b.poll() is None, log.read_text()[-3000:]
    kids = list(child_processes(b.pid))
    b.send_signal(signal.SIGKILL)
    b.wait(10)
    # the nodes outlive their bring-up: stop them as launch would (SIGINT, SIGTERM,
    # SIGKILL); one that needed SIGKILL is reported, it is not what this test is about
    hard = stop_processes(kids, grace=10.0)
    if hard:
        warnings.warn(f"nodes {hard} did not stop on SIGINT or SIGTERM once their "
                      "bring-up was killed")
    assert not (bag / "metadata.yaml").exists()
    r = twomr("report", bag, "--out", tmp_path / "rep", "--config", PAPER_CONFIG)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "recovered" in text and "the recorder was killed" in text
    run, info = read_run(bag)
    assert info["recovered"] and run["t"].size > 100


_DIE_IN_A_TRANSACTION = """
import os, sqlite3, sys
con = sqlite3.connect(sys.argv[1], isolation_level=None)
con.execute("PRAGMA cache_size=1")            # pages spill to the file before commit
con.execute("CREATE TABLE topics (id INTEGER PRIMARY KEY, name TEXT, type TEXT)")
con.execute("CREATE TABLE messages (id INTEGER PRIMARY KEY, topic_id INTEGER, "
            "timestamp INTEGER, data BLOB)")
con.execute("INSERT INTO topics VALUES (1, '/odom', 'nav_msgs/msg/Odometry')")
for i in range(50):
    con.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)",
                (i, bytes(700)))
con.execute("BEGIN")
for i in range(50, 2000):
    con.execute("INSERT INTO messages (topic_id, timestamp, data) VALUES (1, ?, ?)",
                (i, bytes(700)))
os._exit(0)                                   # killed: no commit, no rollback
"""


def test_a_killed_sqlite3_recording_with_a_hot_journal_reads_its_committed_messages(
        tmp_path):
    """A recorder killed inside a transaction leaves ``bag.db3-journal``: opened
    read-only, sqlite cannot roll it back; the recovery reads a rolled-back copy and
    leaves the bag's files as they were."""
    from twomr_sim.bags.recovery import scan
    bag = tmp_path / "bag"
    bag.mkdir()
    db = bag / "bag.db3"
    subprocess.run([sys.executable, "-c", _DIE_IN_A_TRANSACTION, str(db)], check=True,
                   timeout=60)
    journal = bag / "bag.db3-journal"
    assert journal.stat().st_size > 0                    # a hot journal
    before = {f.name: f.read_bytes() for f in bag.iterdir()}
    f, msgs = scan(bag)
    assert f == db and [m[2] for m in msgs] == list(range(50))   # the committed ones
    assert {m[:2] for m in msgs} == {("/odom", "nav_msgs/msg/Odometry")}
    assert {f.name: f.read_bytes() for f in bag.iterdir()} == before


# -------------------------------------------------------------------- bad input

def _bad_bags(tmp_path, lockstep_bag):
    cases = {}
    cases["missing"] = (tmp_path / "nope", "no such bag")
    (tmp_path / "empty").mkdir()
    cases["not a bag"] = (tmp_path / "empty", "not a bag")
    corrupt = tmp_path / "corrupt"
    corrupt.mkdir()
    (corrupt / "corrupt.db3").write_bytes(b"this is not sqlite" * 100)
    cases["corrupted db3"] = (corrupt, str(corrupt))
    from geometry_msgs.msg import Twist
    cases["no odometry"] = (write_bag(tmp_path / "twist", [
        ("/cmd_vel", "geometry_msgs/msg/Twist", 1, serialize_message(Twist()))]),
        "no odometry topic '/odom'")
    unknown = tmp_path / "unknown"
    with Writer(unknown, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/odom", "my_msgs/msg/Thing", msgdef="float64 x",
                             rihs01="RIHS01_" + "0" * 64)
        w.write(c, 1, b"\x00\x01\x00\x00" + b"\x00" * 8)
    cases["unknown type"] = (unknown, "my_msgs/msg/Thing")
    return cases


def test_a_bag_cut_short_beside_its_metadata_is_damage_and_salvage_reads_up_to_the_cut(
        tmp_path, lockstep_bag):
    """A storage file cut short while its metadata.yaml says the recorder closed it is
    damage, not a killed recorder's bag: refused in one line, exit 1; with --salvage, what
    the file holds up to the cut is used and every command says so."""
    trunc = tmp_path / "truncated"
    shutil.copytree(lockstep_bag, trunc)
    f = next(trunc.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    for argv in (["rerun", trunc], ["report", trunc, "--out", tmp_path / "rep"]):
        r = twomr(*argv, timeout=120)
        assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "says the recorder closed it" in r.stderr and "--salvage" in r.stderr
    assert not (tmp_path / "rep").exists()
    r = twomr("rerun", trunc, "--salvage", timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "salvaged" in r.stderr and "cut short" in r.stderr, r.stderr
    r = twomr("report", trunc, "--salvage", "--out", tmp_path / "rep", timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "salvaged" in text and "left out" in text
    from twomr_sim.bags.bag_source import salvaging
    with salvaging():
        run, info = read_run(trunc)
    assert info["recovered"] and 50 < run["t"].size < 2001


def test_bad_bags_give_one_clear_error(tmp_path, lockstep_bag):
    for name, (bag, fragment) in _bad_bags(tmp_path, lockstep_bag).items():
        for cmd in (["report", bag, "--out", tmp_path / f"out-{name}"], ["rerun", bag],
                    ["replay", bag, "--wait", "0"]):
            r = twomr(*cmd, timeout=60)
            if cmd[0] == "replay" and name in ("no odometry",):
                continue                      # replaying a bag without odometry is fine
            assert r.returncode == 2, (name, cmd[0], r.stdout, r.stderr)
            assert "Traceback" not in r.stderr, (name, cmd[0], r.stderr)
            assert fragment in r.stderr, (name, cmd[0], r.stderr)
            assert r.stderr.count("\n") == 1, (name, cmd[0], r.stderr)


def test_record_target_checks(tmp_path, monkeypatch):
    (tmp_path / "exists").mkdir()
    with pytest.raises(RecordError, match="exists; a bag is never overwritten"):
        check_target(tmp_path / "exists")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecordError, match="cannot write into"):
        check_target(tmp_path / "file" / "bag")
    import twomr_sim.ros.recorder as recorder
    monkeypatch.setattr(recorder.shutil, "disk_usage",
                        lambda p: shutil._ntuple_diskusage(100, 99, 1))
    with pytest.raises(RecordError, match="MiB free"):
        check_target(tmp_path / "new")
    with pytest.raises(BagError):
        read_run(tmp_path / "nope")
    params = write_params(tmp_path / "p.yaml", {"controller_node": {"controller": "ismc"}})
    r = twomr("bringup", "--params", params, "--record", tmp_path / "file" / "bag")
    assert r.returncode == 2 and "cannot write into" in r.stderr


def test_a_node_crash_still_leaves_a_complete_bag(tmp_path):
    d = next_domain()
    bag = tmp_path / "bag"
    log = tmp_path / "bringup.log"
    with open(log, "w") as fh:
        b = subprocess.Popen([TWOMR, "bringup", "--lockstep", "--params", str(PAPER_CONFIG),
                              "--record", str(bag)], env=ros_env(d), stdout=fh,
                             stderr=subprocess.STDOUT, text=True)
    # kill the plant once the loop runs (the nodes' logs say so), not after a fixed wait
    # that a slow start-up can outlast
    assert wait_for(lambda: "controlling" in log.read_text() or b.poll() is not None, 120.0)
    time.sleep(2.0)
    plant = node_children(b.pid)["plant_node"]
    subprocess.run(["kill", "-9", str(plant)])
    assert b.wait(30) == 1
    assert "plant_node exited with status -9" in log.read_text()
    assert (bag / "metadata.yaml").exists()
    run, info = read_run(bag)
    assert not info["recovered"] and run["t"].size > 100


def test_report_writes_only_inside_out_whatever_the_bag_says(lockstep_bag, tmp_path):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    evil = []
    for topic, typ, t, raw in raw_messages(lockstep_bag):
        if topic == "/controller_node/status":
            m = deserialize_message(raw, DiagnosticArray)
            m.status = [DiagnosticStatus(values=[KeyValue(key="controller",
                                                          value="../../escaped")])]
            raw = serialize_message(m)
        evil.append((topic, typ, t, raw))
    bag = write_bag(tmp_path / "evil", evil)
    out = tmp_path / "deep" / "out"
    r = twomr("report", bag, "--out", out)
    assert r.returncode == 0, r.stderr
    assert not (tmp_path / "escaped").exists() and not (tmp_path / "deep" / "escaped").exists()
    assert (out / ".._.._escaped" / "timeseries.csv").is_file()


def test_a_bag_with_two_robots_asks_which(tmp_path):
    from nav_msgs.msg import Odometry
    msgs = []
    for k in range(4):
        o = Odometry()
        o.header.stamp.nanosec = k * 5_000_000
        for ns in ("/robot1", "/robot2"):
            msgs.append((f"{ns}/odom", "nav_msgs/msg/Odometry", 10 + k, serialize_message(o)))
    bag = write_bag(tmp_path / "two", msgs)
    r = twomr("report", bag, "--out", tmp_path / "r")
    assert r.returncode == 2
    assert "holds the odometry of several robots (/robot1/odom, /robot2/odom); choose one " \
        "with --namespace '/robot1' or '/robot2'" in r.stderr
    r = twomr("report", bag, "--out", tmp_path / "r", "--namespace", "/robot2")
    assert r.returncode == 0, r.stderr
    assert read_run(bag, {"namespace": "/robot1"})[1]["rows"] == 4
    from twomr_sim.ros.replay import open_bag
    src, topics = open_bag(bag, namespace="/robot2")
    src.close()
    assert topics == ["/robot2/odom"]
    with pytest.raises(BagError, match="no topic under /robot3"):
        open_bag(bag, namespace="/robot3")


def test_p_goes_on_top_of_the_params_the_bag_stores(lockstep_bag, tmp_path):
    """rerun, report and identify take -p as every verb does: with no --params, on top of
    what the bag was recorded with (the label says so)."""
    same = twomr("rerun", lockstep_bag, "-p", "controller_node.rho:=[4.0,4.0,8.0]")
    assert same.returncode == 0 and "max |diff| 0.000e+00 V" in same.stdout, same.stdout
    assert "[metadata twomr.params]" in same.stdout and \
        "+ -p controller_node.rho:=[4.0,4.0,8.0]" in same.stdout
    other = twomr("rerun", lockstep_bag, "-p", "controller_node.rho:=[2.0,2.0,4.0]")
    assert other.returncode == 1, other.stdout + other.stderr    # other gains, other volts
    bad = twomr("report", lockstep_bag, "--out", tmp_path / "r", "-p", "plant_node.mass:=-1.0")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert not (tmp_path / "r").exists()
    ok = twomr("report", lockstep_bag, "--out", tmp_path / "r2", "-p",
               "trajectory_node.duration:=10.0")
    assert ok.returncode == 0, ok.stderr[-2000:]


def test_a_pose_set_mid_run_is_shown_as_such_and_the_odometry_judged_after_it():
    """A set_pose halfway (the odometry jumps 5 m while the truth moves on): the jump is
    found, and the odometry is judged against the truth's motion since then, in its new
    frame (its drift, not the 5 m)."""
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.bags.bag_report import pose_jumps, truth_metrics
    t = np.arange(0.0, 2.0, 0.005)
    vx = np.full_like(t, 0.1)
    x_true = 0.1 * t
    x = x_true + 0.001 * t                    # odometry 1 mm/s too fast
    k = len(t) // 2
    x[k:] += 5.0                              # set to a pose 5 m away
    run = {"t": t, "x": x, "y": np.zeros_like(t), "theta": np.zeros_like(t),
           "vx": vx, "vy": np.zeros_like(t), "w": np.zeros_like(t),
           "x_true": x_true, "y_true": np.zeros_like(t), "theta_true": np.zeros_like(t)}
    assert pose_jumps(run) == [k]
    m = truth_metrics(run, load_scenario(PAPER_CONFIG), 0.0, float(t[-1]))
    assert m["pose_set_at"] == [pytest.approx(t[k])]
    assert m["final_odometry_error"] == pytest.approx(0.001 * (t[-1] - t[k]), abs=1e-9)
    run["x"] = x_true + 0.001 * t             # no set: judged over the whole run
    assert pose_jumps(run) == [] and truth_metrics(run, load_scenario(PAPER_CONFIG), 0.0,
                                                   float(t[-1]))["pose_set_at"] == []
    noisy = np.random.default_rng(0).normal(0.0, 0.01, (2, len(t)))   # 1-cm pose noise
    run["x"], run["y"] = x_true + noisy[0], noisy[1]
    assert pose_jumps(run) == []                                      # is no set
    run["x"][k:] += 0.5
    assert pose_jumps(run) == [k]


def _chunk_spans(mcap: Path) -> list:
    """``(record start, crc at, records start, records end)`` of each chunk of ``mcap``."""
    import struct
    data, at, out = mcap.read_bytes(), 8, []
    while at < len(data):
        op, n = struct.unpack_from("<BQ", data, at)
        if op == 0x06:
            (clen,) = struct.unpack_from("<I", data, at + 9 + 28)
            rec = at + 9 + 28 + 4 + clen
            (rlen,) = struct.unpack_from("<Q", data, rec)
            out.append((at, at + 9 + 24, rec + 8, rec + 8 + rlen))
        if op in (0x0F, 0x02):
            break
        at += 9 + n
    return out


def test_a_recorded_bag_carries_every_chunks_crc_and_refuses_damage(lockstep_bag, tmp_path):
    """Every chunk the recorder writes has its CRC-32 (rosbags still opens it, and checks
    it); one flipped bit anywhere in a chunk's records, and a file cut inside a chunk,
    are refused before any message is used (50 random damages), by the library and, in
    one line with exit 1, by report, rerun and replay."""
    import shutil
    import struct
    import zlib
    from twomr_sim.bags.bag_source import BagDamaged, BagSource
    mcap = next(Path(lockstep_bag).glob("*.mcap"))
    spans = _chunk_spans(mcap)
    data = mcap.read_bytes()
    assert spans
    for _, crc_at, lo, hi in spans:
        (crc,) = struct.unpack_from("<I", data, crc_at)
        assert crc != 0 and crc == zlib.crc32(data[lo:hi])
    src = BagSource(lockstep_bag)
    assert src.verified.checked == len(spans) and src.verified.unverified == 0
    src.close()
    copy = tmp_path / "damaged"
    shutil.copytree(lockstep_bag, copy)
    target = next(copy.glob("*.mcap"))
    rng = np.random.default_rng(7)
    for _ in range(50):
        _, _, lo, hi = spans[rng.integers(len(spans))]
        at = int(rng.integers(lo, hi))
        b = bytearray(data)
        b[at] ^= 1 << int(rng.integers(8))
        target.write_bytes(bytes(b))
        with pytest.raises(BagDamaged, match="CRC does not match"):
            BagSource(copy)
    for argv in (["report", copy, "--out", tmp_path / "r"], ["rerun", copy],
                 ["replay", copy, "--wait", "0"]):
        r = twomr(*argv)
        assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "chunk" in r.stderr and "the bag was not used" in r.stderr
    assert not (tmp_path / "r").exists()
    _, _, lo, hi = spans[0]
    target.write_bytes(data[:(lo + hi) // 2])                   # cut inside a chunk
    with pytest.raises(BagDamaged, match="says the recorder closed it"):
        BagSource(copy)


def _random_damages(data: bytes, n: int, seed: int):
    """``n`` damaged copies of ``data``: random bytes, a flipped bit, or a cut, anywhere."""
    rng = np.random.default_rng(seed)
    for k in range(n):
        b = bytearray(data)
        at = int(rng.integers(len(b) - 8))
        kind = ("bytes", "bit", "cut")[k % 3]
        if kind == "bytes":
            b[at:at + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        elif kind == "bit":
            b[at] ^= 1 << int(rng.integers(8))
        else:
            b = b[:at]
        if bytes(b) != data:
            yield kind, at, bytes(b)


def test_any_damage_anywhere_in_a_recorded_bag_is_refused_by_the_library(lockstep_bag,
                                                                         tmp_path):
    """Beside every chunk's CRC the recorder seals the data section's and the summary's
    (rosbags writes 0): 300 random damages anywhere in the file (8 random bytes, a flipped
    bit, a cut), schemas, channels, indexes and footer included, are each refused before
    a message is used (28 of 300 passed with chunk CRCs alone)."""
    import shutil
    import struct
    from twomr_sim.bags.bag_source import BagDamaged, BagSource
    mcap = next(Path(lockstep_bag).glob("*.mcap"))
    data = mcap.read_bytes()
    summary_start = struct.unpack_from("<Q", data, len(data) - 8 - 29 + 9)[0]
    assert struct.unpack_from("<I", data, summary_start - 4)[0] != 0      # DataEnd's CRC
    assert struct.unpack_from("<I", data, len(data) - 8 - 4)[0] != 0      # the summary's
    src = BagSource(lockstep_bag)
    assert "and the data section's and summary's" in src.verified.describe()
    src.close()
    from mcap.stream_reader import StreamReader          # the mcap library, checking every CRC
    with open(mcap, "rb") as f:
        kinds = [type(r).__name__ for r in StreamReader(f, validate_crcs=True).records]
    assert "DataEnd" in kinds and kinds[-1] == "Footer", kinds[-3:]
    from twomr_sim.bags.integrity import Damaged, verify_bag
    copy = tmp_path / "damaged"
    shutil.copytree(lockstep_bag, copy)
    target = next(copy.glob("*.mcap"))
    for kind, at, damaged in _random_damages(data, 300, seed=11):
        target.write_bytes(damaged)
        with pytest.raises(Damaged):           # the check every reader runs first
            verify_bag(copy)
            raise AssertionError(f"{kind} at byte {at} of {len(data)} was not noticed")
    with pytest.raises(BagDamaged):            # (and BagSource refuses what it refuses)
        BagSource(copy)


def test_fifty_random_damages_are_refused_by_every_command_and_salvaged_on_request(
        lockstep_bag, tmp_path, capsys):
    """50 random damages of a recorded bag: report, rerun and replay (the twomr command
    line, run in this process) each exit 1 with one line every time, nothing written;
    with --salvage, report says what it used and left out (or refuses in one line what
    it cannot use)."""
    import shutil
    from twomr_sim.cli import main
    mcap = next(Path(lockstep_bag).glob("*.mcap"))
    data = mcap.read_bytes()
    copy = tmp_path / "damaged"
    shutil.copytree(lockstep_bag, copy)
    target = next(copy.glob("*.mcap"))
    salvaged = 0
    for k, (kind, at, damaged) in enumerate(_random_damages(data, 50, seed=5)):
        target.write_bytes(damaged)
        for argv in (["report", str(copy), "--out", str(tmp_path / "r")],
                     ["rerun", str(copy)], ["replay", str(copy), "--wait", "0"]):
            capsys.readouterr()
            rc = main(argv)
            err = capsys.readouterr().err
            assert rc == 1, (kind, at, argv[0], err)
            assert len(err.strip().splitlines()) == 1, (kind, at, argv[0], err)
            assert err.startswith(f"twomr {argv[0]}: error: "), err
        assert not (tmp_path / "r").exists()
        if k % 5:
            continue                      # salvage every fifth: a report takes a while
        rc = main(["report", str(copy), "--salvage", "--out", str(tmp_path / f"s{k}")])
        err = capsys.readouterr().err
        if rc == 0:
            salvaged += 1
            text = (tmp_path / f"s{k}" / "report.md").read_text()
            assert "salvaged" in text, text[:2000]
        else:
            assert len(err.strip().splitlines()) == 1, err
    assert salvaged >= 5, salvaged


def test_a_bag_without_crcs_still_reads_and_says_it_was_not_verified(lockstep_bag, tmp_path):
    import shutil
    import struct
    from twomr_sim.bags.bag_source import BagSource
    copy = tmp_path / "old"
    shutil.copytree(lockstep_bag, copy)
    mcap = next(copy.glob("*.mcap"))
    b = bytearray(mcap.read_bytes())
    for _, crc_at, _, _ in _chunk_spans(mcap):
        struct.pack_into("<I", b, crc_at, 0)                     # as rosbags writes them
    summary_start = struct.unpack_from("<Q", b, len(b) - 8 - 29 + 9)[0]
    struct.pack_into("<I", b, summary_start - 4, 0)              # DataEnd's CRC
    struct.pack_into("<I", b, len(b) - 8 - 4, 0)                 # and the summary's
    mcap.write_bytes(bytes(b))
    src = BagSource(copy)
    assert src.verified.checked == 0 and "not verified" in src.verified.describe()
    src.close()
    r = twomr("report", copy, "--out", tmp_path / "r")
    assert r.returncode == 0, r.stderr
    assert "not verified" in (tmp_path / "r" / "report.md").read_text()


def test_a_zstd_bag_reads_with_the_same_numbers_and_lz4_too(lockstep_bag, tmp_path):
    """bringup --record --compression zstd (and lz4): every chunk compressed and carrying
    the CRC of its records (the mcap library checks each), the file much smaller, and the
    report's numbers (zstd) equal to those of the uncompressed bag of the same lockstep
    run, read by the fast column reader (no fallback); a compression the storage cannot take,
    or one without a recording, is refused in one line."""
    import json
    from mcap.stream_reader import StreamReader
    from twomr_sim.bags.bag_source import BagSource
    assert twomr("report", lockstep_bag, "--out", tmp_path / "plain").returncode == 0
    (plain,) = json.loads((tmp_path / "plain" / "metrics.json").read_text()).values()
    for kind in ("zstd", "lz4"):
        bag = tmp_path / kind
        seconds = "10.0" if kind == "zstd" else "2.0"      # lz4: read, not reported
        r = twomr("bringup", "--lockstep", "--duration", seconds, "--params", PAPER_CONFIG,
                  "--record", bag, "--compression", kind)
        assert r.returncode == 0, r.stderr[-2000:]
        mcap = next(bag.glob("*.mcap"))
        with open(mcap, "rb") as f:
            chunks = [rec for rec in StreamReader(f, validate_crcs=True,
                                                  emit_chunks=True).records
                      if type(rec).__name__ == "Chunk"]
        with open(mcap, "rb") as f:                     # and every CRC it can check holds
            assert sum(1 for _ in StreamReader(f, validate_crcs=True).records)
        assert chunks and all(c.compression == kind and c.uncompressed_crc for c in chunks)
        src = BagSource(bag)
        assert src.verified.checked == len(chunks) and not src.verified.unverified
        assert sum(1 for _ in src.chunk_blocks({"/odom"})) == len(chunks)  # the fast path
        src.close()
        if kind == "lz4":
            continue
        size = sum(f.stat().st_size for f in bag.glob("*.mcap"))
        assert size < 0.4 * next(lockstep_bag.glob("*.mcap")).stat().st_size, size
        assert twomr("report", bag, "--out", tmp_path / f"r-{kind}").returncode == 0
        (got,) = json.loads((tmp_path / f"r-{kind}" / "metrics.json").read_text()).values()
        assert got == plain, kind             # the run's label (its folder) aside
    for argv in (["--storage", "sqlite3", "--record", tmp_path / "s"], []):
        r = twomr("bringup", "--lockstep", "--duration", "1", "--compression", "zstd", *argv)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
        assert "--compression zstd" in r.stderr
    assert not (tmp_path / "s").exists()


def test_replay_salvage_publishes_only_intact_chunks_and_says_what_it_left_out(
        lockstep_bag, tmp_path):
    """One chunk of a recorded bag damaged: replay refuses it (exit 1, nothing published);
    with --salvage it publishes the other chunks' messages only and says which it left
    out."""
    import shutil
    from twomr_sim.bags.bag_source import BagSource
    copy = tmp_path / "damaged"
    shutil.copytree(lockstep_bag, copy)
    target = next(copy.glob("*.mcap"))
    spans = _chunk_spans(target)
    data = bytearray(target.read_bytes())
    _, _, lo, hi = spans[len(spans) // 2]
    data[(lo + hi) // 2] ^= 0x04
    target.write_bytes(bytes(data))
    src = BagSource(lockstep_bag)
    total = sum(1 for _ in src.messages(set(src.topics)))
    src.close()
    r = twomr("replay", copy, "--wait", "0", "--rate", "100")
    assert r.returncode == 1 and "--salvage" in r.stderr and "replay:" not in r.stdout
    r = twomr("replay", copy, "--wait", "0", "--rate", "100", "--salvage")
    assert r.returncode == 0, r.stderr
    sent = int(re.search(r"replay: (\d+) messages", r.stdout).group(1))
    assert 0 < sent < total, (sent, total)
    assert f"chunk {len(spans) // 2 + 1} " in r.stdout and "CRC does not match" in r.stdout


def test_an_sqlite3_bag_proves_its_messages_too(tmp_path):
    """sqlite's own check covers the file's structure, not the bytes inside a message: the
    recorder stores each topic's message CRC in metadata.yaml and every reader checks it.
    20 random damages of a recorded sqlite3 bag (8 random bytes or a flipped bit): each is
    refused, or (damage where sqlite keeps no message) reads the very same messages."""
    import shutil
    from twomr_sim.bags.bag_source import BagError, BagSource
    from twomr_sim.bags.integrity import MESSAGES_CRC
    bag = tmp_path / "sq"
    r = twomr("bringup", "--lockstep", "--duration", "2.0", "--params", PAPER_CONFIG,
              "--storage", "sqlite3", "--record", bag)
    assert r.returncode == 0, r.stderr[-2000:]
    assert MESSAGES_CRC in (bag / "metadata.yaml").read_text()

    def messages(path):
        src = BagSource(path)
        try:
            return src.verified.describe(), list(src.messages(set(src.topics)))
        finally:
            src.close()
    said, good = messages(bag)
    assert "every message against the CRCs the recorder stored" in said, said
    db = next(bag.glob("*.db3"))
    data = db.read_bytes()
    copy = tmp_path / "damaged"
    shutil.copytree(bag, copy)
    target = next(copy.glob("*.db3"))
    rng = np.random.default_rng(3)
    refused = 0
    for k in range(20):
        b = bytearray(data)
        at = int(rng.integers(len(b) - 8))
        if k % 2:
            b[at:at + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        else:
            b[at] ^= 1 << int(rng.integers(8))
        target.write_bytes(bytes(b))
        try:
            _, got = messages(copy)
        except BagError:
            refused += 1
            continue
        assert got == good, (k, at)               # never silent wrong data
    assert refused >= 8, refused
