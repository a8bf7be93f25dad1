"""``twomr montecarlo``: many perturbed plants, simulated in vectorized batches."""

from __future__ import annotations

import contextlib
import os
import sys
import time

from twomr_control.parameters.config import load_scenario

from ..analysis import margin
from ..analysis import sobol
from ..analysis.plotting import FigureWorkers
from ..analysis.study_analysis import MIN_INTERVAL_RUNS
from ..analysis.montecarlo import write_outputs
from ..analysis.study_plan import RangesError, draw_table, load_ranges, param_limits
from ..analysis.study_run import run_study
from ..engine import batch_jit
from ..engine.batch_plants import VECTOR
from . import common, outputs

NAME = "montecarlo"
HELP = "robustness study: many perturbed plants, simulated in batches"
DESCRIPTION = (
    "Draw N plants from the ranges file (the controller keeps its nominal model), simulate "
    "them with each controller in batches (a compiled kernel on --workers threads when numba "
    "is installed, else numpy over the runs in --workers processes, or a Dask cluster; the "
    "same arithmetic as twomr sim either way), and write "
    "runs.csv (one row per run and controller, reproducible with twomr sim -p), summary.md "
    "(claim success rates, percentiles with bootstrap intervals, the worst case with the "
    "command that reruns it, a ranking of the parameters: rank regression, or Sobol' "
    "indices by SALib with --method sobol) and plots to --out. "
    "With --margin: scale all ranges about the nominal plant and find by bisection the "
    "factor at which more than 5 % of the runs fail --spec, per controller (margin.md).")
#: Most runs one study accepts [-] (memory grows with runs x controllers x periods).
MAX_RUNS = 100_000


def add_arguments(parser) -> None:
    """Declare ``twomr montecarlo``'s options."""
    common.add_params(parser, what="params file of the scenario")
    parser.add_argument("--runs", type=common.number(int, 1, MAX_RUNS), default=100,
                        help="plants to draw (default: %(default)s); with --method sobol the "
                        "base sample count, a power of 2: the study runs RUNS x (D + 2) "
                        "plants for D varied parameters")
    parser.add_argument("--method", choices=("rank", "sobol"), default="rank",
                        help="what ranks the parameters: rank regression on plain random "
                        "draws (rank), or Sobol' total- and first-order indices on Saltelli's "
                        "sample, by SALib (sobol; requirements/optional.txt) (default: "
                        "%(default)s)")
    common.add_controllers(parser, default="aismc,ismc,pid")
    parser.add_argument("--seed", type=common.number(int, 0, 2 ** 63 - 1), default=0,
                        help="seed of the draw, >= 0 (default: %(default)s)")
    parser.add_argument("--ranges", help="perturbation ranges (default: the package's "
                        "config/montecarlo.yaml)")
    parser.add_argument("--workers", type=common.number(int, 1, 1024),
                        help="threads (numba engine) or worker processes (numpy engine) "
                        "(default: all cores)")
    parser.add_argument("--engine", choices=("auto", "numba", "numpy"),
                        help="batch engine: numba (compiled, cached after the first run on "
                        "a machine), numpy, or auto: numba when installed (default: "
                        f"{batch_jit.ENV} or auto); the same numbers to 1e-9 m (micrometres with "
                        "encoder counts and integral_error pose: montecarlo.md)")
    parser.add_argument("--dask", metavar="ADDRESS",
                        help="send the chunks to this Dask scheduler, e.g. tcp://host:8786")
    common.add_overrides(parser, "plant_node.odom_twist_noise_std:=[0.003,0.003,0.03]")
    parser.add_argument("--margin", action="store_true",
                        help="find the robustness margin: the factor on all ranges (about the "
                        "nominal plant, the same draw at every factor) at which more than 5 %% "
                        "of the runs fail --spec, by bisection; writes margin.md / margin.json")
    parser.add_argument("--spec", default=margin.DEFAULT_SPEC,
                        help="--margin's requirement per run: comma-separated 'claims' (the "
                        "paper's, AISMC against ISMC: ISMC runs too) and FIGURE<=NUMBER with "
                        "FIGURE one of " + ", ".join(margin.SPEC_FIGURES) + " (SI units; "
                        "default: %(default)s)")
    parser.add_argument("--margin-steps", type=common.number(int, 1, 20), default=5,
                        help="--margin's bisection steps after the bracket is found (default: "
                        "%(default)s: the bracket is 1/32 of the first one)")
    common.add_out(parser)


def run(args) -> int:
    """Check everything, run the study, write its outputs into a new --out."""
    names = common.name_list(args.controllers, "--controllers")
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args),
                             overrides_source="--param")
    if scenario.wheel_mismatch():
        raise common.UsageError(scenario.wheel_mismatch())
    if scenario.plant["physics"] != "paper":
        raise common.UsageError(
            f"montecarlo batches the paper's physics only, not physics: "
            f"{scenario.plant['physics']}; run the MuJoCo plant seed by seed with twomr sim "
            "-p plant_node.noise_seed:=N, or bench/study_sim_to_sim.py")
    out = outputs.check_out(args.out, args.force, inputs=[*(files or ()), args.ranges])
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
    if args.method == "sobol":
        _check_sobol(args, ranges, ranges_path)
    workers = args.workers or os.cpu_count() or 1
    engine = _engine(args.engine, len(scenario.plant["wheel_angles"]))
    if args.margin:
        try:
            spec = margin.parse_spec(args.spec)
        except margin.SpecError as exc:
            raise common.UsageError(str(exc)) from None
        return _margin(args, names, files, scenario, out, ranges, spec, workers, engine)
    runs, problem = args.runs, None
    if args.method == "sobol":
        table, problem, runs = sobol.sample_table(ranges, args.runs, args.seed, VECTOR,
                                                  param_limits())
        print(f"Sobol' study: {args.runs} base samples x ({problem['num_vars']} parameters + "
              f"2) = {runs} plants per controller", flush=True)
    else:
        table = draw_table(ranges, args.runs, args.seed)
    if runs < MIN_INTERVAL_RUNS:
        print(f"twomr montecarlo: warning: {runs} run gives percentiles but no confidence "
              f"interval (at least {MIN_INTERVAL_RUNS} runs); summary.md says so",
              file=sys.stderr)
    t0 = time.perf_counter()
    procs = min(2, os.cpu_count() or 1)     # they import pyplot while the study runs
    with FigureWorkers(procs) if procs > 1 else contextlib.nullcontext() as figures:
        try:
            results = run_study(scenario, names, table, runs, workers, args.dask,
                                engine=engine)
        except OSError as exc:
            if not args.dask:
                raise
            raise common.RunFailed(f"--dask {args.dask}: cannot reach the scheduler "
                                   f"({exc})") from None
        wall = time.perf_counter() - t0
        with outputs.staged_folder(out, replace=args.force) as tmp:
            summary = write_outputs(tmp, results, table, runs, {
                "config": common.params_label(files), "config_files": [str(f) for f in files],
                "overrides": list(args.param or ()),
                "noisy": "odom_twist_noise_std" in table or any(
                    scenario.plant["odom_twist_noise_std"]),
                "ranges": ranges_path, "seed": args.seed,
                "workers": workers, "dask": args.dask, "engine": engine, "wall_time_s": wall,
                "controllers": names, "runs": runs, "method": args.method,
                "sobol_base": args.runs if problem else None}, sobol_problem=problem,
                figures=figures)
    for c in names:
        d = summary["controllers"][c]["final_distance"]
        print(f"{c}: final distance p5/p50/p95 {100 * d[5]:.2f} / {100 * d[50]:.2f} / "
              f"{100 * d[95]:.2f} cm")
    if "claims_all" in summary:
        print(f"all claims hold in {100 * summary['claims_all']:.1f} % of the runs")
    print(f"{runs} runs x {len(names)} controllers in {wall:.1f} s wall; "
          f"wrote {out}/runs.csv, summary.md and plots")
    return 0


def _check_sobol(args, ranges: dict, ranges_path: str) -> None:
    """Raise UsageError unless a Sobol' study can run as asked (before any work)."""
    if args.margin:
        raise common.UsageError("--method sobol and --margin: choose one (the margin scales "
                                "plain random draws)")
    if not sobol.available():
        raise common.UsageError("--method sobol needs SALib: pip install -r "
                                "requirements/optional.txt")
    if not sobol.is_power_of_two(args.runs):
        raise common.UsageError(f"--method sobol: --runs {args.runs} is the base sample count "
                                "of Saltelli's scheme and must be a power of 2 (e.g. 64)")
    varied = sobol.problem_of(ranges, VECTOR)["num_vars"]
    if varied == 0:
        raise common.UsageError(f"--method sobol: {ranges_path}: every range is a single "
                                "value: nothing to rank")
    if args.runs * (varied + 2) > MAX_RUNS:
        raise common.UsageError(f"--method sobol: --runs {args.runs} x ({varied} parameters "
                                f"+ 2) = {args.runs * (varied + 2)} plants, more than "
                                f"{MAX_RUNS}: use a smaller --runs")


def _engine(asked: str | None, wheels: int = 3) -> str:
    """Return --engine (or TWOMR_BATCH_ENGINE) as numba or numpy; UsageError if it can't be.

    A base of N != 3 wheels runs on numpy (the compiled kernel is written for three).
    """
    if wheels != 3:
        if asked == "numba":
            raise common.UsageError(f"--engine numba: the compiled batch runs three-wheel "
                                    f"bases; these params have {wheels} wheels (use numpy)")
        return "numpy"
    try:
        return batch_jit.engine(asked)
    except ValueError as exc:
        raise common.UsageError(str(exc)) from None


def _margin(args, names, files, scenario, out, ranges, spec, workers, engine) -> int:
    """Run ``--margin``: per controller the bisection of the range factor."""
    import json

    table = draw_table(ranges, args.runs, args.seed)
    t0 = time.perf_counter()
    found = margin.margin_study(scenario, names, table, spec, args.spec, args.runs,
                                args.margin_steps, workers, args.dask, engine,
                                log=lambda line: print(line, flush=True))
    wall = time.perf_counter() - t0
    text = _margin_md(found, args, files, wall)
    with outputs.staged_folder(out, replace=args.force) as tmp:
        (tmp / "margin.json").write_text(json.dumps(
            {"spec": args.spec, "runs": args.runs, "seed": args.seed,
             "max_fail_rate": margin.MAX_FAIL_RATE, "wall_time_s": wall,
             "config": common.params_label(files), "controllers": found}, indent=2) + "\n")
        (tmp / "margin.md").write_text(text)
    for c, f in found.items():
        print(_margin_line(c, f))
    print(f"wrote {out}/margin.md ({wall:.1f} s wall)")
    return 0


def _margin_line(c: str, f: dict) -> str:
    if f["nominal_fails"]:
        lv = f["levels"][0]
        return (f"{c}: margin 0: the nominal plant already fails the spec in "
                f"{100 * lv['fail_rate']:.1f} % of the runs (its noise seeds)")
    if f["beyond"]:
        return f"{c}: margin beyond {margin.MAX_FACTOR:g} x the ranges (it never failed)"
    lo, hi = f["margin"]
    at = {lv["factor"]: lv for lv in f["levels"]}

    def rate(x):
        lv = at[x]
        a, b = lv["interval"]
        return f"{100 * lv['fail_rate']:.1f} % [{100 * a:.1f}, {100 * b:.1f}]"
    return (f"{c}: margin between {lo:.4g} and {hi:.4g} x the ranges (failing runs "
            f"{rate(lo)} at {lo:.4g}, {rate(hi)} at {hi:.4g}; 95 % Wilson intervals)")


def _margin_md(found: dict, args, files, wall: float) -> str:
    lines = [f"# twomr montecarlo --margin: {args.runs} runs per level", "",
             f"Config `{common.params_label(files)}`, seed {args.seed}, spec `{args.spec}`; "
             f"a factor fails when more than {100 * margin.MAX_FAIL_RATE:g} % of its runs fail "
             "the spec. The ranges are scaled about the nominal plant (factor 0: the params "
             "file's robot, 1: the ranges as written), the same draw at every factor. "
             f"{wall:.1f} s wall.", ""]
    lines += [f"- {_margin_line(c, f)}" for c, f in found.items()]
    lines += ["", "| controller | factor | failing runs | 95 % interval | of them not "
              "simulated |", "|---|---|---|---|---|"]
    for c, f in found.items():
        for lv in sorted(f["levels"], key=lambda x: x["factor"]):
            a, b = lv["interval"]
            lines.append(f"| {c} | {lv['factor']:.4g} | {lv['failures']} / {lv['runs']} | "
                         f"{100 * a:.1f} - {100 * b:.1f} % | {lv.get('not_simulated', 0)} |")
    if any(lv.get("not_simulated") for f in found.values() for lv in f["levels"]):
        lines += ["", f"Not simulated: runs whose plant needs more than {margin.MAX_SUBSTEPS} RK4 "
                  "sub-steps a control period to integrate stably (the clipped ranges reach "
                  "a mass or inertia near its lower limit); they count as failing."]
    lines.append("")
    return "\n".join(lines)
