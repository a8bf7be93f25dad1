"""``twomr``: the package's command line (offline simulation and, later, bags).

Exit status: 0 on success, 2 on bad input (the message says what to fix;
nothing is written), 1 on an unexpected failure.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from twomr_control import trajectory
from twomr_control.config import ConfigError, load_scenario
from twomr_control.params import CONTROLLERS

from . import metrics as run_metrics
from .report import write_report
from .simulator import simulate, simulate_open_loop
from .timeseries import InputFileError, read_voltage_csv, write_csv

PACKAGE = "twomr"


class UsageError(ValueError):
    """Bad command-line input; exit status 2."""


def share_dir() -> Path:
    """The package's share folder: the ament index on a ROS install, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # not installed with colcon: use the checkout
        return Path(__file__).resolve().parents[1]


def default_config() -> Path:
    return share_dir() / "config" / "paper_uturn.yaml"


def ideal_path(scenario):
    """The reference integrated exactly from the initial pose: ``(xs, ys, end_pose)``."""
    prof = trajectory.from_params(scenario.trajectory)
    _, xs, ys, ths = trajectory.integrate_path(
        prof, scenario.trajectory["duration"], scenario.plant["integration_step"],
        scenario.plant["initial_pose"])
    return xs, ys, (xs[-1], ys[-1], ths[-1])


def _controllers(text: str) -> list:
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONTROLLERS]
    if bad or not names:
        raise UsageError(f"--compare {text!r}: accepted a comma-separated list of "
                         + ", ".join(CONTROLLERS))
    if len(set(names)) != len(names):
        raise UsageError(f"--compare {text!r}: a controller is named twice")
    return names


def cmd_sim(args) -> int:
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration {args.duration}: accepted a time > 0 s")
    scenario = load_scenario(args.config)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    xs, ys, end = ideal_path(scenario)
    t_end = args.duration if args.duration is not None else scenario.trajectory["duration"]
    if args.open_loop:
        t_u, u = read_voltage_csv(args.open_loop)  # all input checked before writing
        t0 = time.perf_counter()
        run = simulate_open_loop(scenario, t_u, u, args.duration)
        wall = time.perf_counter() - t0
        out.mkdir(parents=True, exist_ok=True)
        write_csv(run, out / "timeseries.csv")
        m = run_metrics.compute(run, None, t_end=float(run["t"][-1]))
        m["wall_time_s"] = wall
        write_report({"open-loop": run}, {"open-loop": m}, out,
                     f"Open-loop run of {args.open_loop}", None,
                     {"open-loop": f"voltages {args.open_loop}, plant of {args.config}"})
        print(f"wrote {out}/timeseries.csv and report.md ({wall:.2f} s wall)")
        return 0
    names = _controllers(args.compare) if args.compare else [args.controller]
    runs, metrics, sources = {}, {}, {}
    for name in names:
        t0 = time.perf_counter()
        runs[name] = simulate(scenario, name, args.duration)
        wall = time.perf_counter() - t0
        metrics[name] = run_metrics.compute(runs[name], end if args.duration is None else None,
                                            t_end=t_end)
        metrics[name]["wall_time_s"] = wall
        metrics[name]["real_time_factor"] = t_end / wall
        sources[name] = f"offline simulation of {args.config}, {wall:.2f} s wall " \
                        f"({t_end / wall:.0f}x real time)"
    out.mkdir(parents=True, exist_ok=True)
    if len(names) == 1:
        write_csv(runs[names[0]], out / "timeseries.csv")
    else:
        for name in names:
            (out / name).mkdir(exist_ok=True)
            write_csv(runs[name], out / name / "timeseries.csv")
            (out / name / "metrics.json").write_text(json.dumps(metrics[name], indent=2) + "\n")
    report = write_report(runs, metrics, out, "twomr offline simulation: "
                          + ", ".join(names), (xs, ys), sources)
    if len(names) == 1:  # single run: metrics.json holds that run's metrics
        (out / "metrics.json").write_text(json.dumps(metrics[names[0]], indent=2) + "\n")
    for name in names:
        d = metrics[name].get("final_distance_to_ideal_end")
        print(f"{name}: final distance to ideal end "
              f"{'n/a' if d is None else f'{d * 100:.2f} cm'}, "
              f"{metrics[name]['real_time_factor']:.0f}x real time")
    print(f"report: {report}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="twomr", description="Kiwi-drive (TWOMR) adaptive sliding mode control: "
        "offline simulation and reports.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    s = sub.add_parser(
        "sim", help="run the scenario in-process (no DDS) and write CSV, metrics, figures",
        description="Run a params file's scenario in one process (no DDS): plant, "
        "reference and controller stepped once per plant step_period.  Writes "
        "timeseries.csv, metrics.json, report.md and the paper's figures to --out.")
    s.add_argument("--config", default=str(default_config()),
                   help="ROS 2 parameters file (default: %(default)s)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--controller", choices=CONTROLLERS, default="aismc",
                   help="controller to run (default: %(default)s)")
    g.add_argument("--compare", metavar="LIST",
                   help="comma-separated controllers to run and overlay, e.g. aismc,ismc,pid")
    g.add_argument("--open-loop", metavar="VOLTAGES.csv",
                   help="drive the plant alone with a t,u1,u2,u3 file (zero-order hold)")
    s.add_argument("--duration", type=float, help="simulated time [s] "
                   "(default: trajectory_node.duration, or the voltage file's last t)")
    s.add_argument("--out", required=True, help="output folder (created if needed)")
    s.set_defaults(func=cmd_sim)
    return p


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, InputFileError, UsageError) as exc:
        print(f"twomr {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
