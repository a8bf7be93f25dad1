"""``twomr report``: metrics and paper-style figures from one or more bags."""

from __future__ import annotations

import sys

from twomr_control.parameters.config import load_scenario

from ..bags.bag_source import BagDamaged, BagError
from ..bags.bag_report import report_bags
from . import common, outputs

NAME = "report"
HELP = "metrics and paper-style figures from one or more bags"
DESCRIPTION = ("Read bags (mcap or sqlite3; written by twomr bringup --record or by ros2 bag "
               "record with the same topics), overlay them and write report.md, metrics.json, "
               "figures and one timeseries.csv per bag into --out.")


def add_arguments(parser) -> None:
    """Declare ``twomr report``'s options."""
    parser.add_argument("bags", nargs="+", metavar="BAG")
    common.add_salvage(parser)
    common.add_out(parser)
    parser.add_argument("--labels", help="comma-separated names for the runs "
                        "(default: the controller recorded in each bag, else its folder name)")
    common.add_params(parser, default=False, what="params file for the ideal path")
    common.add_overrides(parser, example="trajectory_node.duration:=20.0")
    common.add_topic_options(parser)


def run(args) -> int:
    """Check the inputs, read the bags, write the report into a new --out."""
    labels = args.labels.split(",") if args.labels else None
    if labels and len(labels) != len(args.bags):
        raise common.UsageError(f"--labels names {len(labels)} runs for {len(args.bags)} bags")
    for bag in args.bags:
        common.existing_path(bag, "bag")
    if args.param and not args.params and len(args.bags) > 1:
        raise common.UsageError("-p with several bags: give --params FILE to put the items on "
                                "(each bag stores its own params)")
    files = common.params_with_overrides(args, bag=args.bags[0])
    scenario = load_scenario(files) if files else None     # checked first
    out = outputs.check_out(args.out, args.force, inputs=[*args.bags, *(files or ())])
    try:
        with outputs.staged_folder(out, replace=args.force) as tmp:
            report, metrics = report_bags(args.bags, tmp, common.topic_names(args), labels,
                                          scenario)
    except BagDamaged:
        raise                         # exit 1, said as it is
    except BagError as exc:
        raise common.UsageError(str(exc)) from None
    for label, m in metrics.items():
        if "missing_data" in m:              # a bag of another tool: say what was missing
            print(f"twomr report: warning: {label}: no data for "
                  + ", ".join(m["missing_data"]["columns"]) + " ("
                  + m["missing_data"]["topics"] + "); name the topics with --cmd-vel-topic, "
                  "--voltage-topic, --state-ns or --namespace", file=sys.stderr)
        d = m.get("final_distance_to_ideal_end")
        print(f"{label}: final distance to ideal end "
              f"{'n/a' if d is None else f'{d * 100:.2f} cm'}")
    print(f"report: {out / report.name}")
    return 0
