"""The messages a planar base publishes: odometry and its odom -> base_link transform.

Both nodes fill them the same way: plant_node for its odometry, ground truth
and /tf, controller_node for the wheel odometry of a ros2_control base; and the
small checks both make on what they read (stamps, finite values).
"""

from __future__ import annotations

import math

from ..robot.kinematics import yaw_quaternion


def set_planar_odometry(msg, stamp, pose, twist) -> None:
    """Fill a nav_msgs/Odometry: ``pose`` ``[x, y, theta]`` in its frame, body ``twist``.

    The yaw becomes the quaternion ``(0, 0, sin(theta / 2), cos(theta / 2))``;
    ``stamp`` is a builtin_interfaces/Time.
    """
    x, y, th = pose
    msg.header.stamp = stamp
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = yaw_quaternion(th)
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.angular.z = twist


def odom_transform(frame: str, child: str):
    """Return a tf2_msgs/TFMessage with one transform ``frame`` -> ``child`` to fill."""
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage      # built into the venv where PyPI has none
    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = frame, child
    return TFMessage(transforms=[t])


def set_transform_from(tf_msg, odom) -> None:
    """Set ``tf_msg``'s transform to the pose and stamp of the Odometry ``odom``."""
    t = tf_msg.transforms[0]
    t.header.stamp = odom.header.stamp
    p = odom.pose.pose
    t.transform.translation.x, t.transform.translation.y = p.position.x, p.position.y
    t.transform.rotation = p.orientation


def stamp_ns(header) -> int:
    """Return a header's stamp in [ns]."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def finite(*xs) -> bool:
    """Tell whether every number of a reading is finite."""
    return all(math.isfinite(x) for x in xs)


def covariance_diagonal(d6, std3=(0.0, 0.0, 0.0)) -> list:
    """Return a 6x6 row-major covariance: diagonal ``d6`` plus a noise model's variances.

    ``d6``: (x, y, z, roll, pitch, yaw) [m^2, rad^2 or (m/s)^2, (rad/s)^2], a
    parameter's diagonal; ``std3``: the noise model's [x, y, yaw] standard
    deviations, squared and added (none for the controller's wheel odometry).
    """
    noise = (std3[0] ** 2, std3[1] ** 2, 0.0, 0.0, 0.0, std3[2] ** 2)
    c = [0.0] * 36
    for i in range(6):
        c[7 * i] = float(d6[i]) + noise[i]
    return c
