"""``twomr urdf``: the base's robot description (URDF) from its layout parameters."""

from __future__ import annotations

from twomr_control.parameters.config import load_scenario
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
    common.add_params(parser, what="params file whose plant_node block gives the base")
    common.add_overrides(parser, example="plant_node.wheel_radius:=0.03")
    parser.add_argument("--out", type=common.non_empty, metavar="FILE.urdf",
                        help="write the URDF to this new file (refused if it exists unless "
                        "--force) instead of stdout")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--name", default="twomr", type=common.non_empty,
                        help="the robot's name in the URDF (default: %(default)s)")


def run(args) -> int:
    """Check the params (and the output), then write the URDF."""
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args))
    out = common.text_out(args, files or ())
    common.write_text_out(out, urdf(scenario.plant, robot_name=args.name), args.force)
    return 0
