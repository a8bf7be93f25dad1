"""``twomr mjcf``: the base as a MuJoCo model (MJCF) from its layout parameters."""

from __future__ import annotations

from twomr_control.robot.mjcf import mjcf

from . import common

NAME = "mjcf"
HELP = "write the base's MuJoCo model (free body, omni wheels with rollers, motors) as MJCF"
DESCRIPTION = (
    "Write the MJCF that physics:=mujoco simulates, for the base that the params file's "
    "plant_node block describes: a free body whose total mass and yaw inertia (wheels and "
    "rollers included) are mass and inertia, a hinge per wheel named as on joint_states "
    "(wheel_joint_names) at wheel_angles / wheel_distances (or r_o), mujoco_rollers passive "
    "rollers on each, a motor per wheel whose torque is wheel_radius (alpha u - beta v) "
    "within +-voltage_limit, a floor, and the contact and joint friction of "
    "twomr_msgs_docs/mujoco.md. Load it in MuJoCo's viewer (python -m mujoco.viewer "
    "--mjcf FILE) or your own simulation. Prints to stdout unless --out is given.")


def add_arguments(parser) -> None:
    """Declare ``twomr mjcf``'s options."""
    common.add_model_options(parser, "plant_node.mujoco_rollers:=24", "xml", "MJCF")


def run(args) -> int:
    """Check the params (and the output), then write the MJCF."""
    return common.write_model(args, lambda plant, name: mjcf(plant.as_dict(), model_name=name))
