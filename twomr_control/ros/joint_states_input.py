"""controller_node's measurement from a ros2_control base: joint_states to wheel odometry.

With ``measurement: joint_states`` the controller reads the wheels' speeds (or
positions, ``position_feedback``) on ``joint_states``, as ros2_control's
joint_state_broadcaster publishes them, turns them into the body twist and a
pose (wheel odometry, or ``open_loop`` from the commands), publishes that on
``odom`` (and ``/tf``), and offers the peer's ``~/reset_odometry`` and a
``~/set_pose``.  :class:`JointStatesInput` is the part of
:class:`~twomr_control.ros.controller_node.ControllerNode` that does this; the
node hands each reading on to its ``_on_measurement``.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ..contracts.interfaces import frame_ids
from ..robot.kinematics import layout_jacobian, quaternion_yaw
from ..robot.wheel_odometry import WheelOdometry, speeds_from_positions, twist_from_joint_speeds
from .base_messages import (covariance_diagonal, finite, odom_transform, set_planar_odometry,
                            set_transform_from, stamp_ns)
from .controller_state import ZERO3

__all__ = ["JointStatesInput"]


class JointStatesInput:
    """The joint_states measurement of the controller node (a part of its class)."""

    def _setup_wheel_odometry(self, v) -> None:
        """Wheel odometry from joint_states, published on odom (and /tf)."""
        self.joint_names = tuple(v["wheel_joint_names"])
        self.position_feedback = v["position_feedback"]
        self.open_loop = v["open_loop"]
        self.commanded = ZERO3               # open_loop: the twist the law tracks [m/s, rad/s]
        self.measured = ZERO3                # the last reading's twist, for a resend
        self.last_positions = None          # position_feedback: the previous reading [rad]
        self.wheel_odometry = WheelOdometry(layout_jacobian(v, "nominal_"),
                                            v["nominal_wheel_radius"],
                                            max_gap=v["wheel_odometry_max_gap"])
        self.wheel_odom_msg = m = Odometry()
        frames = frame_ids(v, self.get_namespace())          # (odom, base), prefixed
        m.header.frame_id, m.child_frame_id = frames
        m.pose.covariance = covariance_diagonal(v["pose_covariance_diagonal"])
        m.twist.covariance = covariance_diagonal(v["twist_covariance_diagonal"])
        self.wheel_odom_pub = self.create_publisher(Odometry, "odom", 10)
        # the peer's reset, and a pose to set (rviz's 2D Pose Estimate can be remapped here)
        self.create_service(Trigger, "~/reset_odometry", self._on_reset_odometry)
        self.create_subscription(PoseWithCovarianceStamped, "~/set_pose", self._on_set_pose, 10)
        self.tf_msg = None
        if v["publish_tf"]:
            self.tf_msg = odom_transform(*frames)
            self.tf_pub = self.create_publisher(type(self.tf_msg), "/tf", 100)

    def _on_reset_odometry(self, request, response):
        """``~/reset_odometry`` (std_srvs/Trigger): the wheel odometry's pose back to 0."""
        self.wheel_odometry.set_pose((0.0, 0.0, 0.0))
        self.get_logger().info("wheel odometry reset to x = y = theta = 0 (~/reset_odometry)")
        response.success, response.message = True, "wheel odometry pose set to 0, 0, 0"
        return response

    def _on_set_pose(self, msg) -> None:
        """``~/set_pose`` (PoseWithCovarianceStamped): put the wheel odometry at that pose."""
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        theta = quaternion_yaw(q.x, q.y, q.z, q.w)
        fields = (("x", p.x), ("y", p.y), ("the yaw of its orientation", theta))
        bad = [name for name, v in fields if not math.isfinite(v)]
        if bad:       # an operator's request, rare: every refusal is said, none throttled
            self.get_logger().warning(f"ignoring ~/set_pose: {', '.join(bad)} not finite "
                                      f"(x {p.x}, y {p.y}, orientation [{q.x}, {q.y}, {q.z}, "
                                      f"{q.w}]); the wheel odometry keeps its pose")
            return
        self.wheel_odometry.set_pose((p.x, p.y, theta))
        self.get_logger().info(f"wheel odometry set to x = {p.x:.3f} m, y = {p.y:.3f} m, "
                               f"theta = {theta:.3f} rad (~/set_pose)")

    def _on_joint_states(self, msg: JointState, info=None) -> None:
        """Wheel speeds to the body twist (wheel odometry), then as an odometry message.

        A message that lacks a wheel joint, has velocities that do not match its
        names, a non-finite velocity, or a stamp older than the last reading is
        ignored (logged, counted as dropped): it never moves the robot.
        """
        self.interleave["joint_states"].saw(info)
        what = "position" if self.position_feedback else "velocity"
        names, vel = list(msg.name), msg.position if self.position_feedback else msg.velocity
        if len(vel) != len(names):
            plural = "positions" if self.position_feedback else "velocities"
            self.log("joints-length", f"ignoring joint_states with {len(names)} names and "
                     f"{len(vel)} {plural} (every joint needs its {what}; "
                     "position_feedback chooses which is read)")
            return
        try:
            omega = tuple(float(vel[names.index(n)]) for n in self.joint_names)
        except ValueError:
            missing = [n for n in self.joint_names if n not in names]
            self.log("joints-missing", f"ignoring joint_states without the wheel joints "
                     f"{missing} (has {names}; parameter wheel_joint_names)")
            return
        if not finite(*omega):
            self.log("joints-nonfinite", f"ignoring joint_states with a non-finite wheel "
                     f"{what} {omega}")
            return
        stamp = stamp_ns(msg.header)
        odo = self.wheel_odometry
        if odo.last_t_ns is not None and stamp < odo.last_t_ns:
            self.log("joints-stale", f"dropping joint_states stamped {stamp / 1e9:.3f} s, "
                     f"older than the last one ({odo.last_t_ns / 1e9:.3f} s)")
            return
        if self._from_the_future(stamp):
            self._on_measurement(stamp, omega, None)       # (logs and drops it)
            return
        if stamp == odo.last_t_ns:
            z = self.measured                        # a resend: the same reading
        else:
            if self.position_feedback:       # the speeds over the interval before the stamp
                positions, last = omega, self.last_positions
                omega = (0.0, 0.0, 0.0) if last is None or odo.last_t_ns is None else \
                    speeds_from_positions(positions, last, (stamp - odo.last_t_ns) / 1e9)
                self.last_positions = positions
            gaps = odo.gaps
            if self.open_loop:       # odometry from the commands, the law from the wheels
                z = twist_from_joint_speeds(omega, odo.jacobian, odo.wheel_radius)
                odo.update_twist(stamp, self.commanded)
            else:
                z = odo.update(stamp, omega)
            self.measured = z
            if odo.gaps > gaps:
                self.log("joints-gap", f"joint_states {stamp / 1e9:.3f} s came more than "
                         f"wheel_odometry_max_gap {odo.max_gap_ns / 1e9:g} s after the last "
                         "one: the gap is not integrated (the pose is kept, the time base "
                         f"restarts; {odo.gaps} such gaps)")
            self._publish_wheel_odometry(msg.header.stamp)
        self._on_measurement(stamp, z, tuple(odo.pose))

    def _publish_wheel_odometry(self, stamp) -> None:
        """Publish the wheel odometry on odom (and /tf), stamped as its reading."""
        m = self.wheel_odom_msg
        set_planar_odometry(m, stamp, self.wheel_odometry.pose, self.wheel_odometry.twist)
        self.wheel_odom_pub.publish(m)
        if self.tf_msg is not None:
            set_transform_from(self.tf_msg, m)
            self.tf_pub.publish(self.tf_msg)
