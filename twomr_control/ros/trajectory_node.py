"""``trajectory_node``: publishes the desired body twist on ``cmd_vel``.

Out: ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped with ``stamped``).
The profile is :mod:`twomr_control.reference.trajectory`; after ``duration`` it
publishes a zero twist (stop) unless ``loop`` restarts it.

Timing: on a timer of ``publish_period`` the profile runs from the first
tick at which ``cmd_vel`` has a subscriber (wall or sim time).  With
``publish_on_clock`` (lockstep) it publishes on ``/clock``, one period ahead:
when a clock message enters the period starting at boundary ``b``, the sample
for the *next* boundary ``b + publish_period``, stamped with it (and on the
first clock message also the sample for ``b``), with the profile on absolute
sim time.  The controller then finds the sample of its odometry's period
already there (it uses the latest stamped ``<=`` the odometry's stamp), and
the trajectory node is off the lockstep's critical path
(``twomr_msgs_docs/lockstep.md``).
"""

from __future__ import annotations


from geometry_msgs.msg import Twist, TwistStamped
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from ..reference import trajectory
from .node_common import OBSERVER_NODES, NodeParameters
from .node_process import node_main


class TrajectoryNode(Node):
    """Publishes the profile of ``trajectory_node``'s parameters on ``cmd_vel``."""

    def __init__(self, argv=None, **node_options):
        super().__init__("trajectory_node", **node_options)   # context=, parameter_overrides=
        self.params = NodeParameters(self, "trajectory_node", None, argv)
        v = self.params.values
        self.profile = trajectory.from_params(v)
        self.period_ns = int(round(v["publish_period"] * 1e9))
        self.stamped = v["stamped"]
        self.msg = TwistStamped() if self.stamped else Twist()
        if self.stamped:
            self.msg.header.frame_id = v["frame_id"]
        self.pub = self.create_publisher(TwistStamped if self.stamped else Twist, "cmd_vel", 10)
        self.t0_ns = None
        self.last_index = None
        self.last_clock_ns = None
        self.finished = False
        if v["publish_on_clock"]:
            self.create_subscription(Clock, "/clock", self._on_clock, 10)
        else:
            self.create_timer(v["publish_period"], self._on_timer)
        self.get_logger().info(
            f"trajectory_node: profile {v['profile']} for {v['duration']:g} s"
            f"{' (looping)' if v['loop'] else ''}, every {v['publish_period']:g} s"
            f"{' on /clock' if v['publish_on_clock'] else ''}, "
            f"{'TwistStamped' if self.stamped else 'Twist'}")

    def _on_timer(self) -> None:
        if self.params.values["paused"]:
            return
        now = self.get_clock().now().nanoseconds
        if self.t0_ns is None:
            if self.params.values["wait_for_subscriber"] and not self._followed():
                return
            self.t0_ns = now
            self.get_logger().info("cmd_vel has a subscriber: profile starts (t = 0)")
        self._publish(now - self.t0_ns, now)

    def _followed(self) -> bool:
        """cmd_vel has a subscriber that follows it (not only recorders, see OBSERVER_NODES).

        A subscriber whose node name discovery has not brought yet (rclpy shows
        ``_NODE_NAME_UNKNOWN_``) does not count until its name is known.
        """
        if self.pub.get_subscription_count() == 0:
            return False
        return any(not info.node_name.startswith(OBSERVER_NODES + ("_",))
                   for info in self.get_subscriptions_info_by_topic(self.pub.topic_name))

    def _on_clock(self, msg: Clock) -> None:
        if self.params.values["paused"]:
            return
        t_ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        index = t_ns // self.period_ns
        boundary, ahead = index * self.period_ns, (index + 1) * self.period_ns
        if index == self.last_index:
            if t_ns == self.last_clock_ns:
                # the plant published this time again: it got no answer (start-up, or
                # a restarted controller), maybe because our samples were lost before
                # the controller's subscription matched: send this period's again
                self._publish(boundary, boundary)
                self._publish(ahead, ahead)
            self.last_clock_ns = t_ns
            return
        if self.last_index is None:            # the first period's own sample
            self._publish(boundary, boundary)
        self.last_index, self.last_clock_ns = index, t_ns
        self._publish(ahead, ahead)            # the next period's, ahead of its odometry

    def _publish(self, t_ns: int, stamp_ns: int) -> None:
        vx, vy, w = self.profile(t_ns / 1e9)
        if not self.finished and not self.profile.loop and t_ns / 1e9 >= self.profile.duration:
            self.finished = True
            self.get_logger().info("profile finished: publishing a zero twist (stop)")
        m = self.msg
        tw = m.twist if self.stamped else m
        tw.linear.x, tw.linear.y, tw.angular.z = vx, vy, w
        if self.stamped:
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        self.pub.publish(m)


DESCRIPTION = ("Reference generator: publishes the desired body twist of a profile (the "
               "paper's U-turn, a constant twist, or segments from YAML) on cmd_vel "
               "(geometry_msgs/Twist: linear.x = vx_d, linear.y = vy_d, angular.z = w_d).")


main = node_main(TrajectoryNode, "trajectory_node", DESCRIPTION)


if __name__ == "__main__":
    main()
