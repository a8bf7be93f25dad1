"""Each node alone over DDS with a scripted peer (in this process).

The expected values come from the same pure cores run here, so a node that
converts a message wrongly, loses a step or mixes up wheel order fails.
"""

import math

import pytest

from twomr_control.laws.controllers import make_controller
from twomr_control.parameters.table import defaults
from twomr_sim.engine.plant import Plant

from conftest import PAPER_CONFIG
from ros_helpers import (controller_peer, next_domain, odom_msg, ros_node, start_node,
                         write_params)

pytestmark = pytest.mark.dds
rclpy = pytest.importorskip("rclpy")

from geometry_msgs.msg import Twist, Vector3Stamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


@pytest.mark.parametrize("answers", ["stamped", "unstamped"])
def test_plant_lockstep_answers_bad_input_and_dead_man(tmp_path, answers):
    d = next_domain()
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG,
                       ["-p", "lockstep:=true", "-p", f"lockstep_answers:={answers}"])
    good = [0.0, -10.0, 10.0]
    # 20 good answers, then one of each bad kind (held: last good), then NaN
    # answers until the dead-man (input_timeout 0.1 s = 20 steps) applies 0 V
    # (a stamped answer always has three values: its bad kinds are the others)
    short = [1.0, 2.0] if answers == "unstamped" else [0.0, 0.0, -math.inf]
    script = [good] * 20 + [short, [0.0, math.nan, 0.0], [0.0, 30.0, 0.0]] + \
        [[math.inf, 0.0, 0.0]] * 30
    odoms = []
    try:
        with ros_node(d) as (node, spin):
            if answers == "stamped":
                pub = node.create_publisher(Vector3Stamped, "wheel_voltages_stamped", 10)
            else:
                pub = node.create_publisher(Float64MultiArray, "wheel_voltages", 10)

            def answer(msg):
                odoms.append(msg)
                k = len(odoms) - 1
                if k >= len(script):
                    return
                if answers == "unstamped":
                    pub.publish(Float64MultiArray(data=script[k]))
                    return
                m = Vector3Stamped(header=msg.header)
                m.vector.x, m.vector.y, m.vector.z = script[k]
                pub.publish(m)
            node.create_subscription(Odometry, "odom", answer, 10)
            assert spin(20.0, until=lambda: len(odoms) > len(script)), plant.log()
        assert plant.alive()
    finally:
        plant.stop()
    log = plant.log()
    for fragment in ("wrong length 2" if answers == "unstamped" else "non-finite value",
                     "non-finite value", "beyond the voltage limit 24 V", "applying 0 V"):
        assert fragment in log, log
    # stamps: one step_period apart, from 0
    stamps = [_stamp_ns(m) for m in odoms]
    assert stamps[:len(script) + 1] == [k * 5_000_000 for k in range(len(script) + 1)]
    m = odoms[5]
    assert (m.header.frame_id, m.child_frame_id) == ("odom", "base_link")
    # the parameters' diagonal (as ros2_controllers' names) plus the noise model's (off)
    assert m.pose.covariance[14] == 1e6 and m.pose.covariance[0] == 1e-3
    # the same steps offline: good x20, held x3 (bad), held until 0.1 s, then 0 V
    p = Plant(defaults("plant_node"))
    applied = [good] * 23
    t_good = 19 * 5_000_000        # the last good command arrived at step 19
    for k in range(23, len(script)):
        applied.append(good if k * 5_000_000 - t_good <= 100_000_000 else [0.0] * 3)
    for k, u in enumerate(applied):
        (_, _, _), tw = p.measure()
        o = odoms[k].twist.twist
        assert (o.linear.x, o.linear.y, o.angular.z) == tw, k
        p.step(u)
    assert odoms[30].twist.twist.linear.x > 0.0   # wheels 2, 3 opposite: forward


def test_trajectory_publishes_profile_then_stops(tmp_path):
    d = next_domain()
    params = write_params(tmp_path / "p.yaml", {"trajectory_node": {
        "profile": "segments", "duration": "0.6", "publish_period": "0.02",
        "segments": "[0.0, 0.1, 0.0, 0.0, 0.3, 0.0, -0.1, 0.5]"}})
    traj = start_node("trajectory_node", d, tmp_path, params)
    got = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Twist, "cmd_vel", got.append, 10)
            spin(20.0, until=lambda: len(got) > 60)
    finally:
        traj.stop()
    vals = [(m.linear.x, m.linear.y, m.angular.z) for m in got]
    assert (0.1, 0.0, 0.0) in vals and (0.0, -0.1, 0.5) in vals
    assert vals[-1] == (0.0, 0.0, 0.0)                       # stopped at the end
    first_zero = vals.index((0.0, 0.0, 0.0))
    assert all(v == (0.0, 0.0, 0.0) for v in vals[first_zero:])
    assert "profile finished" in traj.log()


def test_controller_holds_zero_then_matches_core(tmp_path):
    d = next_domain()
    # a long odom_timeout: the gaps between scripted messages are not a fault here
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG, ["-p", "odom_timeout:=30.0"])
    answers, states = [], []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Vector3Stamped, "controller_node/u", states.append, 10)
            odom_pub, cmd_pub = controller_peer(node, spin, lambda u: answers.append(tuple(u)))

            def odom(k, z):
                return odom_msg(k * 5_000_000, *z)

            odom_pub.publish(odom(0, (0.0, 0.0, 0.0)))         # no cmd_vel yet
            assert spin(5.0, until=lambda: len(answers) == 1)
            assert answers[0] == (0.0, 0.0, 0.0)
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = 0.05, 0.2
            cmd_pub.publish(cmd)
            spin(0.3)
            zs = [(0.01 * k, 0.001, 0.02 * k) for k in range(1, 8)]
            for k, z in enumerate(zs, start=1):
                odom_pub.publish(odom(k, z))
                assert spin(5.0, until=lambda: len(answers) == k + 1), ctrl.log()
            bad = odom(20, (math.nan, 0.0, 0.0))
            odom_pub.publish(bad)                              # ignored: no answer
            bad_cmd = Twist()
            bad_cmd.angular.z = math.inf
            cmd_pub.publish(bad_cmd)                           # ignored: reference kept
            odom_pub.publish(odom(3, (0.0, 0.0, 0.0)))          # older stamp: dropped
            spin(0.5)
            assert len(answers) == len(zs) + 1
        assert ctrl.alive()
    finally:
        ctrl.stop()
    core = make_controller(defaults("controller_node"))
    expected = [core.update(z, (0.05, 0.0, 0.2), 0.005).u for z in zs]
    assert answers[1:] == expected
    assert [(s.vector.x, s.vector.y, s.vector.z) for s in states] == expected
    assert [_stamp_ns(s) for s in states] == [k * 5_000_000 for k in range(1, 8)]
    log = ctrl.log()
    assert "holding 0 V: no cmd_vel yet" in log and "non-finite twist" in log
    assert "cmd_vel with a non-finite value" in log
    assert "older than the last one used" in log


def test_controller_timer_mode_computes_on_its_own_period(tmp_path):
    """Timer mode: one step of dt = control_period per tick with the latest odometry.

    No count of ticks per wall second (this machine is busy): each answer must be
    the next step of the core fed the held odometry with dt = 0.02 s, so a tick
    neither skips a step nor computes twice, however late it comes.
    """
    d = next_domain()
    ctrl = start_node("controller_node", d, tmp_path, PAPER_CONFIG,
                      ["-p", "mode:=timer", "-p", "control_period:=0.02",
                       "-p", "odom_timeout:=60.0", "-p", "cmd_vel_timeout:=600.0"])
    answers = []
    try:
        with ros_node(d) as (node, spin):
            odom_pub, cmd_pub = controller_peer(node, spin, lambda u: answers.append(tuple(u)))
            cmd = Twist()
            cmd.linear.x = 0.05
            cmd_pub.publish(cmd)
            spin(1.0)                             # the reference is in before odometry
            odom_pub.publish(Odometry())          # one odometry, held by the timer
            assert spin(30.0, until=lambda: sum(a != (0.0, 0.0, 0.0) for a in answers) >= 25)
    finally:
        ctrl.stop()
    steps = [a for a in answers if a != (0.0, 0.0, 0.0)]
    core = make_controller(defaults("controller_node"))
    expected = [core.update((0.0, 0.0, 0.0), (0.05, 0.0, 0.0), 0.02).u for _ in steps]
    assert steps == expected
