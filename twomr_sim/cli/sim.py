"""``twomr sim``: run a scenario in one process (no DDS) and write CSV, metrics, figures."""

from __future__ import annotations

import time

from twomr_control.parameters.config import load_scenario

from ..analysis.run_report import guides_from
from ..analysis.run_outputs import write_open_loop_outputs, write_run_outputs
from ..engine.simulator import ideal_path, simulate, simulate_open_loop
from ..engine.timeseries import read_voltage_csv
from . import common, outputs

NAME = "sim"
HELP = "run the scenario in-process (no DDS) and write CSV, metrics, figures"
DESCRIPTION = ("Run a params file's scenario in one process (no DDS): plant, reference and "
               "controller stepped once per plant step_period.  Writes timeseries.csv, "
               "metrics.json, report.md and the paper's figures to --out.")


def add_arguments(parser) -> None:
    """Declare ``twomr sim``'s options."""
    common.add_params(parser)
    g = parser.add_mutually_exclusive_group()
    common.add_controllers(g)
    g.add_argument("--open-loop", metavar="VOLTAGES.csv",
                   help="drive the plant alone with a t,u1,u2,u3 file (u4 .. for more wheels; "
                   "zero-order hold)")
    parser.add_argument("--duration", type=common.positive("s"),
                        help="simulated time [s] (default: trajectory_node.duration, or the "
                        f"voltage file's last t; at most {common.MAX_ROWS:,} control periods)")
    common.add_overrides(parser, "plant_node.odom_twist_noise_std:=[0.003,0.003,0.03]")
    common.add_out(parser)


def run(args) -> int:
    """Check everything, simulate, then write the outputs into a new --out."""
    names = common.name_list(args.controllers, "--controllers") \
        if args.controllers is not None else None      # (an empty one is refused)
    files = common.params_of(args)
    scenario = load_scenario(files, overrides=common.overrides_of(args),
                             overrides_source="--param")
    if scenario.wheel_mismatch() and not args.open_loop:
        raise common.UsageError(scenario.wheel_mismatch())
    out = outputs.check_out(args.out, args.force, inputs=[*(files or ()), args.open_loop])
    if args.open_loop:
        t_u, u = read_voltage_csv(args.open_loop)  # all input checked before writing
        t_end = args.duration if args.duration is not None else float(t_u[-1])
        _check_rows(t_end, scenario)
        _check_voltages(u, scenario, args.open_loop)
        t0 = time.perf_counter()
        run_ = simulate_open_loop(scenario, t_u, u, args.duration)
        wall = time.perf_counter() - t0
        with outputs.staged_folder(out, replace=args.force) as tmp:
            write_open_loop_outputs(tmp, run_, wall, f"voltages {args.open_loop}, plant of "
                                    f"{common.params_label(files)}",
                                    f"Open-loop run of {args.open_loop}")
        print(f"wrote {out}/timeseries.csv and report.md ({wall:.2f} s wall)")
        return 0
    names = names or [scenario.controller["controller"]]   # default: the file's controller
    t_end = args.duration if args.duration is not None else scenario.trajectory["duration"]
    _check_rows(t_end, scenario)
    path = ideal_path(scenario, t_end)
    runs, walls = {}, {}
    for name in names:
        t0 = time.perf_counter()
        runs[name] = simulate(scenario, name, args.duration)
        walls[name] = time.perf_counter() - t0
    with outputs.staged_folder(out, replace=args.force) as tmp:
        metrics, report = write_run_outputs(
            tmp, runs, walls, path, t_end,
            f"offline simulation of {common.params_label(files)}",
            "twomr offline simulation: " + ", ".join(names), guides_from(scenario.controller))
    for name in names:
        d = metrics[name].get("final_distance_to_ideal_end")
        print(f"{name}: final distance to ideal end "
              f"{'n/a' if d is None else f'{d * 100:.2f} cm'}, "
              f"{metrics[name]['real_time_factor']:.0f}x real time")
    print(f"report: {out / report.name}")
    return 0


def _check_rows(t_end: float, scenario) -> None:
    """Refuse a run longer than :data:`common.MAX_ROWS` control periods (kept in memory)."""
    period = scenario.plant["step_period"]
    if t_end / period > common.MAX_ROWS:
        raise common.UsageError(
            f"duration {t_end:g} s at step_period {period:g} s is {t_end / period:.3g} rows; "
            f"twomr sim keeps every row in memory: expected at most {common.MAX_ROWS:,} "
            f"({common.MAX_ROWS * period:g} s here)")


def _check_voltages(u, scenario, path) -> None:
    """Refuse voltages beyond the controller's voltage_limit (the driver's rating)."""
    n = len(scenario.plant["wheel_angles"])
    if u.shape[1] != n:
        raise common.UsageError(f"{path}: {u.shape[1]} voltage columns for a base of {n} "
                                f"wheels (plant_node.wheel_angles): give u1 .. u{n}")
    limit = scenario.controller["voltage_limit"]
    worst = float(abs(u).max()) if u.size else 0.0
    if worst > limit:
        raise common.UsageError(
            f"{path}: |u| reaches {worst:g} V, above controller_node.voltage_limit "
            f"({limit:g} V), the most this base's driver takes; scale the file or raise the "
            "limit with -p controller_node.voltage_limit:=...")
