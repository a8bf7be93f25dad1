"""``twomr montecarlo``: many perturbed plants, simulated in vectorized batches."""

from __future__ import annotations

import os
import time

from twomr_control.config import load_scenario

from ..analysis.montecarlo import (RangesError, draw_table, load_ranges, run_study,
                                   with_study_step, write_outputs)
from . import common

NAME = "montecarlo"
HELP = "robustness study: many perturbed plants, simulated in batches"
DESCRIPTION = (
    "Draw N plants from the ranges file (the controller keeps its nominal model), simulate "
    "them with each controller in vectorized batches (numpy over the runs; the same "
    "arithmetic as twomr sim), split over --workers processes or a Dask cluster, and write "
    "runs.csv (one row per run and controller, reproducible with twomr sim -p), summary.md "
    "(claim success rates, percentiles) and plots to --out.")
#: Most runs one study accepts [-] (memory grows with runs x controllers x periods).
MAX_RUNS = 100_000


def add_arguments(parser) -> None:
    """Declare ``twomr montecarlo``'s options."""
    common.add_params(parser, what="params file of the scenario")
    parser.add_argument("--runs", type=common.number(int, 1, MAX_RUNS), default=100,
                        help="plants to draw (default: %(default)s)")
    common.add_controllers(parser, default="aismc,ismc,pid")
    parser.add_argument("--seed", type=common.number(int, 0, 2 ** 63 - 1), default=0,
                        help="seed of the draw, >= 0 (default: %(default)s)")
    parser.add_argument("--ranges", help="perturbation ranges (default: the package's "
                        "config/montecarlo.yaml)")
    parser.add_argument("--workers", type=common.number(int, 1, 1024),
                        help="worker processes (default: all cores)")
    parser.add_argument("--dask", metavar="ADDRESS",
                        help="send the chunks to this Dask scheduler, e.g. tcp://host:8786")
    common.add_overrides(parser, "plant_node.odom_twist_noise_std:=[0.003,0.003,0.03]")
    common.add_out(parser)


def run(args) -> int:
    """Check everything, run the study, write its outputs into a new --out."""
    names = common.name_list(args.controllers, "--controllers")
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args),
                             overrides_source="--param")
    out = common.check_out(args.out, args.force)
    ranges_path = args.ranges or str(common.share_dir() / "config" / "montecarlo.yaml")
    try:
        ranges = load_ranges(ranges_path)
    except RangesError as exc:
        raise common.UsageError(str(exc)) from None
    if args.dask:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise common.UsageError("--dask needs dask.distributed: pip install -r "
                                    "requirements/optional.txt") from None
    workers = args.workers or os.cpu_count() or 1
    table = draw_table(ranges, args.runs, args.seed)
    stepped = with_study_step(scenario, table, args.runs)
    step = stepped.plant["integration_step"]
    shortened = step < scenario.plant["integration_step"]
    t0 = time.perf_counter()
    try:
        results = run_study(stepped, names, table, args.runs, workers, args.dask)
    except OSError as exc:
        if not args.dask:
            raise
        raise common.RunFailed(f"--dask {args.dask}: cannot reach the scheduler "
                               f"({exc})") from None
    wall = time.perf_counter() - t0
    with common.staged_folder(out) as tmp:
        summary = write_outputs(tmp, results, table, args.runs, {
            "config": common.params_label(files), "ranges": ranges_path, "seed": args.seed,
            "workers": workers, "dask": args.dask, "wall_time_s": wall,
            "controllers": names, "runs": args.runs,
            "integration_step": step if shortened else None})
    for c in names:
        d = summary["controllers"][c]["final_distance"]
        print(f"{c}: final distance p5/p50/p95 {100 * d[5]:.2f} / {100 * d[50]:.2f} / "
              f"{100 * d[95]:.2f} cm")
    if "claims_all" in summary:
        print(f"all claims hold in {100 * summary['claims_all']:.1f} % of the runs")
    print(f"{args.runs} runs x {len(names)} controllers in {wall:.1f} s wall; "
          f"wrote {out}/runs.csv, summary.md and plots")
    return 0
