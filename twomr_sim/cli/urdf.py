"""``twomr urdf``: the base's robot description (URDF) from its layout parameters."""

from __future__ import annotations

from twomr_control.robot.description import urdf

from . import common

NAME = "urdf"
HELP = "write the base's URDF (body, three omni-wheel joints) from the params file"
DESCRIPTION = (
    "Write the URDF of the base that the params file's plant_node block describes: a "
    "massless root link base_frame (the frame the odometry moves), the body's mass and yaw "
    "inertia on a fixed child (base_link under base_frame:=base_footprint, REP 120's tree; "
    "base_link_inertia under base_link) and one continuous joint per wheel, named as on "
    "joint_states (wheel_joint_names), at wheel_angles / wheel_distances (or r_o) and axle "
    "height wheel_radius, its axis the one a positive joint velocity drives the wheel's "
    "drive direction about (wheel_signs included). For robot_state_publisher and RViz; "
    "plant_node publishes the same text on robot_description with "
    "publish_robot_description:=true. Prints to stdout unless --out is given.")


def add_arguments(parser) -> None:
    """Declare ``twomr urdf``'s options."""
    common.add_model_options(parser, "plant_node.wheel_radius:=0.03", "urdf", "URDF")


def run(args) -> int:
    """Check the params (and the output), then write the URDF."""
    return common.write_model(args, lambda plant, name: urdf(plant, robot_name=name))
