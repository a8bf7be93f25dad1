"""What plant_node publishes beside odometry, as a ROS base does: joint_states, /tf, URDF.

:class:`BaseTopics` is the part of :class:`~twomr_sim.ros.plant_node.PlantNode`
that creates and fills joint_states (as ros2_control's joint_state_broadcaster),
the odom -> base_link transform, the ground truth and robot_description, and
the odometry's covariances (the parameters' diagonals plus the noise model's:
base_messages.covariance_diagonal).
"""

from __future__ import annotations

from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from twomr_control.robot.description import urdf
from twomr_control.ros.base_messages import covariance_diagonal, odom_transform
from twomr_control.robot.wheel_odometry import wheel_joint_speeds

__all__ = ["BaseTopics"]


class BaseTopics:
    """The base's topics beside odom (a part of the plant node's class)."""

    def _create_base_topics(self, v) -> None:
        """Create what a ROS base has beside odom: joint_states, /tf, ground truth, URDF."""
        self.joint_msg = self.joint_pub = self.tf_msg = self.tf_pub = self.truth_msg = None
        self.joint_positions = [0.0] * len(v["wheel_joint_names"])   # [rad], no encoders
        if v["publish_joint_states"]:
            self.joint_msg = JointState(name=list(v["wheel_joint_names"]))
            self.joint_pub = self.create_publisher(JointState, "joint_states", 10)
        if v["publish_tf"]:
            self.tf_msg = odom_transform(*self.frames)
            self.tf_pub = self.create_publisher(type(self.tf_msg), "/tf", 100)
        if v["publish_ground_truth"]:
            self.truth_msg = Odometry()
            self.truth_msg.header.frame_id, self.truth_msg.child_frame_id = self.frames
            self.truth_pub = self.create_publisher(Odometry, "ground_truth/odom", 10)
        if v["publish_robot_description"]:
            latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.description_pub = self.create_publisher(String, "robot_description", latched)
            self.description_pub.publish(String(data=urdf(v)))

    def _set_covariances(self):
        v = self.params.values
        self.odom_msg.pose.covariance = covariance_diagonal(
            v["pose_covariance_diagonal"], v["odom_pose_noise_std"])
        # the encoders' quantization as well as the Gaussian noise
        self.odom_msg.twist.covariance = covariance_diagonal(
            v["twist_covariance_diagonal"], self.plant.twist_std())

    def _publish_joints(self, stamp, twist) -> None:
        """Publish joint_states as joint_state_broadcaster does: position, velocity."""
        c, j = self.plant.config, self.joint_msg
        j.header.stamp = stamp
        if self.plant.count_length:
            per_count = self.plant.count_length / c.wheel_radius    # [rad]
            j.position = [n * per_count for n in self.plant.counts]
        else:
            j.position = list(self.joint_positions)
        j.velocity = list(wheel_joint_speeds(twist, self.plant.Jb, c.wheel_radius))
        self.joint_pub.publish(j)

    def _add_joint_travel(self, before) -> None:
        """Add the wheels' true travel over the step from state ``before`` [rad].

        Only without encoders (with them, joint_states carries the counts);
        the trapezoidal rule on the wheel speeds at both ends of the step.
        """
        if self.joint_msg is None or self.plant.count_length:
            return
        if self.plant.wheel_positions is not None:      # the physics turns real joints
            self.joint_positions = list(self.plant.wheel_positions)
            return
        r = self.plant.config.wheel_radius
        w0 = wheel_joint_speeds(before[3:], self.plant.Jb, r)
        w1 = wheel_joint_speeds(self.plant.x[3:], self.plant.Jb, r)
        h = 0.5 * self.plant.period
        for i in range(len(self.joint_positions)):
            self.joint_positions[i] += h * (w0[i] + w1[i])
