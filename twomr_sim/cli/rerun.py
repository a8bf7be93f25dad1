"""``twomr rerun``: recompute a bag's voltages with the controller core and compare."""

from __future__ import annotations

import json
import sys

from ..bags.bag_source import BagDamaged, BagError
from ..bags.rerun import compare, controller_values, rerun, steps_from_bag
from . import common, outputs

NAME = "rerun"
HELP = "recompute a bag's voltages with the controller core and compare"
DESCRIPTION = ("Feed the bag's odometry and references into the controller core offline (no "
               "DDS), with the params stored in the bag or --params, and compare the voltages "
               "with the recorded ones.  Exit status 1 beyond --tolerance.")


def add_arguments(parser) -> None:
    """Declare ``twomr rerun``'s options."""
    parser.add_argument("bag", metavar="BAG")
    common.add_salvage(parser)
    common.add_params(parser, default=False, what="params file (use it to try other gains "
                      "on recorded data)")
    common.add_overrides(parser, example="controller_node.rho:=[4.0,4.0,6.0]")
    common.add_controllers(parser, one=True)
    parser.add_argument("--tolerance", type=common.number(float, 0.0, 1e3, unit="V"),
                        default=1e-9,
                        help="largest accepted |difference| per wheel [V] (default: "
                        "%(default)g)")
    parser.add_argument("--out", type=common.non_empty,
                        help="also write the comparison as JSON to this new file")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    common.add_topic_options(parser)


def run(args) -> int:
    """Check the inputs, rerun the core over the bag, compare, write --out last."""
    common.existing_path(args.bag, "bag")
    controller = common.one_controller(args)
    params = common.params_with_overrides(args, bag=args.bag)
    out = outputs.check_out(args.out, args.force, kind="file",
                            inputs=[args.bag, *(params or ())]) \
        if args.out else None
    try:
        steps, info = steps_from_bag(args.bag, common.topic_names(args))
        if not steps:
            raise common.UsageError(f"{args.bag}: no control steps to rerun (no odometry "
                                    "with answers)")
        values, source = controller_values(args.bag, info, params, controller)
        if params:
            source = common.params_label(params)
    except BagDamaged:
        raise                         # exit 1, said as it is
    except BagError as exc:
        raise common.UsageError(str(exc)) from None
    info["controller"] = info["controller"] or values["controller"]   # (the law rerun)
    if info["storage"].startswith("recovered"):       # a damaged bag: said, then used
        print(f"twomr rerun: warning: {args.bag}: {info['storage']}", file=sys.stderr)
    u_new, u_rec = rerun(steps, values, limited=info["limited_reference"])
    res = compare(u_new, u_rec)
    print(f"rerun of {args.bag}: {info['steps']} steps, {values['controller']} with "
          f"{source} ({info['mode']})")
    for i in range(len(res["max_abs_diff"])):
        print(f"  u{i + 1}: max |diff| {res['max_abs_diff'][i]:.3e} V, "
              f"RMS diff {res['rms_diff'][i]:.3e} V")
    worst = max(res["max_abs_diff"])
    if out is not None:
        outputs.staged_file(out, json.dumps({**res, **info, "tolerance": args.tolerance},
                                            indent=2) + "\n", replace=args.force)
    if info["mode"].startswith("approximate"):
        # a record-time pairing is not the node's arithmetic: no verdict at 1e-9 V
        print(f"rerun: approximate (no controller state topics in the bag: cmd_vel and "
              f"wheel_voltages paired by record time), differences up to {worst:.3e} V are "
              "not judged against --tolerance; record the controller's ~/ topics (twomr "
              "bringup --record does) for an exact rerun")
        return 0
    if not worst <= args.tolerance:
        print(f"rerun: differs from the recorded voltages by up to {worst:.3e} V "
              f"(tolerance {args.tolerance:g} V)", file=sys.stderr)
        return 1
    print(f"rerun: equal to the recorded voltages within {args.tolerance:g} V")
    return 0
