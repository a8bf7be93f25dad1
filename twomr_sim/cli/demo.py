"""``twomr demo``: the main job, the paper's U-turn through the three nodes, bags and report."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from twomr_control.parameters.config import load_scenario

from ..bags.bag_report import report_bags
from ..system.plan import plan
from . import common, outputs
from .system_run import run_system

NAME = "demo"
#: It starts rclpy: the environment is checked first (twomr_control.contracts.environment).
USES_ROS = True
HELP = "the main job: paper U-turn over ROS (AISMC, ISMC), bags and report"
DESCRIPTION = ("Run the paper's U-turn through the three ROS nodes in lockstep, once per "
               "controller, record each run to a bag, and write the paper-style report "
               "computed from the bags.  Prints the output folder at the end.")


def add_arguments(parser) -> None:
    """Declare ``twomr demo``'s options."""
    common.add_params(parser)
    common.add_overrides(parser, example="plant_node.physics:=mujoco")
    common.add_controllers(parser, default="aismc,ismc")
    parser.add_argument("--out", type=common.non_empty,
                        help="new output folder (default: out/demo-<date>-<time>)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --out that an earlier twomr demo wrote "
                        "(never another folder; the old one stays until the new run is done)")
    common.add_storage(parser)
    parser.add_argument("--verbose", action="store_true", help="show the nodes' logs")
    common.add_foreign_check(parser)


def run(args) -> int:
    """Check every run's plan, then run, record and report them one by one."""
    names = common.name_list(args.controllers, "--controllers")   # all checked up front
    files = common.params_with_overrides(args)
    out = Path(args.out or time.strftime("out/demo-%Y%m%d-%H%M%S"))
    outputs.check_out(out, force=args.force, inputs=files or ())
    duration = load_scenario(files).trajectory["duration"]
    for ctrl in names:
        plan(files, True, duration, {"controller_node": {"controller": ctrl}})
    try:
        metrics = _runs(args, names, files, duration, out)
    except _Stopped as stop:            # the reason is said already; nothing is left
        return stop.status
    report_dir = out / "report"
    for label, m in metrics.items():
        d = m.get("final_distance_to_ideal_end")
        print(f"{label}: final distance to ideal end "
              f"{'n/a' if d is None else f'{d * 100:.2f} cm'}")
    print(f"report: {report_dir / 'report.md'}")
    print(f"demo output: {out.resolve()} (report: {(report_dir / 'report.md').resolve()})")
    return 0


class _Stopped(Exception):
    """A run of the demo failed (its reason already said): the exit status to return."""

    def __init__(self, status: int):
        super().__init__(status)
        self.status = status


def _runs(args, names, files, duration: float, out: Path) -> dict:
    """Run and record every controller into a staging folder renamed to ``out``, then report.

    A failed or interrupted run leaves nothing; ``--force`` replaces an earlier
    demo's folder only once the new runs are complete.  Returns the report's metrics.
    """
    bags = []
    with outputs.staged_folder(out, replace=args.force) as stage:
        for ctrl in names:
            bag = stage / "bags" / ctrl
            print(f"demo: {ctrl} through plant_node, trajectory_node and controller_node "
                  f"in lockstep, {duration:g} s simulated, recording {out / 'bags' / ctrl}",
                  flush=True)
            rc, b = run_system("demo", quiet=not args.verbose, params=files, lockstep=True,
                               duration=duration, record=bag, storage=args.storage,
                               foreign_check=args.foreign_check,
                               extra={"controller_node": {"controller": ctrl}})
            if rc == 2:
                raise _Stopped(2)
            if rc == 130:
                raise KeyboardInterrupt
            if rc != 0:
                print(f"demo: the {ctrl} run failed; run with --verbose to see the node logs",
                      file=sys.stderr)
                raise _Stopped(1)
            print(f"demo: {ctrl}: {duration:g} s simulated in {b.wall_time:.1f} s wall "
                  f"({duration / b.wall_time:.1f}x real time, start-up included), "
                  f"{sum(b.recorder.counts.values())} messages recorded", flush=True)
            bags.append(str(out / "bags" / ctrl))
    # the report from the bags where they now lie, so that it names their real paths
    with outputs.staged_folder(out / "report") as tmp:
        _, metrics = report_bags(bags, tmp, None, None, None)
    return metrics
