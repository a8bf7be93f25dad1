"""Every run-time parameter: a change is visible in the next outputs, or refused with a reason.

What a change does comes from the parameter table alone (``ParamSpec.change``
and ``laws``).  Each test runs two twins of a node in this process, feeds
them the same messages through their callbacks, changes the parameter on
one of them (``set_parameters``, the call ``ros2 param set`` ends in) and
compares what both publish next.  The table of cases must name every
run-time parameter: a new one without a case fails ``test_every_*``.
"""

from __future__ import annotations

import math

import pytest

from twomr_control.parameters.spec import FIXED
from twomr_control.parameters.table import NODES, spec_map

from ros_helpers import next_domain, odom_msg

pytestmark = pytest.mark.dds

rclpy = pytest.importorskip("rclpy")
from rclpy.parameter import Parameter  # noqa: E402


@pytest.fixture(scope="module")
def ctx():
    c = rclpy.Context()
    rclpy.init(context=c, domain_id=next_domain())
    yield c
    c.try_shutdown()


def _values(msg):
    """The numbers a published message carries, for comparing outputs."""
    for attr in ("data",):
        if hasattr(msg, attr):
            return tuple(msg.data)
    if hasattr(msg, "status"):
        return tuple((kv.key, kv.value) for kv in msg.status[0].values
                     if kv.key != "odom_stamp_ns")
    if hasattr(msg, "clock"):
        return (msg.clock.sec, msg.clock.nanosec)
    if hasattr(msg, "vector"):
        return (msg.vector.x, msg.vector.y, msg.vector.z)
    if hasattr(msg, "pose"):       # Odometry
        p, t = msg.pose.pose.position, msg.twist.twist
        return (p.x, p.y, msg.pose.pose.orientation.z, t.linear.x, t.linear.y, t.angular.z)
    body = msg.twist if hasattr(msg, "twist") else getattr(msg, "accel", msg)
    return (body.linear.x, body.linear.y, body.angular.z)


class Capture:
    """Stands in for a publisher with a subscriber: keeps what is published, in order."""

    def __init__(self, name, out):
        self.name, self.out = name, out

    def get_subscription_count(self):
        return 1

    def publish(self, msg):
        self.out.append((self.name, _values(msg)))


def _overrides(kv):
    return [Parameter(k, value=list(v) if isinstance(v, tuple) else v) for k, v in kv.items()]


def _set(node, name, value):
    return node.set_parameters(_overrides({name: value}))[0]


# ------------------------------------------------------------------ controller

class ControllerTwin:
    """A controller_node fed stamped messages directly, its outputs captured."""

    def __init__(self, ctx, overrides):
        from twomr_control.ros.controller_node import ControllerNode
        self.node = ControllerNode(argv=[], context=ctx, parameter_overrides=_overrides(
            {"cmd_vel_stamped": True, **overrides}))
        self.out = []
        self.node.voltage_pub = Capture("wheel_voltages", self.out)
        topics = self.node.state_topics
        topics.pubs = {k: Capture(k, self.out) for k in topics.pubs}
        # stamps a little in the past of the node clock (not "from the future")
        self.base = self.node.get_clock().now().nanoseconds - 10 ** 10

    def step(self, k, z, z_d, with_reference=True, seq=None):
        """One control step; ``seq``: the odometry's publication sequence number."""
        from geometry_msgs.msg import TwistStamped
        stamp = self.base + k * 5_000_000
        if with_reference:
            m = TwistStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp, 10 ** 9)
            m.twist.linear.x, m.twist.linear.y, m.twist.angular.z = z_d
            self.node._on_cmd_vel(m)
        info = None if seq is None else {"publication_sequence_number": seq}
        self.node._on_odom(odom_msg(stamp, *z), info)

    def close(self):
        self.node.destroy_node()


def _zero(k):
    return (0.0, 0.0, 0.0)


def _ref(k):
    return (0.05, 0.0, 0.2)


CONTROLLER_CASES = {
    # name: (law, overrides of both twins, new value, z(k), z_d(k)); hand reasons:
    "rho": ("aismc", {}, (8.0, 8.0, 16.0), _zero, _ref),            # u_eq has rho e
    # the reference's wheel speeds are not zero: u_f = f_s/alpha atan(k J z_d) appears
    "friction_compensation": ("pid", {}, "reference", _zero, _ref),
    "delta": ("aismc", {}, (0.01, 0.01, 0.1), _zero, _ref),         # sat(sigma/delta)
    "switching": ("aismc", {}, "tanh", _zero, _ref),                # |sigma/delta| < 1
    "ismc_gain": ("ismc", {}, (3.0, 3.0, 24.0), _zero, _ref),       # G sat(.)
    # w: |sigma_w| ~ 0.2 < eps 0.3, so abs holds a_hat_w and plestan lowers it
    "adaptation_law": ("aismc", {}, "plestan", _zero, _ref),
    # vx: |sigma_vx| = 0.05 > eps 0.025, so a_hat_vx grows at the rate g
    "adaptation_rate": ("aismc", {}, (200.0, 200.0, 3000.0), _zero, _ref),
    "adaptation_dead_zone": ("aismc", {}, (1.0, 1.0, 1.0), _zero, _ref),
    "a_hat_initial": ("aismc", {}, (2.0, 2.0, 9.0), _zero, _ref),    # reset: gain = 2
    # plestan inside the dead zone lowers a_hat_vx below 1; a_min 1 clamps it back
    "a_min": ("aismc", {"adaptation_law": "plestan"}, (1.0, 0.1, 1.0), _zero,
              lambda k: (0.01, 0.0, 0.1)),
    # a_hat_vx has grown above 1; a_max 1 clamps it
    "a_max": ("aismc", {}, (1.0, 1.0, 8.0), _zero, _ref),
    "pid_kp": ("pid", {}, (40.0, 40.0, 80.0), _zero, _ref),
    "pid_ki": ("pid", {}, (200.0, 200.0, 800.0), _zero, _ref),
    # the derivative acts on a measured twist that changes from step to step
    "pid_kd": ("pid", {}, (1.0, 1.0, 1.0), lambda k: (0.001 * k, 0.0, 0.002 * k), _ref),
    # a_hat_vx grows (|sigma_vx| > eps); the leak takes l (a_hat - a_min) dt off it
    "adaptation_leakage": ("aismc", {}, (10.0, 10.0, 10.0), _zero, _ref),
    # a measured twist that moves: an estimate trails it (the first step after the
    # change starts the estimator at the measurement, the second differs)
    "twist_filter": ("aismc", {}, "observer", lambda k: (0.001 * k, 0.0, 0.002 * k), _ref),
    "twist_filter_bandwidth": ("aismc", {"twist_filter": "lowpass"}, (5.0, 5.0, 5.0),
                               lambda k: (0.001 * k, 0.0, 0.002 * k), _ref),
    # a lowpass estimate trails a moving twist, so the two errors' integrals part
    "integral_error": ("aismc", {"twist_filter": "lowpass"}, "measurement",
                       lambda k: (0.001 * k, 0.0, 0.002 * k), _ref),
    # the observer's d_hat of a twist that moves unlike the model is not zero
    "disturbance_compensation": ("aismc", {"twist_filter": "observer"}, "observer",
                                 lambda k: (0.001 * k, 0.0, 0.002 * k), _ref),
    "voltage_limit": ("aismc", {}, 0.1, _zero, _ref),               # saturates
    # a ramping reference: (z_d[k] - z_d[k-1]) / dt = 0.2 / s^2, clipped to 0.01
    "max_reference_accel": ("aismc", {}, (0.01, 0.01, 0.01), _zero,
                            lambda k: (0.05 + 0.001 * k, 0.0, 0.2 + 0.001 * k)),
    # reference limits: the request (0.05, 0, 0.2) is above the new bound
    "max_velocity": ("pid", {}, (0.01, 0.01, 0.05), _zero, _ref),
    "max_acceleration": ("aismc", {}, (0.01, 0.01, 0.01), _zero, _ref),
    # both twins limit already (a loose bound they never reach), so the limited
    # reference follows a shrinking request until braking is bounded
    "max_deceleration": ("aismc", {"max_acceleration": (100.0, 100.0, 100.0)},
                         (0.01, 0.01, 0.01), _zero,
                         lambda k: (0.05 - 0.002 * k, 0.0, 0.2 - 0.01 * k)),
    # a request that speeds up faster and faster: its acceleration changes
    "max_jerk": ("aismc", {"max_acceleration": (100.0, 100.0, 100.0)}, (0.01, 0.01, 0.01),
                 _zero, lambda k: (0.05 + 0.0005 * k * k, 0.0, 0.2 + 0.001 * k * k)),
}
LIVE_CONTROLLER = ("odom_timeout", "cmd_vel_timeout", "extra_publisher_action")


def test_every_run_time_controller_parameter_has_a_case():
    runtime = {s.name for s in NODES["controller_node"] if s.change != FIXED}
    assert runtime == set(CONTROLLER_CASES) | set(LIVE_CONTROLLER)


@pytest.mark.parametrize("name", sorted(CONTROLLER_CASES))
def test_controller_change_is_visible_in_the_next_outputs(ctx, name):
    law, over, new, z, z_d = CONTROLLER_CASES[name]
    spec = spec_map("controller_node")[name]
    assert spec.used_by(law)
    twins = [ControllerTwin(ctx, {"controller": law, **over}) for _ in range(2)]
    try:
        for k in range(6):
            for tw in twins:
                tw.step(k, z(k), z_d(k))
        before = [list(tw.out) for tw in twins]
        assert before[0] == before[1]                   # twins so far
        res = _set(twins[1].node, name, new)
        assert res.successful, res.reason
        for k in range(6, 8):                           # the next two steps
            for tw in twins:
                tw.step(k, z(k), z_d(k))
        after = [tw.out[len(before[0]):] for tw in twins]
        assert after[0] != after[1], f"changing {name} to {new!r} changed no output"
    finally:
        for tw in twins:
            tw.close()


def test_odom_timeout_change_makes_the_watchdog_hold_zero(ctx):
    twins = [ControllerTwin(ctx, {"odom_timeout": 60.0}) for _ in range(2)]
    try:
        for tw in twins:
            tw.step(0, _zero(0), _ref(0))
        assert _set(twins[1].node, "odom_timeout", 1e-4).successful
        n = [len(tw.out) for tw in twins]
        for tw in twins:
            tw.node._watchdog()               # what the node's timer calls
        assert twins[0].out[n[0]:] == []      # 60 s: nothing to do
        assert ("wheel_voltages", (0.0, 0.0, 0.0)) in twins[1].out[n[1]:]
        assert twins[1].node.holding == "odometry timed out"
    finally:
        for tw in twins:
            tw.close()


def test_cmd_vel_timeout_change_holds_zero_on_the_next_step(ctx):
    twins = [ControllerTwin(ctx, {"cmd_vel_timeout": 600.0}) for _ in range(2)]
    try:
        for tw in twins:
            tw.step(0, _zero(0), _ref(0))
        assert _set(twins[1].node, "cmd_vel_timeout", 0.001).successful
        for tw in twins:
            tw.step(1, _zero(1), _ref(1), with_reference=False)   # reference 5 ms old
        assert twins[0].node.holding is None
        assert twins[1].node.holding == "cmd_vel older than 0.001 s"
        assert twins[1].out[-1][0] == "status" and twins[1].out[-2] == \
            ("wheel_voltages", (0.0, 0.0, 0.0))
    finally:
        for tw in twins:
            tw.close()


def test_cmd_vel_timeout_zero_disables_it_and_a_zero_stamp_is_now(ctx):
    """As ros2_controllers: cmd_vel_timeout 0 holds the last reference for ever, and a
    TwistStamped with stamp 0 is taken as stamped now (not as stale)."""
    from geometry_msgs.msg import TwistStamped
    tw = ControllerTwin(ctx, {"cmd_vel_timeout": 0.0})
    try:
        tw.step(0, _zero(0), _ref(0))
        tw.step(1000, _zero(1000), _ref(1000), with_reference=False)   # 5 s later
        assert tw.node.holding is None
        tw.node.refs.clear()
        m = TwistStamped()                               # header.stamp left 0
        m.twist.linear.x = 0.05
        tw.node._on_cmd_vel(m)
        assert tw.node.refs and tw.node.refs[-1][0] > 0
        # odometry stamped just after "now" (the twin's clock): that reference is in force
        tw.step(2100, _zero(2100), _ref(2100), with_reference=False)
        assert tw.node.holding is None
        assert [x for name, x in tw.out if name == "wheel_voltages"][-1] != (0.0, 0.0, 0.0)
    finally:
        tw.close()


def _intruders(ctx, topic, msg_type, n=2):
    """``n`` extra publishers on ``topic`` from a node of their own in this process."""
    node = rclpy.create_node("intruder", context=ctx)
    pubs = [node.create_publisher(msg_type, topic, 10) for _ in range(n)]
    return node, pubs


def test_controller_extra_publisher_action_hold_holds_zero_on_the_next_step(ctx):
    from nav_msgs.msg import Odometry
    twins = [ControllerTwin(ctx, {}) for _ in range(2)]
    intruder, _ = _intruders(ctx, "/odom", Odometry)
    try:
        # two live publishers: their sequence numbers interleave (10, 1, 11, 2, ...)
        for tw in twins:
            assert tw.node.watch.check()["odom"] == ["/intruder", "/intruder"]
            for k, seq in enumerate((10, 1, 11, 2)):
                tw.step(k, _zero(k), _ref(k), seq=seq)
        assert twins[0].node.holding is None and twins[1].node.holding is None   # warn
        assert _set(twins[1].node, "extra_publisher_action", "hold").successful
        for tw in twins:
            tw.step(4, _zero(4), _ref(4), seq=12)
        assert twins[0].node.holding is None
        assert twins[1].node.holding.startswith("more than one publisher on /odom (2 "
                                                "publishers: /intruder, /intruder)")
        assert twins[1].out[-2] == ("wheel_voltages", (0.0, 0.0, 0.0))
    finally:
        intruder.destroy_node()
        for tw in twins:
            tw.close()


def test_a_parameter_the_running_law_does_not_use_is_refused(ctx):
    tw = ControllerTwin(ctx, {"controller": "aismc"})
    try:
        res = _set(tw.node, "pid_kp", (1.0, 1.0, 1.0))
        assert not res.successful
        assert res.reason == ("pid_kp is used by pid, not by the running controller "
                              "'aismc': the change would do nothing")
        assert tw.node.params.values["pid_kp"] == (20.0, 20.0, 40.0)
        res = _set(tw.node, "ismc_gain", (1.0, 1.0, 1.0))
        assert not res.successful and "used by ismc" in res.reason
    finally:
        tw.close()


def _another_value(spec):
    """A valid value different from the default (for read-only checks)."""
    d = spec.default
    if spec.type == "bool":
        return not d
    if spec.type == "string":
        return next((c for c in spec.choices if c != d), d + "_x")
    if spec.type == "integer":
        return d + 1
    if spec.type == "double":
        return d * 0.5 if d > 0 else (spec.high if spec.high is not None else 1.0)
    if spec.type == "string[]":
        return tuple(x + "_x" for x in d)
    return tuple(x * 0.5 if x else 0.5 for x in d)


@pytest.mark.parametrize("node_name", sorted(NODES))
def test_read_only_parameters_are_refused_with_the_reason(ctx, node_name):
    from twomr_control.ros.controller_node import ControllerNode
    from twomr_control.ros.trajectory_node import TrajectoryNode
    from twomr_sim.ros.plant_node import PlantNode
    cls = {"controller_node": ControllerNode, "trajectory_node": TrajectoryNode,
           "plant_node": PlantNode}[node_name]
    node = cls(argv=[], context=ctx)
    try:
        fixed = [s for s in NODES[node_name] if s.change == FIXED]
        assert fixed
        for spec in fixed:
            before = node.params.values[spec.name]
            res = _set(node, spec.name, _another_value(spec))
            assert not res.successful, spec.name
            assert "read-only" in res.reason, (spec.name, res.reason)
            assert node.params.values[spec.name] == before
            assert node.describe_parameter(spec.name).read_only, spec.name
    finally:
        node.destroy_node()


# ----------------------------------------------------------------------- plant

class PlantTwin:
    """A lockstep plant_node stepped by calling its voltage callback directly.

    Unstamped answers: the malformed and interleaved messages the cases need are
    Float64MultiArray ones (stamped pairing has its own tests in test_node_logic).
    """

    def __init__(self, ctx, overrides):
        from twomr_sim.ros.plant_node import PlantNode
        self.node = PlantNode(argv=[], context=ctx, parameter_overrides=_overrides(
            {"lockstep": True, "lockstep_answers": "unstamped", **overrides}))
        self.out = []
        self.node.odom_pub = Capture("odom", self.out)
        self.node.clock_pub = Capture("clock", self.out)
        self.node._publish()                # odometry k = 0 waits for its answer

    def step(self, u, seq=None):
        """Answer the waiting odometry with ``u``; ``seq``: publication sequence number."""
        from std_msgs.msg import Float64MultiArray
        info = None if seq is None else {"publication_sequence_number": seq}
        self.node._on_voltages(Float64MultiArray(data=list(u)), info)

    def close(self):
        self.node.destroy_node()


U = (2.0, -1.0, 3.0)
PLANT_CASES = {
    # name: (overrides of both twins, new value, voltages per step)
    "disturbance_amplitude": ({"disturbance_t_start": 0.0}, 10.0, [U] * 3),
    "disturbance_omega": ({"disturbance_t_start": 0.0}, 300.0, [U] * 3),
    "disturbance_phase": ({"disturbance_t_start": 0.0}, math.pi / 2, [U] * 3),
    "disturbance_t_start": ({"disturbance_t_start": 0.0}, 20.0, [U] * 3),
    "disturbance_t_end": ({"disturbance_t_start": 0.0}, 0.0, [U] * 3),
    "disturbance_direction": ({"disturbance_t_start": 0.0}, (1.0, 0.0, 0.0), [U] * 3),
    # a malformed message is ignored and the last good command held, until the
    # dead-man's input_timeout (0.1 s = 20 steps) passes: 1 ms trips it at once
    "input_timeout": ({}, 0.001, [(1.0, 2.0)] * 3),
    "odom_twist_noise_std": ({}, (0.1, 0.1, 0.1), [U] * 3),
    "odom_pose_noise_std": ({}, (0.1, 0.1, 0.1), [U] * 3),
    "paused": ({}, True, [U] * 3),                  # no step, no odometry
    # with two publishers on wheel_voltages (made by the test): hold applies 0 V, warn
    # applies the command
    "extra_publisher_action": ({"extra_publisher_action": "hold"}, "warn", [U] * 4),
}


def test_every_run_time_plant_parameter_has_a_case():
    runtime = {s.name for s in NODES["plant_node"] if s.change != FIXED}
    assert runtime == set(PLANT_CASES)


@pytest.mark.parametrize("name", sorted(PLANT_CASES))
def test_plant_change_is_visible_in_the_next_odometry(ctx, name):
    from std_msgs.msg import Float64MultiArray
    over, new, volts = PLANT_CASES[name]
    twins = [PlantTwin(ctx, over) for _ in range(2)]
    intruder = None
    if name == "extra_publisher_action":
        intruder, _ = _intruders(ctx, "/wheel_voltages", Float64MultiArray)
        for tw in twins:
            assert tw.node.watch.check()
    try:
        for tw in twins:
            tw.step(U)                      # one good command first
        assert twins[0].out == twins[1].out
        res = _set(twins[1].node, name, new)
        assert res.successful, res.reason
        n = len(twins[0].out)
        # (with intruders: the messages of two live publishers interleave)
        seqs = [20, 1, 21, 2] if intruder is not None else [None] * len(volts)
        for u, seq in zip(volts, seqs):
            for tw in twins:
                tw.step(u, seq)
        assert twins[0].out[n:] != twins[1].out[n:], f"{name} := {new!r} changed nothing"
    finally:
        if intruder is not None:
            intruder.destroy_node()
        for tw in twins:
            tw.close()


# ------------------------------------------------------------------ trajectory

def test_the_trajectory_has_one_run_time_parameter_and_paused_stops_publishing(ctx):
    from twomr_control.ros.trajectory_node import TrajectoryNode
    runtime = {s.name for s in NODES["trajectory_node"] if s.change != FIXED}
    assert runtime == {"paused"}
    node = TrajectoryNode(argv=[], context=ctx,
                          parameter_overrides=_overrides({"wait_for_subscriber": False}))
    out = []
    node.pub = Capture("cmd_vel", out)
    try:
        node._on_timer()
        assert len(out) == 1
        assert _set(node, "paused", True).successful
        node._on_timer()
        assert len(out) == 1                # nothing while paused
        assert _set(node, "paused", False).successful
        node._on_timer()
        assert len(out) == 2
    finally:
        node.destroy_node()
