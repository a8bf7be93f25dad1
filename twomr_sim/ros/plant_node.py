"""``plant_node``: the simulated TWOMR base, behind the interface of a real driver.

In:  ``wheel_voltages`` (std_msgs/Float64MultiArray, one value per wheel [V]); in
     lockstep with ``lockstep_answers: stamped`` (the default)
     ``wheel_voltages_stamped`` instead (geometry_msgs/Vector3Stamped, or
     sensor_msgs/JointState for N != 3 wheels, stamped with the odometry it answers).
Out: ``odom`` (nav_msgs/Odometry), and ``/clock`` in lockstep mode; while
     subscribed ``applied_voltages`` (what was held over each step); with
     each odometry message (each switched by a parameter) ``joint_states``
     (sensor_msgs/JointState, as ros2_control's joint_state_broadcaster),
     ``/tf`` (odom -> base_link) and ``ground_truth/odom`` (the true state);
     once, ``robot_description`` (the URDF, transient local).

The math is :class:`twomr_sim.engine.plant.Plant`; this file only converts
messages, keeps time and enforces the driver contract
(``twomr_msgs_docs/driver_contract.md``): bad voltage messages are ignored
and the last good command is held, until ``input_timeout`` passes without
a good one, when 0 V is applied (dead-man).

Time.  Lockstep: one step per answer to the odometry the plant waits for;
with stamped answers a stale, duplicate or early answer is dropped and
counted, so a resend (however often) never shifts which voltage steps which
period.  Real time: each tick integrates every whole ``step_period`` of wall
time elapsed since the schedule's start (up to ``realtime_max_catch_up`` at
once), so the stamps (schedule start + simulated time) and the physics
agree however late a tick comes.
"""

from __future__ import annotations

import math

from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from twomr_control.contracts.interfaces import frame_ids, stamped_commands_topic
from twomr_control.ros.base_messages import set_planar_odometry, set_transform_from
from twomr_control.ros.node_common import (Interleave, NodeParameters, PublisherWatch,
                                           ThrottledLog, diagnostic_array)
from twomr_control.ros.node_process import node_main
from twomr_control.ros.voltage_messages import new_voltages, set_volts, voltage_type, volts_of

from ..engine.physics import make_plant
from ..engine.plant import disturbance
from .plant_topics import BaseTopics


class _AsArray:
    """The ``data`` of a Float64MultiArray, for answers that came stamped."""

    __slots__ = ("data",)

    def __init__(self, data):
        self.data = data


class PlantNode(BaseTopics, Node):
    """Integrates the plant in ``step_period`` steps and publishes odometry.

    One step per answer in lockstep; in real time, as many as the wall clock
    has passed at each tick.
    """

    def __init__(self, argv=None, **node_options):
        super().__init__("plant_node", **node_options)   # context=, parameter_overrides=
        self.params = NodeParameters(self, "plant_node", self._on_change, argv)
        v = self.params.values
        self.plant = make_plant(v)
        self.limit = v["voltage_limit"]
        self.lockstep = v["lockstep"]
        self.log = ThrottledLog(self.get_logger())
        #: N, the wheels the voltage commands drive
        self.n_wheels = self.plant.n_wheels
        self.zero = (0.0,) * self.n_wheels
        #: what a voltage message must hold, said in the log when it does not
        self.expected = f"{self.n_wheels} values " + ", ".join(
            f"u{i + 1}" for i in range(self.n_wheels))
        self.u = self.zero                # held command [V]
        self.u_good_ns = None             # time of the last good command [ns]
        self.dead_man = False
        self.anchor_ns = None             # real time: wall time of simulated t = 0 [ns]
        self.next_tick_ns = None          # real time: when the next tick is due [ns]
        self.deadline_misses = 0
        self.realtime_resets = 0          # real time: stalls longer than the catch-up cap
        self.caught_up = 0                # real time: steps integrated by late ticks
        self.stamped_answers = self.lockstep and v["lockstep_answers"] == "stamped"
        self.resends = 0                  # lockstep: odometry published again
        self.dropped_answers = {"stale": 0, "early": 0, "unsolicited": 0}
        self.odom_msg = Odometry()
        self.frames = frame_ids(v, self.get_namespace())    # (odom, base), prefixed
        self.odom_msg.header.frame_id, self.odom_msg.child_frame_id = self.frames
        self._set_covariances()
        self.publish_odom = v["publish_odom"]
        self.odom_pub = self.create_publisher(Odometry, "odom", 10) if self.publish_odom \
            else None
        self._create_base_topics(v)
        if self.stamped_answers:
            sub = self.create_subscription(
                voltage_type(self.n_wheels), stamped_commands_topic(v["commands_topic"]),
                lambda msg, info: self._on_stamped_voltages(msg, info), 10)
        else:
            sub = self.create_subscription(Float64MultiArray, v["commands_topic"],
                                           lambda msg, info: self._on_voltages(msg, info), 10)
        self.voltage_topic = sub.topic_name
        self.applied_msg = new_voltages(self.n_wheels, "wheels", v["wheel_joint_names"])
        self.applied_pub = self.create_publisher(type(self.applied_msg), "applied_voltages", 10)
        self.watch = PublisherWatch(self, {"wheel_voltages": sub.topic_name})
        self.interleave = Interleave()
        self.create_timer(PublisherWatch.PERIOD, self.watch.check)
        self.diagnostics_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_timer(v["diagnostics_period"], self._publish_diagnostics)
        if self.lockstep:
            # transient local: a reader that matches late (bring-up on a busy machine,
            # after a short run has ended) still gets the latest time
            self.clock_pub = self.create_publisher(
                Clock, "/clock", QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL))
            self.clock_msg = Clock()
            self.waiting_since = None     # wall time [s] odometry k went out unanswered
            self.started = self.stopped = self.deferred = False
            # wall-clock watchdog: start once someone listens; resend when unanswered
            self.create_timer(0.02, self._lockstep_watchdog)
        else:
            self.create_timer(self.plant.period, self._tick)
        mode = (f"lockstep (publishing /clock; stepping on {v['lockstep_answers']} answers "
                f"on {sub.topic_name})") if self.lockstep else "real time"
        self.get_logger().info(
            f"plant_node: {mode}, step_period {self.plant.period:g} s, "
            + (f"{self.plant.n_sub} MuJoCo steps" if v["physics"] == "mujoco" else
               f"{self.plant.n_sub} RK4 sub-steps")
            + f", voltage limit {self.limit:g} V, "
            f"input timeout {v['input_timeout']:g} s")

    # ------------------------------------------------------------ parameters
    def _on_change(self, changed: dict) -> None:
        v = self.params.values
        if changed.get("paused") is False and self.lockstep and self.deferred:
            self.deferred = False          # the answer that came while paused
            self._advance()
            self._publish()
        if any(k.startswith("disturbance_") for k in changed):
            self.plant.set_disturbance(disturbance(v))
        if "odom_twist_noise_std" in changed or "odom_pose_noise_std" in changed:
            self.plant.set_noise(v["odom_twist_noise_std"], v["odom_pose_noise_std"])
            self._set_covariances()

    # ------------------------------------------------------------- commands
    def _now_ns(self) -> int:
        """Plant time [ns]: sim time in lockstep, the node clock otherwise."""
        if self.lockstep:
            return self.plant.t_ns
        return self.get_clock().now().nanoseconds

    def _check(self, msg) -> str | None:
        d = msg.data
        if len(d) == 0:
            return f"empty message (expected {self.expected})"
        if len(d) != self.n_wheels:
            return f"wrong length {len(d)} (expected {self.expected})"
        if not all(math.isfinite(x) for x in d):
            return f"non-finite value in {list(d)}"
        if max(abs(x) for x in d) > self.limit:
            return f"beyond the voltage limit {self.limit:g} V: {list(d)}"
        return None

    def _on_stamped_voltages(self, msg, info=None) -> None:
        """Lockstep, stamped answers: step only on the answer to the awaited odometry.

        An answer stamped before the awaited step answers a resend of a step
        already taken (stale); one stamped after it answers odometry that was
        never published (early: a broken or foreign controller); one while
        nothing waits is unsolicited.  Each is dropped, counted on
        /diagnostics and never applied.
        """
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self.waiting_since is None or stamp != self.plant.t_ns:
            kind = "unsolicited" if self.waiting_since is None and stamp == self.plant.t_ns \
                else "stale" if stamp < self.plant.t_ns else "early"
            self.dropped_answers[kind] += 1
            self.log(f"answer-{kind}", f"lockstep: dropping a {kind} answer stamped "
                     f"{stamp / 1e9:.3f} s (waiting for t = {self.plant.t:.3f} s); "
                     f"{sum(self.dropped_answers.values())} dropped so far, none applied",
                     "info")
            return
        self.interleave.saw(info)
        self._on_voltages(_AsArray(volts_of(msg)), None)

    def _on_voltages(self, msg: Float64MultiArray, info=None) -> None:
        self.interleave.saw(info)
        problem = self._check(msg)
        if problem is None:
            self.u = tuple(float(x) for x in msg.data)
            self.u_good_ns = self._now_ns()
            if self.dead_man:
                self.get_logger().info("wheel_voltages valid again: applying them")
                self.dead_man = False
        else:
            kind = problem.split(" ")[0]
            self.log(kind, f"ignoring a wheel_voltages message: {problem}; holding the "
                           "last good command")
        if self.lockstep:
            if self.waiting_since is None:
                self.dropped_answers["unsolicited"] += 1
                self.log("unsolicited", "lockstep: a wheel_voltages message arrived while "
                         "no odometry was waiting for an answer; not stepping", "info")
                return
            self.waiting_since = None
            if self.params.values["paused"]:
                self.deferred = True
                return
            stop_ns = int(round(self.params.values["stop_time"] * 1e9))
            if stop_ns and self.plant.t_ns >= stop_ns:
                if not self.stopped:
                    self.stopped = True
                    self.get_logger().info(f"lockstep: stop_time {stop_ns / 1e9:g} s "
                                           "reached; not stepping further")
                return
            self._advance()
            self._publish()

    def _command(self, now: int | None = None) -> tuple:
        """Return the voltages to hold for the next step, after the dead-man check.

        ``now``: the plant time [ns] the step starts at (a late real-time tick
        catching up judges each step at its own time); the node's by default.

        0 V also while wheel_voltages has more than one publisher, their messages
        interleave (both are live, see :class:`Interleave`) and
        ``extra_publisher_action`` is hold: two controllers would fight.
        """
        if self._fighting():
            self.log("extra-publisher", "applying 0 V: more than one publisher on "
                     + self.watch.describe())
            return self.zero
        timeout_ns = int(self.params.values["input_timeout"] * 1e9)
        now = self._now_ns() if now is None else now
        fresh = self.u_good_ns is not None and now - self.u_good_ns <= timeout_ns
        if not fresh and not self.dead_man and self.u_good_ns is not None:
            self.get_logger().warning(
                f"no valid wheel_voltages for more than {timeout_ns / 1e9:g} s: applying 0 V")
            self.dead_man = True
        return self.u if fresh else self.zero

    # ------------------------------------------------------------------ time
    def _advance(self, now: int | None = None) -> None:
        """Integrate one step_period under the held command (judged at plant time ``now``)."""
        before, start_ns = self.plant.x, self._stamp_ns()
        u = self._command(now)
        self.plant.step(u)
        if self.applied_pub.get_subscription_count():
            a = self.applied_msg
            a.header.stamp.sec, a.header.stamp.nanosec = divmod(start_ns, 1_000_000_000)
            set_volts(a, u)
            self.applied_pub.publish(a)
        self._add_joint_travel(before)

    def _stamp_ns(self) -> int:
        """Stamp of the plant's present state [ns]: sim time, or schedule start + sim time."""
        if self.lockstep or self.anchor_ns is None:
            return self.plant.t_ns
        return self.anchor_ns + self.plant.t_ns

    def _tick(self) -> None:
        """Real-time mode: integrate the wall time elapsed, publish once (the first: the start).

        The state is stamped ``anchor + t`` (the schedule's start plus
        simulated time), and each tick steps as many whole periods as the wall
        clock has passed since then, so physics follows the clock it stamps.
        A tick more than half a period late is a deadline miss (counted, said);
        more than ``realtime_max_catch_up`` of wall time to integrate at once
        (a stall) is stepped up to that cap and the schedule restarts: the run
        was not real time there, and /diagnostics counts it.
        """
        if self.params.values["paused"]:
            if self.anchor_ns is not None:      # resume where the physics is, not later
                self.anchor_ns = None
            return
        now = self.get_clock().now().nanoseconds
        period_ns = self.plant.period_ns
        self._schedule(now, period_ns)
        if self.anchor_ns is None:
            # start (or resume after a pause); half a period back, so the timer's jitter
            # (under half a period either way) neither skips nor doubles a step, and
            # every stamp lies 0 to 1 period before the tick that publishes it
            self.anchor_ns = now - self.plant.t_ns - period_ns // 2
            self._publish(self._stamp_ns())
            return
        due = (now - self.anchor_ns) // period_ns - self.plant.k    # whole periods elapsed
        cap = max(1, int(self.params.values["realtime_max_catch_up"] * 1e9) // period_ns)
        if due > cap:
            self.realtime_resets += 1
            self.log("realtime-reset", f"real time: {due * period_ns / 1e9:.3f} s of wall time "
                     f"to integrate at once, more than realtime_max_catch_up "
                     f"{cap * period_ns / 1e9:g} s: stepping {cap} periods and restarting the "
                     f"schedule (not real time here; {self.realtime_resets} such stalls)")
        for _ in range(min(due, cap)):
            self._advance(self._stamp_ns())
        self.caught_up += max(0, min(due, cap) - 1)
        if due > cap:
            self.anchor_ns = now - self.plant.t_ns - period_ns // 2
        if due > 0:
            self._publish(self._stamp_ns())

    def _schedule(self, now: int, period_ns: int) -> None:
        """Count deadline misses against the timer's grid (real time)."""
        if self.next_tick_ns is not None and now - self.next_tick_ns > period_ns // 2:
            self.deadline_misses += 1
            self.log("deadline", f"real time: tick {(now - self.next_tick_ns) / 1e6:.1f} ms "
                     f"late; {self.deadline_misses} deadline misses so far (the machine is "
                     "too busy for this step_period)")
        if self.next_tick_ns is None or now - self.next_tick_ns > 10 * period_ns:
            self.next_tick_ns = now + period_ns      # start, or after a stall: a new schedule
        else:
            # rcl's timer keeps its grid and skips the slots it missed; so does the
            # schedule here, or every tick after one hiccup would look late
            self.next_tick_ns += (max(0, now - self.next_tick_ns) // period_ns + 1) * period_ns

    def _lockstep_watchdog(self) -> None:
        now = self.get_clock().now().nanoseconds / 1e9
        if not self.started:
            measured = (self.publish_odom and self.odom_pub.get_subscription_count() > 0) or (
                self.joint_pub is not None and self.joint_pub.get_subscription_count() > 0)
            if (not self.params.values["paused"] and measured
                    and self.count_publishers(self.voltage_topic) > 0):
                self.started = True
                self.get_logger().info("lockstep: odometry (or joint_states) has a subscriber "
                                       "and wheel_voltages a publisher; starting at t = 0")
                self._publish()
            return
        resend = self.params.values["lockstep_resend_period"]
        if self.waiting_since is not None and now - self.waiting_since > resend:
            self.resends += 1
            if self.stamped_answers:
                self.log("resend", f"lockstep: no answer for t = {self.plant.t:.3f} s after "
                         f"{resend:g} s; publishing that odometry again (only the answer "
                         "stamped with it will step)", "info")
            else:
                self.log("resend", f"lockstep: no wheel_voltages for t = {self.plant.t:.3f} s "
                         f"after {resend:g} s; publishing that odometry again: with unstamped "
                         "answers a late answer may now step the wrong period (use "
                         "lockstep_answers: stamped)")
            self._publish()

    def _fighting(self) -> bool:
        return bool(self.watch.extra) and self.interleave.active() and \
            self.params.values["extra_publisher_action"] == "hold"

    def _publish_diagnostics(self) -> None:
        """Status on /diagnostics: deadline misses, dead-man, ignored inputs, publishers.

        Keys: mode, sim_time, deadline_misses, caught_up_steps (real time: steps
        integrated by late ticks), realtime_resets (stalls beyond the catch-up
        cap), resends, dropped_answers (lockstep: answers not applied) and its
        parts dropped_stale, dropped_early, dropped_unsolicited, dead_man,
        ignored_inputs, extra_publishers (empty, or who publishes on
        wheel_voltages), paused.
        """
        extra = self.watch.describe()
        holding = self._fighting()
        if self.dead_man or holding:
            level = DiagnosticStatus.ERROR
            message = "applying 0 V: " + ("no valid wheel_voltages (dead-man)"
                                          if self.dead_man else "more than one publisher")
        elif extra or self.deadline_misses or self.realtime_resets:
            level = DiagnosticStatus.WARN
            message = "more than one publisher on wheel_voltages" if extra else \
                "not real time (stalls beyond realtime_max_catch_up)" if self.realtime_resets \
                else "deadline misses"
        else:
            level, message = DiagnosticStatus.OK, "ok"
        ignored = sum(n for k, n in self.log.counts.items() if k not in (
            "unsolicited", "resend", "deadline", "extra-publisher", "realtime-reset")
            and not k.startswith("answer-"))
        self.diagnostics_pub.publish(diagnostic_array(self, "plant", level, message, {
            "mode": "lockstep" if self.lockstep else "real time",
            "sim_time": f"{self.plant.t:.3f}", "deadline_misses": self.deadline_misses,
            "caught_up_steps": self.caught_up, "realtime_resets": self.realtime_resets,
            "resends": self.resends,
            "dropped_answers": sum(self.dropped_answers.values()),
            **{f"dropped_{k}": n for k, n in self.dropped_answers.items()},
            "dead_man": str(self.dead_man).lower(), "ignored_inputs": ignored,
            "extra_publishers": extra,
            "paused": str(self.params.values["paused"]).lower()}))

    def _publish(self, stamp_ns: int | None = None) -> None:
        if self.lockstep:
            stamp_ns = self.plant.t_ns
            self.waiting_since = self.get_clock().now().nanoseconds / 1e9
        pose, twist = self.plant.measure()
        m = self.odom_msg
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        set_planar_odometry(m, m.header.stamp, pose, twist)
        if self.publish_odom:
            self.odom_pub.publish(m)
        if self.joint_msg is not None and self.joint_pub.get_subscription_count():
            self._publish_joints(m.header.stamp, twist)
        if self.lockstep:
            # /clock after the odometry: the controller's step (the critical path) can
            # start while the trajectory node prepares the next period's reference
            clock = self.clock_msg
            clock.clock.sec, clock.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
            self.clock_pub.publish(clock)
        # the rest only for subscribers (every lockstep step waits for this node)
        if self.tf_msg is not None and self.tf_pub.get_subscription_count():
            set_transform_from(self.tf_msg, m)
            self.tf_pub.publish(self.tf_msg)
        if self.truth_msg is not None and self.truth_pub.get_subscription_count():
            x = self.plant.x
            set_planar_odometry(self.truth_msg, m.header.stamp, x[:3], x[3:])
            self.truth_pub.publish(self.truth_msg)


DESCRIPTION = ("Simulated kiwi-drive base: integrates the TWOMR dynamics (motors, friction, "
               "disturbance) under the wheel voltages it receives and publishes odometry. "
               "Subscribes wheel_voltages (std_msgs/Float64MultiArray, 3 values [V]); "
               "publishes odom (nav_msgs/Odometry), joint_states (sensor_msgs/JointState), "
               "/tf (odom -> base_link), ground_truth/odom, optionally robot_description, "
               "and, with lockstep:=true, /clock.")


main = node_main(PlantNode, "plant_node", DESCRIPTION)


if __name__ == "__main__":
    main()
