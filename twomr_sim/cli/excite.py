"""``twomr excite``: record an excitation run for ``twomr identify``."""

from __future__ import annotations

from . import common
from .system_run import run_system

NAME = "excite"
HELP = "record an excitation run for twomr identify"
DESCRIPTION = (
    "Run the trajectory profile 'excitation' (a multisine on vx, vy and w, bounded by "
    "trajectory_node.excitation_amplitude) through controller_node against whatever driver "
    "is up (real time; the driver replaces plant_node), recording every topic.  --simulate "
    "runs it against the simulated plant in lockstep instead (disturbance off unless a -p "
    "sets it).  Then: twomr identify BAG --mass M.")


def add_arguments(parser) -> None:
    """Declare ``twomr excite``'s options."""
    common.add_params(parser)
    parser.add_argument("--record", required=True, metavar="DIR", type=common.non_empty,
                        help="new bag folder")
    parser.add_argument("--duration", type=common.number(float, 4.0, common.MAX_DURATION,
                                                         low_open=True, unit="s"),
                        default=90.0,
                        help="length of the excitation [s] (default: %(default)s; > 4 s: it "
                        "fades in and out over 2 s each)")
    parser.add_argument("--simulate", action="store_true",
                        help="start the simulated plant too, in lockstep")
    common.add_namespace(parser, "the robot's namespace, e.g. /robot1")
    common.add_storage(parser)
    common.add_overrides(parser, "trajectory_node.excitation_amplitude:=[0.2,0.2,1.0]")


def run(args) -> int:
    """Run the excitation profile through the controller, recording."""
    extra = common.overrides_of(args) or {}
    traj = extra.setdefault("trajectory_node", {})
    traj.setdefault("profile", "excitation")
    traj["duration"] = float(args.duration)
    if args.simulate:    # identification assumes no disturbance; a -p can still set one
        extra.setdefault("plant_node", {}).setdefault("disturbance_amplitude", 0.0)
    rc, _ = run_system("excite", params=common.params_of(args), lockstep=args.simulate,
                       duration=args.duration, record=args.record, storage=args.storage,
                       namespace=args.namespace or "", extra=extra,
                       nodes=None if args.simulate else ("trajectory_node", "controller_node"))
    if rc == 0:
        print(f"bag: {args.record}; next: twomr identify {args.record} --mass M "
              "--out identified.yaml")
    return rc
