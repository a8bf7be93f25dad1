"""``twomr mjcf``: the base as a MuJoCo model (MJCF) from its layout parameters."""

from __future__ import annotations

from twomr_control.parameters.config import load_scenario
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
    common.add_params(parser, what="params file whose plant_node block gives the base")
    common.add_overrides(parser, example="plant_node.mujoco_rollers:=24")
    parser.add_argument("--out", type=common.non_empty, metavar="FILE.xml",
                        help="write the MJCF to this new file (refused if it exists unless "
                        "--force) instead of stdout")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--name", default="twomr", type=common.non_empty,
                        help="the model's name in the MJCF (default: %(default)s)")


def run(args) -> int:
    """Check the params (and the output), then write the MJCF."""
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args))
    try:
        text = mjcf(scenario.plant.as_dict(), model_name=args.name)
    except ValueError as exc:           # wheels heavier than the robot, say
        raise common.UsageError(f"the params do not make a base: {exc}") from None
    out = common.text_out(args, files or ())
    common.write_text_out(out, text, args.force)
    return 0
