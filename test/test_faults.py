"""Faults over DDS: parameter attacks, malformed messages, dying nodes, a starved CPU."""

import math
import multiprocessing
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from twomr_control.parameters.spec import BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING
from twomr_control.parameters.table import NODES
from twomr_sim.system.processes import OVERRAN

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, controller_peer, next_domain, odom_msg, ros_env, ros_node,
                         service_answer, start_node, wait_for)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.parameter import Parameter, parameter_value_to_python  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


def attacks(spec):
    """Values that must all be refused for ``spec``: wrong type, out of range, NaN."""
    out = []
    if spec.type == DOUBLE:
        out += ["fast", [1.0, 2.0], math.nan, math.inf]
        if spec.high is not None:
            out.append(spec.high * 10 + 1.0)
        if spec.low is not None:
            out.append(spec.low - 1.0 - abs(spec.low))
    elif spec.type == DOUBLE_ARRAY:
        out += ["fast", 1.0, [1.0] * ((spec.length or 4) + 1), [math.nan] * (spec.length or 4)]
        if spec.high is not None:
            out.append([spec.high * 10 + 1.0] * (spec.length or 4))
    elif spec.type == STRING:
        out += [3.0, True] + (["no-such-choice"] if spec.choices else [])
    elif spec.type == BOOL:
        out += ["yes", 1.0]
    elif spec.type == INTEGER:
        out += ["x", 2.5, int(spec.high) + 1]
    return out


@pytest.mark.parametrize("node", list(NODES))
def test_every_parameter_refuses_wrong_types_ranges_and_nan(tmp_path, node):
    d = next_domain()
    proc = start_node(node, d, tmp_path, PAPER_CONFIG)
    try:
        with ros_node(d) as (peer, spin):
            client = AsyncParameterClient(peer, f"/{node}")
            assert spin(15.0, until=client.services_are_ready)
            names = [s.name for s in NODES[node]]
            got = service_answer(spin, lambda: client.get_parameters(names), node)
            before = [parameter_value_to_python(v) for v in got.values]
            refused = 0
            for spec in NODES[node]:
                for bad in attacks(spec):
                    res = service_answer(spin, lambda: client.set_parameters(
                        [Parameter(spec.name, value=bad)]), f"{node}.{spec.name}").results[0]
                    assert not res.successful, (spec.name, bad)
                    assert res.reason, (spec.name, bad)
                    refused += 1
            got = service_answer(spin, lambda: client.get_parameters(names), node)
            after = [parameter_value_to_python(v) for v in got.values]
            assert [list(x) if isinstance(x, (list, tuple)) else x for x in after] == \
                [list(x) if isinstance(x, (list, tuple)) else x for x in before]
        assert proc.alive() and refused > 3 * len(names)
    finally:
        proc.stop()


def _finite_odom(msgs):
    return all(math.isfinite(v) for m in msgs for v in (
        m.pose.pose.position.x, m.pose.pose.position.y, m.twist.twist.linear.x,
        m.twist.twist.angular.z))


def test_malformed_voltages_to_the_plant(tmp_path):
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    kinds = {"wrong length": [1.0, 2.0], "empty": [], "NaN": [math.nan, 0.0, 0.0],
             "Inf": [0.0, -math.inf, 0.0], "1e308": [1e308, 0.0, 0.0]}
    odom = []
    try:
        with ros_node(d) as (node, spin):
            pub = node.create_publisher(Float64MultiArray, "wheel_voltages", 10)
            node.create_subscription(Odometry, "odom", odom.append, 100)
            assert spin(15.0, until=lambda: pub.get_subscription_count() > 0 and odom)
            for data in kinds.values():
                for _ in range(50):                     # a flood of each kind
                    pub.publish(Float64MultiArray(data=data))
                spin(0.1)
            spin(0.5)
        assert plant.alive()
    finally:
        plant.stop()
    log = plant.log()
    for fragment in ("wrong length 2", "empty message", "non-finite value", "beyond the "
                     "voltage limit"):
        assert fragment in log, fragment
    assert log.count("ignoring a wheel_voltages message") <= 10   # rate-limited, not 250
    assert _finite_odom(odom) and max(abs(m.twist.twist.linear.x) for m in odom) < 1e-9


def test_malformed_odometry_and_cmd_vel_to_the_controller(tmp_path):
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG,
                      ["-p", "odom_timeout:=30.0", "-p", "cmd_vel_timeout:=30.0"])
    volts = []
    try:
        with ros_node(d) as (node, spin):
            odom_pub, cmd_pub = controller_peer(node, spin, volts.append, depth=100)
            now = time.time_ns()
            odom = odom_msg
            cmd = Twist()
            cmd.linear.x = 0.05
            cmd_pub.publish(cmd)
            spin(0.3)
            odom_pub.publish(odom(now))                      # a good one first
            spin(0.3)
            table = [odom(now + 10 ** 6, math.nan), odom(now + 2 * 10 ** 6, math.inf),
                     odom(now + 3 * 10 ** 6, 1e308), odom(0), odom(now + 10 ** 15)]
            for m in table:
                for _ in range(20):
                    odom_pub.publish(m)
                spin(0.1)
            for bad in (math.nan, math.inf, 1e308):
                c = Twist()
                c.angular.z = bad
                cmd_pub.publish(c)
                spin(0.1)
            cmd_pub.publish(cmd)                                 # still works afterwards
            spin(0.2)
            odom_pub.publish(odom(time.time_ns()))
            spin(0.5)
        assert ctrl.alive()
    finally:
        ctrl.stop()
    log = ctrl.log()
    for fragment in ("non-finite twist", "older than the last one used", "ahead of this "
                     "node's clock", "controller refused its input", "cmd_vel with a "
                     "non-finite value"):
        assert fragment in log, fragment
    assert all(math.isfinite(u) and abs(u) <= 24.0 for v in volts for u in v)
    assert len(volts) >= 2 and any(v != [0.0, 0.0, 0.0] for v in volts[-1:])


def _stamp(m) -> float:
    return m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec


def _recent(odom, seconds):
    """Forward speeds of the odometry stamped in the last ``seconds`` (by its stamps:
    on a busy machine the messages a peer received need not be the last ones sent)."""
    if not odom:
        return []
    end = _stamp(odom[-1])
    return [m.twist.twist.linear.x for m in odom[-2000:] if _stamp(m) > end - seconds]


def _track(node, spin, odom, seconds):
    """Spin and return the mean forward speed over the last second of stamps."""
    spin(seconds)
    recent = _recent(odom, 1.0)
    return float(np.mean(recent)) if recent else float("nan")


def _held(odom, target=0.05, tol=0.005):
    """The mean forward speed of the last second of stamps within ``tol`` of ``target``."""
    recent = _recent(odom, 1.0)
    return len(recent) > 20 and abs(float(np.mean(recent)) - target) < tol


def _zero_volt_moments(plant, ctrl) -> int:
    """How often the plant's dead-man or one of the controller's input timeouts (odometry,
    cmd_vel) began a 0 V stop so far: each logs its stops."""
    return plant.log().count("applying 0 V") + ctrl.log().count("holding 0 V")


def _tracking(odom, target=0.05, tol=0.005):
    """The last half second of stamps all within ``tol`` of ``target`` (settled, not a
    crossing on the way up)."""
    recent = _recent(odom, 0.5)
    return len(recent) > 10 and all(abs(v - target) < tol for v in recent)


#: Fast DDS's shared-memory transport can leave a process that outlived a SIGKILLed peer
#: writing into the dead peer's port when a new process takes the same port: the restarted
#: controller then receives nothing from the plant (seen once in a CI run: no odometry,
#: no voltages, for the whole minute). On UDP the same can happen, more rarely (see the
#: test); the nodes' behaviour under test (dead-man, resume) is the same on either
#: transport. twomr_msgs_docs/reliability.md tells users who respawn crashed nodes.
RESPAWN_SAFE = {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}


def _udp_ports(pid: int) -> list:
    """The UDP ports process ``pid`` has bound (ss of iproute2; none without it)."""
    try:
        out = subprocess.run(["ss", "-uapnH"], capture_output=True, text=True).stdout
    except FileNotFoundError:
        return []
    return sorted({int(line.split()[3].rsplit(":", 1)[1]) for line in out.splitlines()
                   if f"pid={pid}," in line})


def _hold(ports) -> list:
    """Bind the killed participant's own UDP ports (below the ephemeral range) so that the
    new process cannot take them over: return the sockets."""
    socks = []
    for port in ports:
        if port < 32768:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            try:
                sock.bind(("0.0.0.0", port))
            except OSError:             # taken again already: nothing to hold
                sock.close()
                continue
            socks.append(sock)
    return socks


def test_controller_killed_and_restarted(tmp_path):
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG, env=RESPAWN_SAFE)
    params = tmp_path / "const.yaml"
    params.write_text("trajectory_node:\n  ros__parameters:\n    profile: constant\n"
                      "    duration: 1000.0\n    constant_twist: [0.05, 0.0, 0.0]\n")
    traj = start_node("trajectory_node", d, tmp_path, params, env=RESPAWN_SAFE)
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG, env=RESPAWN_SAFE)
    (tmp_path / "again").mkdir()
    odom, plant_status = [], []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Odometry, "odom", odom.append, 1000)
            node.create_subscription(DiagnosticArray, "/diagnostics", lambda m: (
                plant_status.extend({kv.key: kv.value for kv in s.values} for s in m.status
                                    if s.name.endswith(": plant"))), 10)
            assert spin(20.0, until=lambda: len(odom) > 400 and _tracking(odom)
                        and plant_status), "no tracking at the start"
            misses_before = int(plant_status[-1]["deadline_misses"])
            ports_killed = _udp_ports(ctrl.p.pid)
            t_kill = time.monotonic()
            ctrl.p.kill()                                # SIGKILL mid-run
            ctrl.p.wait()
            assert spin(10.0, until=lambda: "applying 0 V" in plant.log())
            dead_man = time.monotonic() - t_kill
            assert spin(10.0, until=lambda: plant_status[-1]["dead_man"] == "true")
            misses_after = int(plant_status[-1]["deadline_misses"])
            v_stopped = _track(node, spin, odom, 2.0)
            # Fast DDS (2.14, UDP too) can leave the running writers unable to feed a new
            # participant on the killed one's ports (a new process takes the lowest free
            # participant id: the killed one's): seen in 5 of 140 restarts beside two CPU
            # hogs, 20 s after the kill too, and three restarts in a row got nothing
            # (reliability.md). The test holds those ports, so the new process takes others
            # (80 of 80 restarts so beside two hogs tracked again).
            held = _hold(ports_killed)
            ctrl2 = start_node("controller_node", d, tmp_path / "again", PAPER_CONFIG,
                               env=RESPAWN_SAFE)
            t_restart = time.monotonic()
            try:
                # a new process on a busy machine: imports, discovery, then the robot
                # accelerates from rest again (integral and gains start over)
                assert spin(60.0, until=lambda: _tracking(odom)), (
                    f"no tracking after the restart, {t_restart - t_kill:.1f} s after the kill; "
                    f"UDP ports of the killed controller {ports_killed}, of the new one "
                    f"{_udp_ports(ctrl2.p.pid)}, plant {_udp_ports(plant.p.pid)}, trajectory "
                    f"{_udp_ports(traj.p.pid)}: " + ctrl2.log()[-1500:]
                    + " | plant: " + plant.log()[-1500:])
                print(f"tracking {time.monotonic() - t_restart:.1f} s after the restart, "
                      f"{t_restart - t_kill:.1f} s after the kill; ports {ports_killed} -> "
                      f"{_udp_ports(ctrl2.p.pid)}")
                zeros = _zero_volt_moments(plant, ctrl2)
                v_again = _track(node, spin, odom, 2.0)
                if abs(v_again - 0.05) >= 0.005:
                    # Tracking again, then slower: only a safety stop may do that. A
                    # machine too busy to deliver within the timeouts makes the plant's
                    # dead-man or a controller input timeout apply 0 V for a
                    # moment (as designed, each logs it); the robot must then come back.
                    assert _zero_volt_moments(plant, ctrl2) > zeros, (
                        f"{v_again:.4f} m/s after tracking, no dead-man or watchdog moment: "
                        + ctrl2.log()[-1500:] + " | plant: " + plant.log()[-1500:])
                    assert spin(30.0, until=lambda: _held(odom)), ctrl2.log()[-1500:]
                    v_again = _track(node, spin, odom, 0.0)
            finally:
                ctrl2.stop()
                for sock in held:
                    sock.close()
    finally:
        for p in (plant, traj, ctrl):
            p.stop()
    # input_timeout 0.1 s + the log; the dead-man acts at the plant's first step after
    # the timeout, so a machine too busy to run that step on time (the plant counts
    # such steps as deadline misses) delays it by as much
    assert dead_man < 1.0 or misses_after > misses_before, (dead_man, misses_before)
    assert abs(v_stopped) < 0.01                       # 0 V: friction stops the robot
    assert abs(v_again - 0.05) < 0.005


HANGING_NODE = """
import sys, threading, time
import rclpy
from rclpy.node import Node
from twomr_control.ros.node_process import spin
rclpy.init()
node = Node("hanging")
if sys.argv[1] != "callback":                   # destroy_node never returns
    node.destroy_node = lambda: time.sleep(60)
else:                                           # a callback that never returns
    node.create_timer(0.05, lambda: time.sleep(60))
if sys.argv[1] == "late_teardown":
    # the race a busy machine makes, forced: the main thread reaches the teardown
    # after the traceback was due (4.5 s after the deadline's watcher armed it, as the
    # context stopped) and before the deadline (5 s)
    inner = rclpy.spin
    def late_spin(node):
        try:
            inner(node)
        finally:
            while any(t.name == "shutdown-deadline" for t in threading.enumerate()):
                time.sleep(0.01)                # until the watcher has armed it
            time.sleep(4.7)
    rclpy.spin = late_spin
print("spinning", flush=True)
spin(node)                                      # the nodes' own grace, 5 s
"""


@pytest.mark.parametrize("where", ["teardown", "callback", "late_teardown"])
def test_a_node_whose_shutdown_hangs_still_exits_after_the_grace(tmp_path, where):
    """SIGTERM: a hung DDS teardown or callback prints where it hangs and ends by SIGALRM
    at the grace (a supervisor tells it from a crash), not a hang; where it hangs is
    printed even when the main thread got to the teardown after the traceback was due."""
    p = subprocess.Popen([sys.executable, "-c", HANGING_NODE, where], env=ros_env(next_domain()),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "spinning"
        time.sleep(0.3)
        p.terminate()
        # 5 s grace: a loaded CI machine once took over 1.5 s to leave rclpy.spin after
        # the SIGTERM (with a 2-s grace the traceback then showed spin); 30 s bounds it
        _, err = p.communicate(timeout=30)
    finally:
        p.kill()
    assert p.returncode == -signal.SIGALRM == OVERRAN, (p.returncode, err)
    dumps = err.split("Timeout (")
    assert len(dumps) > 1 and "in <lambda>" in dumps[-1], err   # where it hung, last printed
    if where == "late_teardown":      # the traceback due at 4.5 s came first, then the moved one
        assert err.count("Timeout (") == 2 and "in late_spin" in dumps[1], err


def test_bring_up_counts_a_node_its_shutdown_deadline_ended_as_stopped_not_failed():
    """After the stop, a node that ended by its own deadline (its DDS teardown hung: seen
    once in CI, trajectory_node in destroy_node under load) is a warning, not a failure;
    before the stop the same end is a death."""
    from twomr_control.ros.node_process import SHUTDOWN_OVERRAN
    from twomr_sim.system.processes import INTERRUPTED, NodeProcesses
    assert -SHUTDOWN_OVERRAN == OVERRAN
    procs = NodeProcesses(dict(os.environ), quiet=True)
    procs.start({"overran": [sys.executable, "-c", "import os, signal, time; "
                             "os.kill(os.getpid(), signal.SIGALRM); time.sleep(30)"],
                 "crashed": [sys.executable, "-c", "raise SystemExit(1)"],
                 "clean": [sys.executable, "-c", "pass"],
                 # the stop's SIGINT reached it while it was being built (seen beside
                 # three busy loops: plant_node had not logged its start line yet)
                 "interrupted": [sys.executable, "-c", f"raise SystemExit({INTERRUPTED})"],
                 # ... or while its interpreter was still importing (no handler of ours yet)
                 "importing": [sys.executable, "-c", "raise KeyboardInterrupt"]})
    for p in procs.procs.values():
        p.wait(30)
    assert INTERRUPTED == 130
    assert procs.procs["importing"].returncode == -signal.SIGINT
    assert procs.overran() == ["overran"]
    assert procs.deaths(failed_only=True) == ["crashed exited with status 1"]
    assert procs.dead(failed_only=True) == {"crashed": 1}
    assert len(procs.deaths()) == 5           # during the run every end is a death
    from twomr_control.ros.node_process import SHUTDOWN_GRACE
    from twomr_sim.ros.bringup import Outcome
    said = Outcome(0, "duration", None, (), None, 1.0, None, overran=("overran",)).lines()
    assert said[1] == ("warning: overran stopped as asked, but its middleware teardown did "
                       f"not end within {SHUTDOWN_GRACE:g} s and its shutdown deadline ended "
                       "it (SIGALRM); the run is complete"), said


INTERRUPTED_BEFORE_SPIN = """
import os, signal, sys, threading
import rclpy
from rclpy.node import Node as RclpyNode
from twomr_control.ros import node_process
where = sys.argv[1]
class Node(RclpyNode):
    def __init__(self, argv):
        super().__init__("interrupted_before_spin")
    def destroy_node(self):
        print("destroyed", flush=True)
        super().destroy_node()
def ctrl_c_here():
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(10000000):
        pass                       # the KeyboardInterrupt is raised in here
    raise AssertionError("no KeyboardInterrupt")
if where == "deadline":            # as the spin's deadline starts its watcher thread
    start = threading.Thread.start
    def start_then_ctrl_c(self):
        start(self)
        if self.name == "shutdown-deadline":
            threading.Thread.start = start
            ctrl_c_here()
    threading.Thread.start = start_then_ctrl_c
elif where == "before_spin":       # between the node's construction and the spin
    inner = node_process.spin
    def late(node, *a):
        node_process.spin = inner
        ctrl_c_here()
    node_process.spin = late
elif where == "init":              # inside rclpy.init
    inner_init = rclpy.init
    def init(*a, **k):
        inner_init(*a, **k)
        ctrl_c_here()
    rclpy.init = init
node_process.node_main(Node, "trajectory_node", "a test node")([sys.argv[0]])
print("returned", flush=True)
"""


@pytest.mark.parametrize("where,status", [("deadline", 0), ("before_spin", 130), ("init", 130)])
def test_a_ctrl_c_before_the_spin_guards_itself_is_a_clean_stop(where, status):
    """The stop's SIGINT, forced into each instant between rclpy.init and the spin's own
    guard (seen beside three busy loops: bring-up ended 1, not 130, counting controller_node,
    killed by the SIGINT as its spin started its deadline thread, as a death): the node
    ends 0 (it was spinning: destroyed) or 130 (before it spun), never by the signal."""
    p = subprocess.run([sys.executable, "-c", INTERRUPTED_BEFORE_SPIN, where],
                       env=ros_env(next_domain()), capture_output=True, text=True, timeout=60)
    assert p.returncode == status, (p.returncode, p.stderr)
    assert "Traceback" not in p.stderr, p.stderr
    if where == "deadline":
        assert p.stdout.split() == ["destroyed", "returned"], p.stdout


INTERRUPTED_INSIDE_RCLPY = """
import os, signal, sys
import rclpy
from rclpy.signals import SignalHandlerOptions
from twomr_control.ros.node_process import note_sigint, spin
if sys.argv[1] == "noted":
    note_sigint()
# without rclpy's handlers the context never shuts down by itself: the race is forced
# (rclpy's handler shuts it down from another thread, later on a busy machine)
rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
node = rclpy.create_node("interrupted")
def tick():
    try:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100000):
            pass                # the KeyboardInterrupt is raised in here
    except KeyboardInterrupt:   # what rclpy's C++ makes of one that lands inside it
        raise RuntimeError("Unable to convert call argument '0' to Python object") from None
node.create_timer(0.05, tick)
print("spinning", flush=True)
spin(node)
"""


@pytest.mark.parametrize("noted", [True, False])
def test_a_ctrl_c_that_lands_inside_rclpy_still_ends_the_node_cleanly(noted):
    """A SIGINT whose KeyboardInterrupt comes out of rclpy's C++ as another error (seen
    once in CI: controller_node ended with status 1 and "Unable to convert call argument
    '0' to Python object" when bring-up stopped it under a CPU hog): with note_sigint, as
    every node's entry point has it, the node ends with status 0 and no traceback even
    while its context still looks fine; without, the same error is a crash."""
    p = subprocess.run([sys.executable, "-c", INTERRUPTED_INSIDE_RCLPY,
                        "noted" if noted else "plain"], env=ros_env(next_domain()),
                       capture_output=True, text=True, timeout=60)
    if noted:
        assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    else:
        assert p.returncode == 1 and "Unable to convert call argument" in p.stderr, p.stderr


def test_a_controller_that_never_gets_odometry_says_so(tmp_path):
    """Five seconds without any measurement or cmd_vel: one warning per input, naming it."""
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    try:
        assert wait_for(lambda: "no odom message" in ctrl.log(), 30.0), ctrl.log()
        time.sleep(1.0)
        log = ctrl.log()
    finally:
        ctrl.stop()
    assert "nobody publishes /odom" in log and log.count("no odom message") == 1, log
    assert "nobody publishes /cmd_vel" in log and log.count("no cmd_vel message") == 1, log


def test_plant_dies_controller_holds_zero_without_busy_loop(tmp_path):
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    traj = start_node("trajectory_node", d, tmp_path, PAPER_CONFIG)
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG)
    volts = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Float64MultiArray, "wheel_voltages",
                                     lambda m: volts.append(list(m.data)), 100)
            assert spin(20.0, until=lambda: len(volts) > 200)
            plant.p.kill()
            plant.p.wait()
            assert wait_for(lambda: "odometry timed out" in ctrl.log(), 5.0)
            spin(0.5)
            n0 = len(volts)
            cpu0 = _cpu_seconds(ctrl.p.pid)
            spin(3.0)
            cpu = _cpu_seconds(ctrl.p.pid) - cpu0
            n = len(volts) - n0
        assert ctrl.alive()
    finally:
        for p in (traj, ctrl):
            p.stop()
    assert n > 0 and all(v == [0.0, 0.0, 0.0] for v in volts[-n:]), volts[-5:]
    # zeros on the 200 Hz watchdog: some, and never more than its period allows in
    # 3 s (600) with slack, not a flood; how many exactly depends on the load
    assert 0 < n < 900, n
    assert cpu < 1.5, f"controller used {cpu:.2f} s of CPU in 3 s holding zero"
    assert "Traceback" not in ctrl.log()


def _cpu_seconds(pid):
    with open(f"/proc/{pid}/stat") as fh:
        f = fh.read().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / 100.0     # utime + stime, clock ticks


def _burn(stop):
    while not stop.is_set():
        pass


@pytest.mark.slow
def test_cpu_starvation_lockstep_unchanged_real_time_reports_misses(tmp_path, paper_scenario):
    from twomr_sim.bags.reader import read_run
    from twomr_sim.engine.simulator import simulate
    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=_burn, args=(stop,)) for _ in range(2)]
    for b in burners:
        b.start()
    try:
        d = next_domain()
        bag = tmp_path / "bag"
        r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "5.0",
                            "--params", str(PAPER_CONFIG), "--record", str(bag)],
                           env=ros_env(d), capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        dds, _ = read_run(bag)
        off = simulate(paper_scenario, "aismc", 5.0)
        for c in ("x", "y", "vx", "w", "u1", "u2", "u3", "sigma_w", "a_hat_w"):
            assert np.array_equal(dds[c], off[c]), c            # bit for bit, under load
        # real time at 5 kHz on a starved machine (a 200-us budget per tick, which rclpy
        # alone nearly fills): it misses deadlines and must say so
        plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG,
                           ["-p", "step_period:=0.0002", "-p", "integration_step:=0.0002"])
        time.sleep(6.0)
        plant.stop()
        assert "deadline misses so far" in plant.log(), plant.log()[-2000:]
    finally:
        stop.set()
        for b in burners:
            b.join()
