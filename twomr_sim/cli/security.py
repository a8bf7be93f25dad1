"""``twomr security policy``: the nodes' least-privilege SROS2 policy for a robot."""

from __future__ import annotations

import sys

from twomr_control.config import load_scenario
from twomr_control.security_policy import policy_xml

from . import common

NAME = "security"
HELP = "write the least-privilege SROS2 policy of the three nodes (sros2's XML)"
DESCRIPTION = (
    "policy: write the SROS2 policy (sros2's policy XML, version 0.2.0) that lets each of "
    "plant_node, trajectory_node and controller_node publish, subscribe and serve exactly "
    "the topics and services it uses, in --namespace and with the params file's "
    "commands_topic, written from the interface table (twomr_control/interfaces.py). "
    "Feed it to `ros2 security create_permission` on a ROS install with security "
    "(twomr_msgs_docs/security.md). Prints to stdout unless --out is given.")


def add_arguments(parser) -> None:
    """Declare ``twomr security``'s options."""
    parser.add_argument("action", choices=("policy",),
                        help="what to write: policy (the permissions' source)")
    common.add_params(parser, what="params file (its commands_topic names the voltages)")
    common.add_overrides(parser, example="controller_node.commands_topic:=/wheels/commands")
    common.add_namespace(parser, "the robot's namespace, e.g. /robot1 (default: none)")
    parser.add_argument("--out", type=common.non_empty, metavar="FILE.xml",
                        help="write the policy to this new file (refused if it exists unless "
                        "--force) instead of stdout")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")


def run(args) -> int:
    """Check the params (and the output), then write the policy."""
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args))
    topic = scenario.controller["commands_topic"]
    if scenario.plant["commands_topic"] != topic:
        raise common.UsageError(
            f"controller_node.commands_topic {topic!r} and plant_node.commands_topic "
            f"{scenario.plant['commands_topic']!r} differ: the voltages would not reach the "
            "plant; set both to the same topic")
    out = common.check_out(args.out, args.force, kind="file", inputs=files or ()) \
        if args.out else None
    text = policy_xml(args.namespace or "/", topic)
    if out is None:
        sys.stdout.write(text)
    else:
        common.staged_file(out, text, replace=args.force)
        print(f"wrote {out}")
    return 0
