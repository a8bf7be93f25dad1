"""``controller_node``: AISMC / ISMC / PI on the body twist, over ROS topics.

In:  ``odom`` (nav_msgs/Odometry; the body twist ``twist.twist`` is the
     measured ``z``), or with ``measurement: joint_states`` the wheels'
     ``joint_states`` (sensor_msgs/JointState, a ros2_control base's),
     ``cmd_vel`` (geometry_msgs/Twist or TwistStamped: ``z_d``).
Out: ``wheel_voltages`` (std_msgs/Float64MultiArray, 3 values [V]; the topic
     is ``commands_topic``), while subscribed the same answer stamped with the
     odometry it answers on ``<commands_topic>_stamped``
     (geometry_msgs/Vector3Stamped, sensor_msgs/JointState for N != 3 wheels:
     what a lockstep plant steps on), and the controller's state on ``~/reference``,
     ``~/error``, ``~/sigma``, ``~/gain``, ``~/u_eq``, ``~/u_sw``, ``~/u``,
     ``~/status``; with ``measurement: joint_states`` its wheel odometry on
     ``odom`` and, with ``publish_tf``, ``/tf``.

The math is :func:`twomr_control.laws.controllers.make_controller`; this node
converts messages, decides *when* to compute and what to do without data:
until it has valid odometry and a reference that is not stale it holds 0 V.

Event mode (default) computes once per odometry message, with
``dt`` from the odometry stamps; a repeated stamp (a lockstep resend) gets
the same answer again.  With ``reference_sync_period > 0`` (lockstep) it
waits for the stamped reference of the odometry's period before computing,
which makes a run independent of message arrival order.
"""

from __future__ import annotations

import time
from collections import deque

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..laws.controllers import event_dt, make_controller
from ..laws.extremes import StateExtremes
from ..contracts.interfaces import stamped_commands_topic
from ..robot.kinematics import quaternion_yaw
from ..parameters.spec import REBUILD, RESET
from .base_messages import finite, stamp_ns
from .controller_state import ZERO3, StateTopics
from .voltage_messages import new_voltages, set_volts
from .joint_states_input import JointStatesInput
from .node_common import (Interleave, NodeParameters, PublisherWatch, ThrottledLog,
                          diagnostic_array)
from .node_process import node_main

#: Stamps more than this ahead of the node clock are dropped [ns].
FUTURE_TOLERANCE_NS = 1_000_000_000


class ControllerNode(JointStatesInput, Node):
    """AISMC / ISMC / PI on ``odom`` and ``cmd_vel``, voltages on ``wheel_voltages``."""

    def __init__(self, argv=None, **node_options):
        super().__init__("controller_node", **node_options)   # context=, parameter_overrides=
        self.active = True                  # the managed variant starts inactive
        self._declare(argv)
        self._setup()

    def _declare(self, argv) -> None:
        """Declare the parameters from the table (before anything reads them)."""
        self.params = NodeParameters(self, "controller_node", self._on_change, argv)

    def _setup(self) -> None:
        """Build the law and create the topics, timers and state (configure)."""
        v = self.params.values
        self.ctrl = make_controller(v)
        self.log = ThrottledLog(self.get_logger())
        self.stamped = v["cmd_vel_stamped"]
        self.sync_ns = int(round(v["reference_sync_period"] * 1e9))
        self.refs = deque(maxlen=64)        # (stamp_ns, z_d) received, oldest first
        self.pending = deque(maxlen=256)    # (stamp_ns, z) waiting for their reference
        self.latest_odom = None             # timer mode: the last odometry received
        self.last_stamp_ns = None           # odometry stamp of the last step
        self.last_answer = None             # (u, reason) of that step, for resends
        self.last_odom_rx_ns = None         # node-clock time of the last odometry
        self.holding = "no odometry yet"    # why the output is 0 V, or None
        self.started = time.monotonic()     # for the silent-start warning [s]
        self.silent_warned = set()          # inputs already warned about
        #: N, the wheels of the nominal layout, and the N zero voltages
        self.n_wheels = n = len(v["nominal_wheel_angles"])
        self.zero_volts = (0.0,) * n
        self.voltage_msg = Float64MultiArray()
        self.voltage_msg.layout.dim = [MultiArrayDimension(label="wheel", size=n, stride=n)]
        self.voltage_pub = self.create_publisher(Float64MultiArray, v["commands_topic"], 10)
        self.stamped_msg = new_voltages(n, "wheels", v["wheel_joint_names"])
        self.stamped_pub = self.create_publisher(
            type(self.stamped_msg), stamped_commands_topic(v["commands_topic"]), 10)
        self.publish_state = v["publish_state"]
        #: the ~/ state topics (None when publish_state is false)
        self.state_topics = StateTopics(self, v["controller"], n, v["wheel_joint_names"]) \
            if self.publish_state else None
        #: the law's extremes since start, reported on /diagnostics
        self.extremes = StateExtremes()
        qos = qos_profile_sensor_data if v["odom_qos"] == "best_effort" else QoSProfile(depth=10)
        #: "odom" or "joint_states": the measurement's topic, and its key in the logs
        self.source = v["measurement"]
        if self.source == "joint_states":
            self._setup_wheel_odometry(v)
            meas_sub = self.create_subscription(
                JointState, "joint_states", lambda msg, info: self._on_joint_states(msg, info),
                qos)
        else:
            meas_sub = self.create_subscription(
                Odometry, "odom", lambda msg, info: self._on_odom(msg, info), qos)
        cmd_sub = self.create_subscription(
            TwistStamped if self.stamped else Twist, "cmd_vel",
            lambda msg, info: self._on_cmd_vel(msg, info), 10)
        self.interleave = {self.source: Interleave(), "cmd_vel": Interleave()}
        self.watch = PublisherWatch(self, {self.source: meas_sub.topic_name,
                                           "cmd_vel": cmd_sub.topic_name})
        self.last_saturated = False
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(v["diagnostics_period"], self._publish_diagnostics)
        self.create_timer(PublisherWatch.PERIOD, self.watch.check)
        self.mode = v["mode"]
        period = v["control_period"]
        if self.mode == "timer":
            self.create_timer(period, self._on_timer)
        else:
            # the watchdog needs to notice an odom_timeout, not to run every period: a
            # timer per step would cost an executor round per lockstep step
            self.create_timer(max(period, v["odom_timeout"] / 2.5), self._watchdog)
        self.get_logger().info(
            f"controller_node: {v['controller']}, {self.mode} mode, measuring on "
            f"{self.source}, commands on {self.voltage_pub.topic_name}, cmd_vel as "
            f"{'TwistStamped' if self.stamped else 'Twist'}, odom QoS {v['odom_qos']}, "
            f"voltage limit {v['voltage_limit']:g} V"
            + (f", waiting for the reference of each {v['reference_sync_period']:g} s period"
               if self.sync_ns else ""))

    # ------------------------------------------------------------ parameters
    def _on_change(self, changed: dict) -> None:
        """Apply accepted changes as the parameter table says (``change`` of each spec).

        LIVE parameters (timeouts) are read where they are used; REBUILD ones
        rebuild the law with the state carried over (integral, previous
        reference, a_hat clamped to the new limits); RESET (a_hat_initial)
        rebuilds it and sets a_hat to the new value.
        """
        kinds = {self.params.specs[k].change for k in changed}
        if not kinds & {REBUILD, RESET} or getattr(self, "ctrl", None) is None:
            return                          # (not configured yet: configure reads them)
        old = self.ctrl
        self.ctrl = make_controller(self.params.values)
        self.ctrl.carry_state_from(old, keep_gains=RESET not in kinds)
        self.get_logger().info("gains changed: " + ", ".join(
            f"{k} = {list(x) if isinstance(x, tuple) else x}" for k, x in changed.items()))

    # --------------------------------------------------------------- inputs
    def _on_odom(self, msg: Odometry, info=None) -> None:
        self.interleave["odom"].saw(info)
        tw, p = msg.twist.twist, msg.pose.pose
        z = (tw.linear.x, tw.linear.y, tw.angular.z)
        stamp = stamp_ns(msg.header)
        if not finite(*z):
            self.log("odom-nonfinite", f"ignoring odometry with a non-finite twist {z}")
            return
        q = p.orientation
        pose = (p.position.x, p.position.y, quaternion_yaw(q.x, q.y, q.z, q.w))
        self._on_measurement(stamp, z, pose)

    def _on_measurement(self, stamp: int, z, pose) -> None:
        """Take a finite measured twist ``z`` stamped ``stamp`` [ns] from odom or joint_states.

        ``pose`` (x, y, theta) [m, m, rad] is the measured pose beside it (the
        odometry's, or the wheel odometry's), read by ``integral_error: pose``.
        """
        src = "odom" if self.source == "odom" else "joints"
        if self._from_the_future(stamp):
            self.log(f"{src}-future", f"dropping {self.source} stamped {stamp / 1e9:.3f} s, "
                     f"more than {FUTURE_TOLERANCE_NS / 1e9:g} s ahead of this node's clock")
            return
        self.last_odom_rx_ns = self.get_clock().now().nanoseconds
        if self.mode == "timer":
            self.latest_odom = (stamp, z, pose)
            return
        if self.last_stamp_ns is not None:
            if stamp < self.last_stamp_ns:
                self.log(f"{src}-stale", f"dropping {self.source} stamped {stamp / 1e9:.3f} s, "
                         f"older than the last one used ({self.last_stamp_ns / 1e9:.3f} s)")
                return
            if stamp == self.last_stamp_ns and self.last_answer is not None:
                # a resend: the same answer, stamped with the same step
                self._publish_voltages(self.last_answer, stamp)
                return
        if self.pending and stamp <= self.pending[-1][0]:
            return                            # a resend of one still waiting
        self.pending.append((stamp, z, pose))
        self._try_step()

    def _on_cmd_vel(self, msg, info=None) -> None:
        self.interleave["cmd_vel"].saw(info)
        tw = msg.twist if self.stamped else msg
        z_d = (tw.linear.x, tw.linear.y, tw.angular.z)
        if not finite(*z_d):
            self.log("cmd-nonfinite", f"ignoring cmd_vel with a non-finite value {z_d}")
            return
        stamp = stamp_ns(msg.header) if self.stamped else 0
        if stamp == 0 and not (self.stamped and self.sync_ns):
            # Twist, or a TwistStamped left unstamped: "now" (as the peer reads it).  Not
            # with reference_sync_period (lockstep, a replayed bag): there the stamps are
            # the profile's own time line, and 0 is its start
            stamp = self.get_clock().now().nanoseconds
        if self.stamped and self._from_the_future(stamp):
            self.log("cmd-future", f"dropping cmd_vel stamped {stamp / 1e9:.3f} s, more than "
                     f"{FUTURE_TOLERANCE_NS / 1e9:g} s ahead of this node's clock")
            return
        if self.refs and stamp < self.refs[-1][0]:
            if self.stamped and any(s == stamp for s, _ in self.refs):
                return        # the trajectory repeating a sample it sent (a lockstep resend)
            self.log("cmd-stale", "dropping a cmd_vel stamped earlier than the last one")
            return
        self.refs.append((stamp, z_d))
        if self.mode == "event":
            self._try_step()

    def _from_the_future(self, stamp_ns: int) -> bool:
        """Tell whether a stamp is far ahead of the node clock (a broken or unsynced source).

        Accepting one would make every later, correct message look stale.
        """
        now = self.get_clock().now().nanoseconds
        return stamp_ns - now > FUTURE_TOLERANCE_NS

    def _reference_for(self, t_ns: int):
        """Latest reference with stamp <= t (any, for unstamped), or None."""
        if not self.stamped:
            return self.refs[-1] if self.refs else None
        for stamp, z_d in reversed(self.refs):
            if stamp <= t_ns:
                return stamp, z_d
        return None

    # ---------------------------------------------------------------- steps
    def _try_step(self) -> None:
        """Step every waiting odometry message, in stamp order, whose reference is here.

        Without reference_sync_period that is at once; with it (lockstep, or
        a replayed bag) an odometry message waits for the reference of its
        period, and later ones queue behind it instead of replacing it.
        """
        while self.pending:
            t_ns, z, pose = self.pending[0]
            if self.sync_ns and (not self.refs or self.refs[-1][0] <= t_ns - self.sync_ns):
                return            # the sample for this period has not arrived yet: wait
            # (a newer sample has arrived: the one for this period was lost, and
            # waiting would stall; the latest one not after t is used, as a hold)
            self.pending.popleft()
            self._step(t_ns, z, self._reference_for(t_ns), pose=pose)

    def _on_timer(self) -> None:
        """Timer mode: one step per control_period with the latest odometry."""
        self._check_silent_start()
        if self.latest_odom is None or self._odom_stale():
            self._hold(self.get_clock().now().nanoseconds, "no fresh odometry",
                       answers_odom=False)
            return
        t_ns, z, pose = self.latest_odom
        self._step(t_ns, z, self._reference_for(t_ns), dt=self.params.values["control_period"],
                   pose=pose)

    def _watchdog(self) -> None:
        """Event mode: if odometry stops, publish 0 V every control_period."""
        self._check_silent_start()
        if self.last_odom_rx_ns is not None and self._odom_stale():
            self._hold(self.get_clock().now().nanoseconds, "odometry timed out",
                       answers_odom=False)

    #: Warn once when no measurement has arrived this long after start [s] (steady clock).
    SILENT_START_WARN = 5.0

    def _check_silent_start(self) -> None:
        """Say once per input why the robot does not move when that input never arrives.

        Both inputs are watched: the measurement and ``cmd_vel``.  A matched
        publisher that delivers nothing is a QoS mismatch or a transport fault,
        e.g. Fast DDS shared memory after a crashed process was restarted
        (``twomr_msgs_docs/reliability.md``); no publisher is a wiring or naming fault.
        """
        waited = time.monotonic() - self.started
        if waited < self.SILENT_START_WARN:
            return
        for name, arrived in ((self.source, self.last_odom_rx_ns is not None),
                              ("cmd_vel", bool(self.refs))):
            if arrived or name in self.silent_warned:
                continue
            self.silent_warned.add(name)
            topic = self.watch.topics[name]
            n = self.count_publishers(topic)
            self.get_logger().warning(
                f"no {name} message {waited:.0f} s after start, holding 0 V: " + (
                    f"{n} publisher(s) on {topic} but nothing arrived (a QoS mismatch, or a "
                    "DDS transport fault: see twomr_msgs_docs/reliability.md)" if n else
                    f"nobody publishes {topic} (check the topic name and namespace)"))

    def _odom_stale(self) -> bool:
        now = self.get_clock().now().nanoseconds
        return (self.last_odom_rx_ns is None or
                now - self.last_odom_rx_ns > self.params.values["odom_timeout"] * 1e9)

    def _step(self, t_ns: int, z, ref, dt: float | None = None, pose=None) -> None:
        v = self.params.values
        if not self.active:
            self._hold(t_ns, "inactive (lifecycle state)")
            return
        if ref is None:
            self._hold(t_ns, "no cmd_vel yet")
            return
        if v["extra_publisher_action"] == "hold" and any(
                self.interleave[k].active() for k in self.watch.extra):
            self._hold(t_ns, "more than one publisher on " + self.watch.describe())
            return
        age = (t_ns if self.stamped else self.get_clock().now().nanoseconds) - ref[0]
        if v["cmd_vel_timeout"] > 0.0 and age > v["cmd_vel_timeout"] * 1e9:
            self._hold(t_ns, f"cmd_vel older than {v['cmd_vel_timeout']:g} s")
            return
        if dt is None:
            dt = event_dt(t_ns, self.last_stamp_ns, self.holding is not None,
                          v["control_period"])
        try:
            out = self.ctrl.update(z, ref[1], dt, pose)
        except ValueError as exc:
            self.log("update", f"controller refused its input: {exc}")
            self._hold(t_ns, "controller refused its input")
            return
        if self.holding is not None:
            self.get_logger().info(f"valid odometry and cmd_vel: controlling "
                                   f"(was holding 0 V: {self.holding})")
            self.holding = None
        self.last_stamp_ns = t_ns
        self.last_answer = out.u
        self.commanded = out.z_d if out.z_d is not None else tuple(ref[1])
        self.last_saturated = out.saturated
        self._publish_voltages(out.u, t_ns)
        gain = self.ctrl.switching_gain(out)
        self.extremes.add(gain, out)
        if self.publish_state:
            self.state_topics.publish_step(t_ns, out.z_d, out, gain, self._dropped())

    def _hold(self, t_ns: int, reason: str, answers_odom: bool = True) -> None:
        """Publish 0 V (and say why, once per change of reason).

        ``answers_odom``: the zeros answer the odometry stamped ``t_ns`` (a
        resend of it gets zeros again); the watchdog's zeros answer none.
        """
        if self.holding != reason:
            self.get_logger().warning(f"holding 0 V: {reason}")
            self.holding = reason
        if answers_odom:
            self.last_stamp_ns = t_ns
            self.last_answer = self.zero_volts
        self.ctrl.hold()
        self.commanded = ZERO3
        self._publish_voltages(self.zero_volts, t_ns if answers_odom else None)
        if self.publish_state:
            self.state_topics.publish_status(t_ns, None, reason, self._dropped())

    # -------------------------------------------------------------- outputs
    def _publish_voltages(self, u, stamp_ns: int | None = None) -> None:
        """Publish ``u`` on the commands topic, and stamped on its companion.

        The stamped copy carries ``stamp_ns``, the odometry it answers, and goes
        out only while that topic has a subscriber (a lockstep plant, a bag).
        """
        self.voltage_msg.data = [float(x) for x in u]
        self.voltage_pub.publish(self.voltage_msg)
        if stamp_ns is not None and self.stamped_pub.get_subscription_count():
            m = self.stamped_msg
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
            set_volts(m, self.voltage_msg.data)
            self.stamped_pub.publish(m)

    def _dropped(self) -> int:
        """Messages dropped so far: stale, from the future, not finite, or not our joints."""
        return sum(n for k, n in self.log.counts.items()
                   if k.endswith(("stale", "future", "nonfinite", "missing", "length")))

    def _publish_diagnostics(self) -> None:
        """Status on /diagnostics, where rqt_robot_monitor and the aggregator look.

        Keys: controller, holding (the reason, or empty), saturated (last step),
        dropped, extra_publishers (empty, or who publishes on odom / cmd_vel), and
        since start (:class:`~twomr_control.laws.extremes.StateExtremes`): steps,
        gain_min, gain_max, integral_term_max.
        """
        extra = self.watch.describe()
        if self.holding is not None:
            level, message = DiagnosticStatus.ERROR, f"holding 0 V: {self.holding}"
        elif extra:
            level, message = DiagnosticStatus.WARN, "more than one publisher on an input"
        elif self.last_saturated:
            level, message = DiagnosticStatus.WARN, "voltage limited"
        else:
            level, message = DiagnosticStatus.OK, "ok"
        self.diagnostics_pub.publish(diagnostic_array(self, "controller", level, message, {
            "controller": self.params.values["controller"], "holding": self.holding or "",
            "saturated": str(self.last_saturated).lower(), "dropped": self._dropped(),
            "extra_publishers": extra, **self.extremes.as_values()}))


DESCRIPTION = ("Kiwi-drive body-twist controller (AISMC, ISMC or PI): subscribes odom "
               "(nav_msgs/Odometry; or joint_states, sensor_msgs/JointState, with "
               "measurement:=joint_states) and cmd_vel (geometry_msgs/Twist, or TwistStamped), "
               "publishes wheel_voltages (std_msgs/Float64MultiArray, 3 values [V]) and its "
               "state on ~/reference, ~/error, ~/sigma, ~/gain, ~/u_eq, ~/u_sw, ~/u, "
               "~/status.")


main = node_main(ControllerNode, "controller_node", DESCRIPTION)


if __name__ == "__main__":
    main()
