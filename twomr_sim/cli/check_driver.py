"""``twomr check-driver``: test a running base driver against the driver contract."""

from __future__ import annotations

import dataclasses
import sys

from twomr_control.parameters.config import load_scenario
from twomr_control.contracts.interfaces import frame_ids
from twomr_control.robot.kinematics import layout_jacobian

from ..commissioning.busy_machine import judged_busy
from ..commissioning.checks import failed, unjudged
from ..commissioning.driver_check import format_table, options_from
from ..commissioning.wiring import unequal_push
from . import common
from .security import check_secure, written_for

NAME = "check-driver"
#: It starts rclpy: the environment is checked first (twomr_control.contracts.environment).
USES_ROS = True
#: Exit status when a check failed while the machine or the driver was too busy to judge.
BUSY = 3
HELP = "test a running base driver against the driver contract"
DESCRIPTION = (
    "Connect to whatever runs on odom / wheel_voltages (a real driver, or plant_node in real "
    "time; with controller_node.measurement joint_states a ros2_control base's "
    "joint_states and commands_topic) and check twomr_msgs_docs/driver_contract.md: "
    "odometry rate, stamps, jitter, frames (or wheel joints), finite values; small voltages "
    "on each wheel alone and in combinations must move the base as the configured layout "
    "predicts (a swapped, inverted or differently placed wheel is named, with the fix; on "
    "joint_states: a command that moves another joint than its own; on N != 3 wheels, "
    "X-drives and + bases: one push along each body axis, a swapped or inverted wheel named "
    "with the faults these pushes cannot tell from it); the base must stop "
    "when commands stop.  Stop any controller first.  Ctrl-C sends 0 V.  Exit 0 pass, 1 a "
    "check failed, 2 nothing answers, 3 a motion check failed while the machine or the "
    "driver was too busy to judge it (late sends, bursty or sparse odometry: run it again "
    "on a quieter machine), 130 Ctrl-C.  Takes about 12 s.")


def add_arguments(parser) -> None:
    """Declare ``twomr check-driver``'s options."""
    common.add_params(parser, what="params file whose controller_node block gives the layout "
                      "(nominal_wheel_*), control_period and odom_qos")
    common.add_overrides(parser, example="controller_node.voltage_limit:=12.0")
    common.add_namespace(parser, "the robot's namespace, e.g. /robot1")
    parser.add_argument("--odom-topic", help="the base's odometry (default: <namespace>/odom; "
                        "with controller_node.measurement joint_states the base's "
                        "<namespace>/joint_states, read as the controller reads it)")
    parser.add_argument("--voltage-topic", help="(default: controller_node.commands_topic "
                        "under <namespace>: wheel_voltages, or e.g. "
                        "/wheel_voltage_controller/commands)")
    parser.add_argument("--volts", type=common.positive("V"), default=4.0,
                        help="test voltage on each pushed wheel [V] (default: %(default)s; at "
                        "most controller_node.voltage_limit)")
    parser.add_argument("--pulse", type=common.number(float, 0.1, 60.0, low_open=True,
                                                      unit="s"), default=0.8,
                        help="length of each push [s] (default: %(default)s)")
    parser.add_argument("--attempts", type=common.number(int, 1, 10, unit="runs"), default=3,
                        help="when the base moves with no command during the test (a slope, "
                        "a person, the simulated plant's scripted disturbance), so that a "
                        "motion check cannot be judged, run the whole sequence again, up to "
                        "this many runs in all; the table is the last run's (default: "
                        "%(default)s)")
    parser.add_argument("--discovery-timeout", type=common.positive("s", 600.0), default=5.0,
                        help="wait this long for the driver [s] (default: %(default)s)")
    parser.add_argument("--dead-man-limit", type=common.positive("s", 60.0), default=0.3,
                        help="the base must stop this soon after the last command [s] "
                        "(default: %(default)s: the contract's 0.1 s input_timeout plus "
                        "braking)")
    parser.add_argument("--odom-frame", help="expected header.frame_id (default: "
                        "controller_node.odom_frame with its tf_frame_prefix rule: "
                        "robot1/odom under --namespace /robot1)")
    parser.add_argument("--base-frame", help="expected child_frame_id (default: "
                        "controller_node.base_frame, prefixed the same way)")
    parser.add_argument("--secure", metavar="KEYSTORE",
                        help="run in the twomr_check_driver enclave of this SROS2 keystore "
                        "(twomr security keystore), enforced; refused in one line where the "
                        "middleware has no DDS security (twomr_msgs_docs/security.md)")


def run(args) -> int:
    """Check the protocol against the params, run it, print the table."""
    from ..ros.check_driver import check_driver
    files = common.params_with_overrides(args)
    sc = load_scenario(files)
    c = sc.controller
    J = layout_jacobian(c, "nominal_")
    why = unequal_push(J) if len(J) != 3 else None
    if why:
        raise common.UsageError(f"the base of {common.params_label(files)} has "
                                f"{len(J)} wheels and {why}")
    if args.volts > c["voltage_limit"]:
        raise common.UsageError(f"--volts {args.volts}: above controller_node.voltage_limit "
                                f"({c['voltage_limit']:g} V) of {common.params_label(files)}")
    ns = args.namespace or ""
    security = check_secure(args.secure, ns, ("twomr_check_driver",),
                            written_for(files, None, ns, False, False)) \
        if args.secure else None

    def under_ns(name):
        return name if name.startswith("/") or not ns else f"{ns}/{name}"
    measured = "joint_states" if c["measurement"] == "joint_states" else "odom"
    frames = frame_ids(c, ns)          # what a base under this namespace stamps
    opts = options_from(c, args.odom_topic or under_ns(measured),
                        args.voltage_topic or under_ns(c["commands_topic"]),
                        args.volts, args.pulse, args.discovery_timeout, args.dead_man_limit,
                        (args.odom_frame or frames[0], args.base_frame or frames[1]))
    opts = dataclasses.replace(opts, attempts=args.attempts)
    checks, stopped, busy = check_driver(opts, security)  # NothingAnswers: exit 2
    if stopped:
        print("check-driver: stopped; sent 0 V", file=sys.stderr)
        return 130
    print(f"check-driver: {opts.odom_topic} / {opts.voltage_topic}, test voltage "
          f"{opts.volts:g} V, layout of {common.params_label(files)}")
    print(format_table(checks))
    bad, open_ = failed(checks), unjudged(checks)
    if judged_busy(checks, busy):
        # a starved test (or driver) makes pushes short and stops late: not a wiring fault
        print("result: TOO BUSY TO JUDGE (" + ", ".join(bad + open_) + " not judged): "
              + busy + "; run it again with the machine less loaded")
        return BUSY
    if not bad and open_:
        print("result: NOT JUDGED (" + ", ".join(open_) + "): the base moved with no "
              "command while it was tested, so the data cannot tell an outside force from a "
              "fault; run it again with the base untouched, on level ground")
        return BUSY
    print("result: " + ("PASS" if not bad else "FAIL (" + ", ".join(bad) + ")"))
    return 1 if bad else 0
