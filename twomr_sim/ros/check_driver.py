"""``twomr check-driver``: drive whatever answers on odom / wheel_voltages through the tests.

The sequence (wall time, commands re-sent every :data:`COMMAND_PERIOD`):

1. 0 V for ``stream`` seconds: the odometry stream is judged (rate, stamps,
   jitter, frames, finite values) and its noise at rest measured;
2. ``volts`` on each wheel alone for ``pulse`` seconds, each followed by
   ``rest`` seconds of 0 V: the response matrix, hence the wiring;
3. two combinations, ``[V, V, V]`` and ``[V, -V, 0]``: superposition;
4. ``[V, V, V]``, then no commands at all: the base must stop (dead-man);
5. 0 V.

When the base moved with no command (an outside force) so that a motion check
could not be judged, the sequence runs again, up to ``attempts`` runs in all.
Ctrl-C at any point sends 0 V and ends.  The analysis is
:mod:`twomr_sim.commissioning.driver_check`; this module only sends, listens and keeps time.
"""

from __future__ import annotations

import time

import numpy as np

from ..commissioning import busy_machine, driver_check
from ..commissioning.checks import Check, failed, unjudged
from ..commissioning.driver_check import NothingAnswers, Options

#: [s] between two voltage messages: well inside the contract's input_timeout (0.1 s).
COMMAND_PERIOD = 0.02


class _Runner:
    def __init__(self, node, executor, opts: Options, should_stop):
        from nav_msgs.msg import Odometry
        from rclpy.qos import QoSProfile, qos_profile_sensor_data
        from std_msgs.msg import Float64MultiArray
        self.node, self.executor, self.opts, self.should_stop = node, executor, opts, should_stop
        self.samples = []
        qos = qos_profile_sensor_data if opts.best_effort else QoSProfile(depth=50)
        from twomr_control.robot.kinematics import layout_jacobian
        from twomr_control.ros.voltage_messages import voltage_type, volts_of
        self._volts_of = volts_of       # bound once: applied_voltages comes every period
        #: the configured J_b: N wheels, their pushes
        self.J = layout_jacobian(opts.layout)
        self.zero_volts = (0.0,) * len(self.J)
        if opts.measurement == driver_check.JOINT_STATES:
            from sensor_msgs.msg import JointState
            from twomr_control.robot.wheel_odometry import WheelOdometry
            self.odometry = WheelOdometry(self.J, opts.wheel_radius)
            node.create_subscription(JointState, opts.odom_topic, self._on_joints, qos)
        else:
            node.create_subscription(Odometry, opts.odom_topic, self._on_odom, qos)
        # what the driver says it applied, where it says so (plant_node does): the dead-man
        # is then judged by it, not by a motion an outside force could make
        self.applied = []
        base = opts.odom_topic.rsplit("/", 1)[0] + "/" if "/" in opts.odom_topic else ""
        node.create_subscription(voltage_type(len(self.J)), f"{base}applied_voltages",
                                 self._on_applied, QoSProfile(depth=50))
        self.msg_type = Float64MultiArray
        self.pub = None
        self.phases = {}
        self.sends = []         #: monotonic times of the voltage messages sent [s]

    def _on_applied(self, m) -> None:
        self.applied.append({"rx": time.monotonic(), "u": self._volts_of(m)})

    def _on_odom(self, m) -> None:
        tw, p = m.twist.twist, m.pose.pose
        yaw = 2.0 * np.arctan2(p.orientation.z, p.orientation.w)
        self.samples.append({"rx": time.monotonic(),
                             "stamp": m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec,
                             "frame": m.header.frame_id, "child": m.child_frame_id,
                             "twist": (tw.linear.x, tw.linear.y, tw.angular.z),
                             "pose": (p.position.x, p.position.y, float(yaw))})

    def _on_joints(self, m) -> None:
        """Take a ros2_control base's reading: the twist and pose of its wheel odometry."""
        names, vel = list(m.name), m.velocity
        stamp = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        if len(vel) == len(names) and all(n in names for n in self.opts.joint_names):
            omega = [float(vel[names.index(n)]) for n in self.opts.joint_names]
            try:              # a stale or repeated stamp, a NaN: judged by the checks
                twist = self.odometry.update(stamp, omega)
            except ValueError:
                twist = (float("nan"),) * 3 if not all(np.isfinite(omega)) else \
                    self.odometry.twist
            key = driver_check.joint_key(self.opts.joint_names)
        else:                         # named in the table's "wheel joints" row
            key = driver_check.joint_key(names)
            twist = (float("nan"),) * 3
            if len(vel) != len(names):
                key += " (velocities missing)"
        self.samples.append({"rx": time.monotonic(), "stamp": stamp,
                             "frame": driver_check.JOINT_STATES,
                             "child": key, "twist": tuple(twist),
                             "pose": self.odometry.pose})

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.should_stop():
            self.executor.spin_once(timeout_sec=0.005)

    def discover(self) -> None:
        o = self.opts
        end = time.monotonic() + o.discovery_timeout
        while time.monotonic() < end and not self.should_stop():
            others = self.node.get_publishers_info_by_topic(o.voltage_topic)
            if others:
                names = ", ".join(sorted({i.node_name for i in others}))
                raise NothingAnswers(f"{o.voltage_topic} already has a publisher ({names}): "
                                     "stop the controller before testing the driver")
            pub_odom = self.node.count_publishers(o.odom_topic)
            sub_volts = self.node.count_subscribers(o.voltage_topic)
            if pub_odom and sub_volts:
                break
            self.executor.spin_once(timeout_sec=0.05)
        else:
            if self.should_stop():
                return
            missing = []
            if not self.node.count_publishers(o.odom_topic):
                missing.append(f"no publisher on {o.odom_topic}")
            if not self.node.count_subscribers(o.voltage_topic):
                missing.append(f"no subscriber on {o.voltage_topic}")
            raise NothingAnswers(" and ".join(missing) + f" after {o.discovery_timeout:g} s: is "
                                 "the driver running, on this ROS_DOMAIN_ID and namespace?")
        self.pub = self.node.create_publisher(self.msg_type, o.voltage_topic, 10)
        t_end = time.monotonic() + 5.0          # our writer must be matched before we rely on it
        while self.pub.get_subscription_count() == 0 and time.monotonic() < t_end:
            self.executor.spin_once(timeout_sec=0.05)
        self.spin_for(1.0)                        # the driver's reader learns of our writer

    def send(self, u) -> None:
        m = self.msg_type()
        m.data = [float(x) for x in u]
        self.pub.publish(m)
        self.sends.append(time.monotonic())

    def phase(self, name: str, u, seconds: float) -> None:
        """Hold ``u`` (None: send nothing) for ``seconds``; remember when it ran."""
        t0 = time.monotonic()
        next_send = t0
        end = t0 + seconds
        while not self.should_stop():
            now = time.monotonic()
            if now >= end:
                break
            if u is not None and now >= next_send:
                self.send(u)
                next_send += COMMAND_PERIOD
            self.executor.spin_once(timeout_sec=min(0.005, max(0.0, end - now)))
        self.phases[name] = (t0, time.monotonic())

    def zero(self) -> None:
        if self.pub is not None:
            for _ in range(3):
                self.send(self.zero_volts)
                self.executor.spin_once(timeout_sec=0.01)


def run(node, executor, opts: Options, should_stop) -> tuple:
    """Run the whole test: ``(checks, stopped, busy)``; raises :class:`NothingAnswers`.

    ``busy``: :func:`~twomr_sim.commissioning.busy_machine.busy_verdict`'s
    sentence, or None.
    """
    r = _Runner(node, executor, opts, should_stop)
    r.discover()
    r.cpu_before = _cpu_times()
    try:
        return _sequence(r, opts, should_stop)
    finally:
        r.zero()


def _cpu_times():
    """``(busy, total)`` jiffies of all cores now, or None where /proc/stat is not there."""
    try:
        with open("/proc/stat") as fh:
            return busy_machine.proc_stat_times(fh.read())
    except (OSError, ValueError, IndexError):
        return None


def _sequence(r: _Runner, opts: Options, should_stop) -> tuple:
    """Run the sequence, again while an outside force leaves checks not judged.

    At most ``opts.attempts`` runs; a run with a failed check, a busy verdict or
    every check judged is the last.  The table is the last run's, with a row
    ``attempts`` saying why the earlier ones did not count.
    """
    for attempt in range(1, opts.attempts + 1):
        r.phases, r.cpu_before = {}, _cpu_times()
        checks, stopped, busy = _one_run(r, opts, should_stop)
        if stopped or busy is not None or failed(checks) or not unjudged(checks) \
                or attempt == opts.attempts:
            break
        print(f"check-driver: run {attempt} of {opts.attempts}: the base moved with no "
              "command (" + ", ".join(unjudged(checks)) + " not judged); running the "
              "sequence again", flush=True)
    if attempt > 1 and not stopped:
        checks = [Check("attempts", True, f"run {attempt} of at most {opts.attempts}: in "
                        "the earlier runs the base moved with no command (an outside force, "
                        "or coasting), so their motion checks could not be judged"),
                  *checks]
    return checks, stopped, busy


def _one_run(r: _Runner, opts: Options, should_stop) -> tuple:
    V, zero = opts.volts, r.zero_volts
    r.phase("stream", zero, opts.stream)
    for name, u in driver_check.push_voltages(V, r.J).items():
        r.phase(name, u, opts.pulse)
        r.phase(name + " rest", zero, opts.rest)
    r.phase("dead-man push", driver_check.dead_man_push(V, r.J), opts.pulse)
    t_last = time.monotonic()
    r.phase("dead-man silence", None, max(1.5, 3 * opts.dead_man_limit))
    if should_stop():
        return [], True, None
    cpu = busy_machine.cpu_busy_fraction(r.cpu_before, _cpu_times())
    return (driver_check.analyse(r.samples, r.phases, opts, t_last, r.applied), False,
            busy_machine.busy_verdict(r.samples, r.phases, r.sends, opts.period, cpu))


def check_driver(opts: Options, security=None) -> tuple:
    """Run the check from a node of its own: ``(checks, stopped, busy)``; Ctrl-C stops it.

    ``security``: a :class:`twomr_sim.system.keystore.Security` to run in its
    ``twomr_check_driver`` enclave.
    """
    import os

    from rclpy.executors import SingleThreadedExecutor

    from ..system.plan import default_ros_env
    from .session import private_node, stop_signals
    os.environ.update(default_ros_env())
    stop = []
    own = private_node("twomr_check_driver", security, "twomr_check_driver")
    with stop_signals(stop.append), own as (ctx, node):
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        try:
            return run(node, executor, opts, lambda: bool(stop))
        finally:
            executor.shutdown()
