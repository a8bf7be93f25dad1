"""``twomr bringup``: start plant, trajectory and controller nodes as ``ros2 run`` would."""

from __future__ import annotations

from ..system.keystore import BRINGUP_ENCLAVES
from . import common
from .security import check_secure, written_for
from .system_run import run_system

NAME = "bringup"
#: It starts rclpy: the environment is checked first (twomr_control.contracts.environment).
USES_ROS = True
HELP = "start plant, trajectory and controller nodes as ros2 run would"
DESCRIPTION = ("Start plant_node, trajectory_node and controller_node as separate processes "
               "with --ros-args --params-file PARAMS, forward Ctrl-C / SIGTERM, stop them all "
               "cleanly; exit status 1 if a node died.  DDS discovery defaults to LOCALHOST "
               "unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.  --driver starts the trajectory "
               "and controller only, for a real base whose driver is up.")


def add_arguments(parser) -> None:
    """Declare ``twomr bringup``'s options."""
    common.add_params(parser)
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true",
                      help="simulation in lockstep: the plant publishes /clock and steps only "
                      "when the controller has answered (controller on sim time, trajectory "
                      "on /clock)")
    mode.add_argument("--driver", action="store_true",
                      help="a real base: start trajectory_node and controller_node only, "
                      "against the driver that publishes odom and reads wheel_voltages "
                      "(twomr_msgs_docs/driver_contract.md); --record records it too")
    parser.add_argument("--duration", type=common.duration,
                        help="stop after this much trajectory time [s]: simulated time with "
                        "--lockstep; in real time, counted from the first cmd_vel (node "
                        f"start-up is not counted); at most {common.MAX_DURATION:g} s")
    parser.add_argument("--record", metavar="DIR", type=common.non_empty,
                        help="record every topic of the system to a new rosbag2 bag DIR")
    common.add_storage(parser)
    common.add_controllers(parser, one=True)
    common.add_overrides(parser)
    common.add_namespace(parser, "ROS namespace for all nodes, e.g. /robot1")
    parser.add_argument("--stall-timeout", type=common.positive("s", 3600.0), default=5.0,
                        metavar="SECONDS",
                        help="lockstep: stop every node and exit 1, saying which message is "
                        "missing from which node, when simulated time has not advanced for "
                        "this long (wall time; default: %(default)g)")
    common.add_foreign_check(parser)
    parser.add_argument("--secure", metavar="KEYSTORE",
                        help="run every node, and bring-up's own supervisor and recorder, in "
                        "its enclave of this SROS2 keystore (twomr security keystore), "
                        "enforced; refused in one line where the "
                        "middleware has no DDS security (this machine's PyPI Fast DDS), "
                        "never run unsecured (twomr_msgs_docs/security.md)")


def run(args) -> int:
    """Start the nodes, wait for the end, report the bag."""
    extra = common.overrides_of(args, common.one_controller(args))
    security = check_secure(args.secure, args.namespace or "", BRINGUP_ENCLAVES,
                            written_for(common.params_of(args), extra, args.namespace,
                                        args.lockstep, args.record is not None)) \
        if args.secure else None
    rc, b = run_system("bringup", report_interrupted=True, params=common.params_of(args),
                       lockstep=args.lockstep, duration=args.duration, record=args.record,
                       storage=args.storage, compression=common.compression_of(args),
                       namespace=args.namespace or "", extra=extra,
                       stall_timeout=args.stall_timeout, foreign_check=args.foreign_check,
                       nodes=("trajectory_node", "controller_node") if args.driver else None,
                       security=security)
    if b is not None and b.recorder is not None:
        total = sum(b.recorder.counts.values())
        print(f"bag: {args.record} ({total} messages on {len(b.recorder.counts)} topics)")
    return rc
