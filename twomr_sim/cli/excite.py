"""``twomr excite``: record an excitation run for ``twomr identify``."""

from __future__ import annotations

from twomr_control.reference import trajectory
from twomr_control.parameters.config import load_scenario
from twomr_control.robot.kinematics import layout_jacobian

from ..commissioning.excitation import path_extent, peak_wheel_speed, size_for
from . import common
from .system_run import run_system

NAME = "excite"
#: It starts rclpy: the environment is checked first (twomr_control.contracts.environment).
USES_ROS = True
HELP = "record an excitation run for twomr identify"
DESCRIPTION = (
    "Run the trajectory profile 'excitation' (a multisine on vx, vy and w) through "
    "controller_node against whatever driver is up (real time; the driver replaces "
    "plant_node), recording every topic.  Its amplitude is sized so that the fastest wheel "
    "peaks at --wheel-speed (what identify needs; the wheel layout from controller_node's "
    "nominal_wheel_*), unless -p trajectory_node.excitation_amplitude:=[...] sets it; the "
    "run is refused when the reference path would leave --max-distance around its start.  "
    "It begins with --rest seconds at rest (zero reference), where twomr tune --noise-from "
    "measures the odometry's noise.  "
    "--simulate runs it against the simulated plant in lockstep instead (disturbance off "
    "unless a -p sets it).  Then: twomr identify BAG --mass M.")


def add_arguments(parser) -> None:
    """Declare ``twomr excite``'s options."""
    common.add_params(parser)
    parser.add_argument("--record", required=True, metavar="DIR", type=common.non_empty,
                        help="new bag folder")
    parser.add_argument("--duration", type=common.number(float, 4.0, common.MAX_DURATION,
                                                         low_open=True, unit="s"),
                        default=120.0,
                        help="length of the excitation [s] (default: %(default)s, which gives "
                        "identify beta within 10 %% on the examples; > 4 s: it fades in and out "
                        "over 2 s each)")
    parser.add_argument("--rest", type=common.number(float, 0.0, 600.0, unit="s"),
                        default=3.0,
                        help="the base at rest with a zero reference for this long before the "
                        "excitation [s], recorded for twomr tune --noise-from (default: "
                        "%(default)s; the run lasts --duration + --rest)")
    parser.add_argument("--wheel-speed", type=common.positive("m/s", 5.0), default=0.7,
                        help="peak rim speed of the fastest wheel [m/s] the amplitude is "
                        "sized for (default: %(default)s)")
    parser.add_argument("--max-distance", type=common.positive("m", 100.0), default=1.0,
                        help="refuse an excitation whose reference path leaves this distance "
                        "from its start [m] (default: %(default)s; keep a clear area twice "
                        "as wide)")
    parser.add_argument("--simulate", action="store_true",
                        help="start the simulated plant too, in lockstep")
    common.add_namespace(parser, "the robot's namespace, e.g. /robot1")
    common.add_storage(parser)
    common.add_foreign_check(parser)
    common.add_overrides(parser, "trajectory_node.excitation_amplitude:=[0.2,0.2,1.0]")


def _size(args, extra: dict) -> None:
    """Set the amplitude from --wheel-speed (unless a -p set it); check the space it needs."""
    traj = extra["trajectory_node"]
    sc = load_scenario(common.params_of(args), overrides=extra)
    J = layout_jacobian(sc.controller, "nominal_")
    tr = sc.trajectory
    if "excitation_amplitude" not in traj:
        traj["excitation_amplitude"] = list(size_for(sc, args.wheel_speed, args.duration))
        tr = load_scenario(common.params_of(args), overrides=extra).trajectory
    profile = trajectory.from_params(tr)
    extent = path_extent(profile, tr["duration"])
    peak = peak_wheel_speed(profile, tr["duration"], J)
    amp = ", ".join(f"{a:.3g}" for a in tr["excitation_amplitude"])
    if not any(tr["excitation_amplitude"]):
        raise common.UsageError(
            f"trajectory_node.excitation_amplitude [{amp}]: an excitation of zero amplitude "
            "moves nothing to identify; leave it out (--wheel-speed sizes it) or give one "
            "above zero")
    if extent > args.max_distance:
        raise common.UsageError(
            f"the excitation (amplitude [{amp}], fastest wheel {peak:.2f} m/s) goes "
            f"{extent:.2f} m from its start, over --max-distance {args.max_distance:g} m: lower "
            "--wheel-speed, raise excitation_band's low end, or allow more space")
    print(f"excitation: amplitude [{amp}] (m/s, m/s, rad/s), fastest wheel {peak:.2f} m/s, "
          f"path within {extent:.2f} m of its start")


def run(args) -> int:
    """Run the excitation profile through the controller, recording."""
    extra = common.overrides_of(args) or {}
    traj = extra.setdefault("trajectory_node", {})
    traj.setdefault("profile", "excitation")
    traj["duration"] = float(args.duration) + float(args.rest)
    traj["excitation_rest"] = float(args.rest)
    if args.simulate:    # identification assumes no disturbance; a -p can still set one
        extra.setdefault("plant_node", {}).setdefault("disturbance_amplitude", 0.0)
    _size(args, extra)
    rc, _ = run_system("excite", params=common.params_of(args), lockstep=args.simulate,
                       duration=traj["duration"], record=args.record, storage=args.storage,
                       compression=common.compression_of(args),
                       namespace=args.namespace or "", extra=extra,
                       foreign_check=args.foreign_check,
                       nodes=None if args.simulate else ("trajectory_node", "controller_node"))
    if rc == 0:
        print(f"bag: {args.record}; next: twomr identify {args.record} --mass M "
              "--out identified.yaml")
    return rc
