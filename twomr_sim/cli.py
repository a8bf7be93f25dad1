"""``twomr``: the package's command line (offline simulation and, later, bags).

Exit status: 0 on success, 2 on bad input (the message says what to fix;
nothing is written), 1 on an unexpected failure.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from twomr_control.config import ConfigError, load_scenario
from twomr_control.params import CONTROLLERS

from . import metrics as run_metrics
from .report import write_report
from .simulator import ideal_path, simulate, simulate_open_loop
from .timeseries import InputFileError, read_voltage_csv, write_csv

PACKAGE = "twomr"


class UsageError(ValueError):
    """Bad command-line input; exit status 2."""


def share_dir() -> Path:
    """Return the share folder: the ament index on a ROS install, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # not installed with colcon: use the checkout
        return Path(__file__).resolve().parents[1]


def default_config() -> Path:
    return share_dir() / "config" / "paper_uturn.yaml"


def controller_list(text: str, option: str) -> list:
    """``"aismc,ismc"`` -> ``["aismc", "ismc"]``; UsageError naming a bad or repeated name."""
    names = [c.strip() for c in text.split(",") if c.strip()]
    bad = [c for c in names if c not in CONTROLLERS]
    if bad or not names:
        raise UsageError(f"{option} {text!r}: "
                         + (f"unknown controller {bad[0]!r}; " if bad else "")
                         + "accepted a comma-separated list of " + ", ".join(CONTROLLERS))
    if len(set(names)) != len(names):
        raise UsageError(f"{option} {text!r}: a controller is named twice")
    return names


def param_overrides(items, controller=None) -> dict | None:
    """``--param NODE.NAME:=VALUE`` items (and ``--controller``) as ``{node: {name: value}}``."""
    from .system import parse_param_override
    extra = {}
    for item in items or ():
        try:
            node, name, value = parse_param_override(item)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        extra.setdefault(node, {})[name] = value
    if controller:
        extra.setdefault("controller_node", {})["controller"] = controller
    return extra or None


def cmd_sim(args) -> int:
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration {args.duration}: accepted a time > 0 s")
    scenario = load_scenario(args.config, overrides=param_overrides(args.param),
                             overrides_source="--param")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    t_end = args.duration if args.duration is not None else scenario.trajectory["duration"]
    xs, ys, end = ideal_path(scenario, t_end)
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
    if args.compare:
        names = controller_list(args.compare, "--compare")
    else:   # the file's controller_node.controller unless --controller is given
        names = [args.controller or scenario.controller["controller"]]
    runs, metrics, sources = {}, {}, {}
    for name in names:
        t0 = time.perf_counter()
        runs[name] = simulate(scenario, name, args.duration)
        wall = time.perf_counter() - t0
        metrics[name] = run_metrics.compute(runs[name], end, t_end=t_end)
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


def _run_bringup(command: str, **options) -> tuple:
    """Build and run a :class:`Bringup`: ``(status, bringup)``; bad input is a UsageError.

    ``bringup`` is None when the run ended in an error: exit status 2 when
    another system is on the topics (nothing was mixed), 1 when the recorder
    never saw a publisher.  Otherwise the run's status (1 if a node died).
    """
    from .ros.bringup import Bringup, ForeignSystemError
    from .ros.recorder import RecordError
    try:
        b = Bringup(**options)
    except (RecordError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    try:
        return b.run(), b
    except ForeignSystemError as exc:    # another system on the topics: nothing mixed
        print(f"twomr {command}: error: {exc}", file=sys.stderr)
        return 2, None
    except RuntimeError as exc:          # the recorder never saw a publisher, etc.
        print(f"twomr {command}: error: {exc}", file=sys.stderr)
        return 1, None


def cmd_bringup(args) -> int:
    if args.duration is not None and not args.duration > 0:
        raise UsageError(f"--duration {args.duration}: accepted a time > 0 s")
    extra = param_overrides(args.param, args.controller)
    if not args.stall_timeout > 0:
        raise UsageError(f"--stall-timeout {args.stall_timeout}: accepted a time > 0 s")
    rc, b = _run_bringup("bringup", params=args.params, lockstep=args.lockstep,
                         duration=args.duration, record=args.record, storage=args.storage,
                         namespace=args.namespace, extra=extra,
                         stall_timeout=args.stall_timeout)
    if b is not None and b.recorder is not None:
        total = sum(b.recorder.counts.values())
        print(f"bag: {args.record} ({total} messages on {len(b.recorder.counts)} topics)")
    return rc


def cmd_report(args) -> int:
    from .bag_io import BagError
    from .bag_report import report_bags
    labels = args.labels.split(",") if args.labels else None
    if labels and len(labels) != len(args.bags):
        raise UsageError(f"--labels names {len(labels)} runs for {len(args.bags)} bags")
    scenario = load_scenario(args.config) if args.config else None     # checked first
    try:
        report, metrics = report_bags(args.bags, args.out, _topic_names(args), labels,
                                      scenario)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    for label, m in metrics.items():
        d = m.get("final_distance_to_ideal_end")
        print(f"{label}: final distance to ideal end "
              f"{'n/a' if d is None else f'{d * 100:.2f} cm'}")
    print(f"report: {report}")
    return 0


def cmd_demo(args) -> int:
    """Run the main job: the paper's U-turn through the three nodes, AISMC then ISMC."""
    from .ros.bringup import Bringup, ForeignSystemError
    from .ros.recorder import RecordError
    from .system import plan
    names = controller_list(args.controllers, "--controllers")   # all checked up front
    out = Path(args.out or time.strftime("out/demo-%Y%m%d-%H%M%S"))
    if out.exists():
        raise UsageError(f"--out {out}: exists; the demo never overwrites a run")
    duration = load_scenario(args.params).trajectory["duration"]
    for ctrl in names:
        plan(args.params, True, duration, {"controller_node": {"controller": ctrl}})
    bags = []
    for ctrl in names:
        bag = out / "bags" / ctrl
        print(f"demo: {ctrl} through plant_node, trajectory_node and controller_node "
              f"in lockstep, {duration:g} s simulated, recording {bag}", flush=True)
        try:
            b = Bringup(args.params, lockstep=True, duration=duration, record=bag,
                        storage=args.storage, extra={"controller_node": {"controller": ctrl}},
                        quiet=not args.verbose)
        except RecordError as exc:
            raise UsageError(str(exc)) from None
        try:
            failed = b.run() != 0
        except ForeignSystemError as exc:
            raise UsageError(str(exc)) from None
        except RuntimeError as exc:
            print(f"demo: {exc}", file=sys.stderr)
            failed = True
        if failed:
            print(f"demo: the {ctrl} run failed; run with --verbose to see the node logs",
                  file=sys.stderr)
            return 1
        print(f"demo: {ctrl}: {duration:g} s simulated in {b.wall_time:.1f} s wall "
              f"({duration / b.wall_time:.1f}x real time, start-up included), "
              f"{sum(b.recorder.counts.values())} messages recorded", flush=True)
        bags.append(str(bag))
    rc = main(["report", *bags, "--out", str(out / "report")])
    print(f"demo output: {out.resolve()} (report: {(out / 'report' / 'report.md').resolve()})")
    return rc


def cmd_rerun(args) -> int:
    from .bag_io import BagError
    from .rerun import compare, controller_values, rerun, steps_from_bag
    try:
        steps, info = steps_from_bag(args.bag, _topic_names(args))
        if not steps:
            raise UsageError(f"{args.bag}: no control steps to rerun (no odometry with "
                             "answers)")
        values, source = controller_values(args.bag, info, args.params, args.controller)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    u_new, u_rec = rerun(steps, values)
    res = compare(u_new, u_rec)
    print(f"rerun of {args.bag}: {info['steps']} steps, {values['controller']} with "
          f"{source} ({info['mode']})")
    for i in range(3):
        print(f"  u{i + 1}: max |diff| {res['max_abs_diff'][i]:.3e} V, "
              f"RMS diff {res['rms_diff'][i]:.3e} V")
    worst = max(res["max_abs_diff"])
    if args.out:
        Path(args.out).write_text(json.dumps({**res, **info, "tolerance": args.tolerance},
                                             indent=2) + "\n")
    if worst > args.tolerance:
        print(f"rerun: differs from the recorded voltages by up to {worst:.3e} V "
              f"(tolerance {args.tolerance:g} V)", file=sys.stderr)
        return 1
    print(f"rerun: equal to the recorded voltages within {args.tolerance:g} V")
    return 0


def cmd_replay(args) -> int:
    from .bag_io import BagError
    from .ros.replay import replay_bag
    if not args.rate > 0:
        raise UsageError(f"--rate {args.rate}: accepted a speed factor > 0")
    try:
        sent, topics, stopped = replay_bag(
            args.bag, args.topics, args.remap or (), args.namespace, rate=args.rate,
            loop=args.loop, start=args.start, end=args.end, clock=args.clock, wait=args.wait)
    except (BagError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    print(f"replay: {sent} messages from {args.bag} on " + ", ".join(topics)
          + (" (stopped)" if stopped else ""))
    return 0


def cmd_check_driver(args) -> int:
    from .ros.check_driver import NothingAnswers, Options, check_driver
    from .driver_check import format_table
    for name, v, lo in (("--volts", args.volts, 0.0), ("--pulse", args.pulse, 0.1),
                        ("--discovery-timeout", args.discovery_timeout, 0.0),
                        ("--dead-man-limit", args.dead_man_limit, 0.0)):
        if not v > lo:
            raise UsageError(f"{name} {v}: accepted a value > {lo:g}")
    c = load_scenario(args.params).controller
    if args.volts > c["voltage_limit"]:
        raise UsageError(f"--volts {args.volts}: above controller_node.voltage_limit "
                         f"({c['voltage_limit']:g} V) of {args.params}")
    ns = (args.namespace or "").rstrip("/")
    opts = Options(
        odom_topic=args.odom_topic or (f"{ns}/odom" if ns else "odom"),
        voltage_topic=args.voltage_topic or (f"{ns}/wheel_voltages" if ns else
                                             "wheel_voltages"),
        volts=args.volts, pulse=args.pulse, rest=max(0.3, args.pulse / 2), stream=2.0,
        discovery_timeout=args.discovery_timeout, dead_man_limit=args.dead_man_limit,
        period=c["control_period"], frames=(args.odom_frame, args.base_frame),
        layout={"r_o": c["nominal_r_o"], "wheel_angles": c["nominal_wheel_angles"],
                "wheel_distances": c["nominal_wheel_distances"],
                "wheel_signs": c["nominal_wheel_signs"]},
        best_effort=c["odom_qos"] == "best_effort")
    try:
        checks, stopped = check_driver(opts)
    except NothingAnswers as exc:
        print(f"twomr check-driver: {exc}", file=sys.stderr)
        return 2
    if stopped:
        print("check-driver: stopped; sent 0 V", file=sys.stderr)
        return 130
    print(f"check-driver: {opts.odom_topic} / {opts.voltage_topic}, test voltage "
          f"{opts.volts:g} V, layout of {args.params}")
    print(format_table(checks))
    failed = [ch.name for ch in checks if not ch.ok]
    print("result: " + ("PASS" if not failed else "FAIL (" + ", ".join(failed) + ")"))
    return 1 if failed else 0


def cmd_montecarlo(args) -> int:
    from .montecarlo import RangesError, draw_table, load_ranges, run_study, write_outputs
    names = controller_list(args.controllers, "--controllers")
    if args.runs < 1:
        raise UsageError(f"--runs {args.runs}: accepted an integer >= 1")
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers {args.workers}: accepted an integer >= 1")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"--out {out}: exists and is not a folder")
    scenario = load_scenario(args.config, overrides=param_overrides(args.param),
                             overrides_source="--param")
    ranges_path = args.ranges or str(share_dir() / "config" / "montecarlo.yaml")
    try:
        ranges = load_ranges(ranges_path)
    except RangesError as exc:
        raise UsageError(str(exc)) from None
    if args.dask:
        try:
            import dask.distributed  # noqa: F401
        except ImportError:
            raise UsageError("--dask needs dask.distributed: pip install -r "
                             "requirements/optional.txt") from None
    workers = args.workers or os.cpu_count() or 1
    table = draw_table(ranges, args.runs, args.seed)
    t0 = time.perf_counter()
    results = run_study(scenario, names, table, args.runs, workers, args.dask)
    wall = time.perf_counter() - t0
    summary = write_outputs(out, results, table, args.runs, {
        "config": str(args.config), "ranges": ranges_path, "seed": args.seed,
        "workers": workers, "dask": args.dask, "wall_time_s": wall,
        "controllers": names, "runs": args.runs})
    for c in names:
        d = summary["controllers"][c]["final_distance"]
        print(f"{c}: final distance p5/p50/p95 {100 * d[5]:.2f} / {100 * d[50]:.2f} / "
              f"{100 * d[95]:.2f} cm")
    if "claims_all" in summary:
        print(f"all claims hold in {100 * summary['claims_all']:.1f} % of the runs")
    print(f"{args.runs} runs x {len(names)} controllers in {wall:.1f} s wall; "
          f"wrote {out}/runs.csv, summary.md and plots")
    return 0


def cmd_excite(args) -> int:
    if not args.duration > 4.0:
        raise UsageError(f"--duration {args.duration}: accepted a time > 4 s (the excitation "
                         "fades in and out over 2 s each)")
    extra = param_overrides(args.param) or {}
    traj = extra.setdefault("trajectory_node", {})
    traj.setdefault("profile", "excitation")
    traj["duration"] = float(args.duration)
    if args.simulate:    # identification assumes no disturbance; a -p can still set one
        extra.setdefault("plant_node", {}).setdefault("disturbance_amplitude", 0.0)
    rc, _ = _run_bringup("excite", params=args.params, lockstep=args.simulate,
                         duration=args.duration, record=args.record, storage=args.storage,
                         namespace=args.namespace or "", extra=extra,
                         nodes=None if args.simulate else ("trajectory_node",
                                                           "controller_node"))
    if rc == 0:
        print(f"bag: {args.record}; next: twomr identify {args.record} --mass M "
              "--out identified.yaml")
    return rc


def cmd_identify(args) -> int:
    from twomr_control.model import body_jacobian

    from .bag_io import BagError, stored_scenario
    from .identify import (NotIdentifiable, identify, params_yaml, residual_plot,
                           samples_from_bag, summary_table)
    for name, v in (("--mass", args.mass), ("--inertia", args.inertia),
                    ("--window", args.window), ("--min-wheel-speed", args.min_wheel_speed)):
        if v is not None and not v > 0:
            raise UsageError(f"{name} {v}: accepted a value > 0")
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise UsageError(f"--out {out}: expected a .yaml file name")
    try:
        scenario = load_scenario(args.params) if args.params else stored_scenario(args.bag)
        if scenario is None:
            scenario = load_scenario(default_config())
        p = scenario.plant
        J = body_jacobian(p["r_o"], p["wheel_angles"], p["wheel_distances"], p["wheel_signs"])
        t, z, u = samples_from_bag(args.bag, _topic_names(args))
        res = identify(t, z, u, J, args.mass, p["gravity"], inertia=args.inertia,
                       window=args.window, v_min=args.min_wheel_speed)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    except NotIdentifiable as exc:
        print(f"twomr identify: not identifiable: {exc}", file=sys.stderr)
        return 2
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(params_yaml(res, str(args.bag)))
    plot = out.with_name(out.stem + "_residuals.png")
    residual_plot(res, plot)
    print(summary_table(res))
    print(f"wrote {out} and {plot}")
    return 0


def _add_topic_options(parser) -> None:
    """Topic names to read from a bag (robots often record under other names)."""
    parser.add_argument("--namespace", help="the robot's namespace in the bag, e.g. /robot1 "
                        "(default: the one bring-up stored in the bag, else the namespace of "
                        "the bag's one <ns>/odom topic)")
    parser.add_argument("--odom-topic", help="(default: <namespace>/odom)")
    parser.add_argument("--cmd-vel-topic", help="(default: <namespace>/cmd_vel)")
    parser.add_argument("--voltage-topic", help="(default: <namespace>/wheel_voltages)")
    parser.add_argument("--state-ns", help="namespace of the controller's state topics "
                        "(default: <namespace>/controller_node)")


def _topic_names(args) -> dict:
    return {"odom": args.odom_topic, "cmd_vel": args.cmd_vel_topic,
            "wheel_voltages": args.voltage_topic, "state": args.state_ns,
            "namespace": args.namespace}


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
    g.add_argument("--controller", choices=CONTROLLERS,
                   help="controller to run (default: the file's controller_node.controller)")
    g.add_argument("--compare", metavar="LIST",
                   help="comma-separated controllers to run and overlay, e.g. aismc,ismc,pid")
    g.add_argument("--open-loop", metavar="VOLTAGES.csv",
                   help="drive the plant alone with a t,u1,u2,u3 file (zero-order hold)")
    s.add_argument("--duration", type=float, help="simulated time [s] "
                   "(default: trajectory_node.duration, or the voltage file's last t)")
    s.add_argument("--param", "-p", action="append", metavar="NODE.NAME:=VALUE",
                   help="override one parameter on top of the params file, e.g. "
                   "plant_node.odom_twist_noise_std:=[0.003,0.003,0.03] (repeatable; "
                   "checked like the file)")
    s.add_argument("--out", required=True, help="output folder (created if needed)")
    s.set_defaults(func=cmd_sim)
    b = sub.add_parser(
        "bringup", help="start plant, trajectory and controller nodes as ros2 run would",
        description="Start plant_node, trajectory_node and controller_node as separate "
        "processes with --ros-args --params-file PARAMS, forward Ctrl-C / SIGTERM, stop "
        "them all cleanly; exit status 1 if a node died.  DDS discovery defaults to "
        "LOCALHOST unless ROS_AUTOMATIC_DISCOVERY_RANGE is set.")
    b.add_argument("--params", default=str(default_config()),
                   help="ROS 2 parameters file (default: %(default)s)")
    b.add_argument("--lockstep", action="store_true",
                   help="simulation in lockstep: the plant publishes /clock and steps only "
                   "when the controller has answered (controller on sim time, trajectory "
                   "on /clock)")
    b.add_argument("--duration", type=float,
                   help="stop after this much trajectory time [s]: simulated time with "
                   "--lockstep; in real time, counted from the first cmd_vel (node "
                   "start-up is not counted)")
    b.add_argument("--record", metavar="DIR",
                   help="record every topic of the system to a new rosbag2 bag DIR")
    b.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                   help="bag storage (default: %(default)s)")
    b.add_argument("--controller", choices=CONTROLLERS,
                   help="override controller_node.controller from the params file")
    b.add_argument("--param", "-p", action="append", metavar="NODE.NAME:=VALUE",
                   help="override one parameter on top of the params file, e.g. "
                   "controller_node.rho:=[4.0,4.0,6.0] (repeatable; checked like the file "
                   "before any node starts)")
    b.add_argument("--namespace", default="", help="ROS namespace for all nodes, e.g. /robot1")
    b.add_argument("--stall-timeout", type=float, default=5.0, metavar="SECONDS",
                   help="lockstep: stop every node and exit 1, saying which message is "
                   "missing from which node, when simulated time has not advanced for "
                   "this long (wall time; default: %(default)g)")
    b.set_defaults(func=cmd_bringup)
    r = sub.add_parser(
        "report", help="metrics and paper-style figures from one or more bags",
        description="Read bags (mcap or sqlite3; written by twomr bringup --record or by "
        "ros2 bag record with the same topics), overlay them and write report.md, "
        "metrics.json, figures and one timeseries.csv per bag into --out.")
    r.add_argument("bags", nargs="+", metavar="BAG")
    r.add_argument("--out", required=True, help="output folder (created if needed)")
    r.add_argument("--labels", help="comma-separated names for the runs "
                   "(default: the controller recorded in each bag, else its folder name)")
    r.add_argument("--config", help="params file for the ideal path "
                   "(default: the one stored in the bag)")
    _add_topic_options(r)
    r.set_defaults(func=cmd_report)
    rp = sub.add_parser(
        "replay", help="publish a bag's messages with their original timing",
        description="Publish the messages of a bag (mcap or sqlite3) on their topics with "
        "their recorded timing and types.  Ctrl-C stops it cleanly.")
    rp.add_argument("bag", metavar="BAG")
    rp.add_argument("--rate", type=float, default=1.0, help="speed factor (default: 1)")
    rp.add_argument("--loop", action="store_true", help="start again at the end")
    rp.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics")
    rp.add_argument("--namespace", help="only this robot's topics (and global ones such as "
                    "/clock), for a bag that holds several robots")
    rp.add_argument("--remap", action="append", metavar="OLD:=NEW",
                    help="publish topic OLD as NEW (repeatable)")
    rp.add_argument("--start", type=float, help="start this many seconds into the bag")
    rp.add_argument("--end", type=float, help="stop this many seconds into the bag")
    rp.add_argument("--clock", action="store_true",
                    help="publish /clock from the bag's time (for use_sim_time nodes)")
    rp.add_argument("--wait", type=float, default=2.0,
                    help="seconds to wait for subscribers before starting (default: 2)")
    rp.set_defaults(func=cmd_replay)
    rr = sub.add_parser(
        "rerun", help="recompute a bag's voltages with the controller core and compare",
        description="Feed the bag's odometry and references into the controller core "
        "offline (no DDS), with the params stored in the bag or --params, and compare the "
        "voltages with the recorded ones.  Exit status 1 beyond --tolerance.")
    rr.add_argument("bag", metavar="BAG")
    rr.add_argument("--params", help="params file (default: the one stored in the bag); "
                    "use it to try other gains on recorded data")
    rr.add_argument("--controller", choices=CONTROLLERS, help="override the controller kind")
    rr.add_argument("--tolerance", type=float, default=1e-9,
                    help="largest accepted |difference| per wheel [V] (default: %(default)g)")
    rr.add_argument("--out", help="also write the comparison as JSON to this file")
    _add_topic_options(rr)
    rr.set_defaults(func=cmd_rerun)
    d = sub.add_parser(
        "demo", help="the main job: paper U-turn over ROS (AISMC, ISMC), bags and report",
        description="Run the paper's U-turn through the three ROS nodes in lockstep, once "
        "per controller, record each run to a bag, and write the paper-style report "
        "computed from the bags.  Prints the output folder at the end.")
    d.add_argument("--params", default=str(default_config()),
                   help="ROS 2 parameters file (default: %(default)s)")
    d.add_argument("--controllers", default="aismc,ismc",
                   help="controllers to run, in order (default: %(default)s)")
    d.add_argument("--out", help="new output folder (default: out/demo-<date>-<time>)")
    d.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    d.add_argument("--verbose", action="store_true", help="show the nodes' logs")
    d.set_defaults(func=cmd_demo)
    k = sub.add_parser(
        "check-driver", help="test a running base driver against the driver contract",
        description="Connect to whatever runs on odom / wheel_voltages (a real driver, or "
        "plant_node in real time) and check twomr_msgs_docs/driver_contract.md: odometry "
        "rate, stamps, jitter, frames, finite values; small voltages on each wheel alone "
        "and in combinations must move the base as the configured layout predicts (a "
        "swapped, inverted or differently placed wheel is named, with the fix); the base "
        "must stop when commands stop.  Stop any controller first.  Ctrl-C sends 0 V.  "
        "Exit 0 pass, 1 a check failed, 2 nothing answers.  Takes about 12 s.")
    k.add_argument("--params", default=str(default_config()),
                   help="params file whose controller_node block gives the layout "
                   "(nominal_wheel_*), control_period and odom_qos (default: %(default)s)")
    k.add_argument("--namespace", help="the robot's namespace, e.g. /robot1")
    k.add_argument("--odom-topic", help="(default: <namespace>/odom)")
    k.add_argument("--voltage-topic", help="(default: <namespace>/wheel_voltages)")
    k.add_argument("--volts", type=float, default=4.0,
                   help="test voltage on each pushed wheel [V] (default: %(default)s)")
    k.add_argument("--pulse", type=float, default=0.8,
                   help="length of each push [s] (default: %(default)s)")
    k.add_argument("--discovery-timeout", type=float, default=5.0,
                   help="wait this long for the driver [s] (default: %(default)s)")
    k.add_argument("--dead-man-limit", type=float, default=0.3,
                   help="the base must stop this soon after the last command [s] "
                   "(default: %(default)s: the contract's 0.1 s input_timeout plus braking)")
    k.add_argument("--odom-frame", default="odom", help="expected header.frame_id")
    k.add_argument("--base-frame", default="base_link", help="expected child_frame_id")
    k.set_defaults(func=cmd_check_driver)
    mc = sub.add_parser(
        "montecarlo", help="robustness study: many perturbed plants, simulated in batches",
        description="Draw N plants from the ranges file (the controller keeps its nominal "
        "model), simulate them with each controller in vectorized batches (numpy over the "
        "runs; the same arithmetic as twomr sim), split over --workers processes or a Dask "
        "cluster, and write runs.csv (one row per run and controller, reproducible with "
        "twomr sim -p), summary.md (claim success rates, percentiles) and plots to --out.")
    mc.add_argument("--config", default=str(default_config()),
                    help="params file of the scenario (default: %(default)s)")
    mc.add_argument("--runs", type=int, default=100, help="plants to draw (default: %(default)s)")
    mc.add_argument("--controllers", default="aismc,ismc,pid",
                    help="comma-separated (default: %(default)s)")
    mc.add_argument("--seed", type=int, default=0, help="seed of the draw (default: %(default)s)")
    mc.add_argument("--ranges", help="perturbation ranges (default: the package's "
                    "config/montecarlo.yaml)")
    mc.add_argument("--workers", type=int,
                    help="worker processes (default: all cores)")
    mc.add_argument("--dask", metavar="ADDRESS",
                    help="send the chunks to this Dask scheduler, e.g. tcp://host:8786")
    mc.add_argument("--param", "-p", action="append", metavar="NODE.NAME:=VALUE",
                    help="override a parameter of --config (repeatable)")
    mc.add_argument("--out", required=True, help="output folder (created if needed)")
    mc.set_defaults(func=cmd_montecarlo)
    e = sub.add_parser(
        "excite", help="record an excitation run for twomr identify",
        description="Run the trajectory profile 'excitation' (a multisine on vx, vy and w, "
        "bounded by trajectory_node.excitation_amplitude) through controller_node against "
        "whatever driver is up (real time; the driver replaces plant_node), recording "
        "every topic.  --simulate runs it against the simulated plant in lockstep instead "
        "(disturbance off unless a -p sets it).  Then: twomr identify BAG --mass M.")
    e.add_argument("--params", default=str(default_config()),
                   help="ROS 2 parameters file (default: %(default)s)")
    e.add_argument("--record", required=True, metavar="DIR", help="new bag folder")
    e.add_argument("--duration", type=float, default=90.0,
                   help="length of the excitation [s] (default: %(default)s)")
    e.add_argument("--simulate", action="store_true",
                   help="start the simulated plant too, in lockstep")
    e.add_argument("--namespace", help="the robot's namespace, e.g. /robot1")
    e.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    e.add_argument("--param", "-p", action="append", metavar="NODE.NAME:=VALUE",
                   help="override a parameter, e.g. "
                   "trajectory_node.excitation_amplitude:=[0.2,0.2,1.0]")
    e.set_defaults(func=cmd_excite)
    i = sub.add_parser(
        "identify", help="estimate the plant's constants from a bag of an excitation",
        description="Estimate alpha, beta, mu_max, k_friction and the inertia from a bag "
        "with odom and wheel_voltages (best: a recorded excitation, twomr excite), by "
        "least squares on the body-frame dynamics integrated over windows.  The mass must "
        "be given: scaling alpha, beta, friction, mass and inertia together leaves the "
        "motion unchanged.  Writes a params file with a plant_node block (the estimates) "
        "and a controller_node block (the matching nominal_* values), and a residual plot "
        "next to it.  Exit 2 when the data cannot fix alpha, mu_max or the inertia "
        "(e.g. constant speed only): it names them instead of giving wrong numbers.")
    i.add_argument("bag", help="rosbag2 folder")
    i.add_argument("--mass", type=float, required=True, help="the robot's mass [kg] (weigh it)")
    i.add_argument("--inertia", type=float,
                   help="yaw inertia [kg m^2] if known (default: estimated)")
    i.add_argument("--out", required=True, help="params file to write, e.g. out/identified.yaml")
    i.add_argument("--params", help="params file with the base's layout (wheel_*, r_o) and "
                   "gravity (default: the one stored in the bag, else the paper's)")
    i.add_argument("--window", type=float, default=0.5,
                   help="integration window [s] (default: %(default)s)")
    i.add_argument("--min-wheel-speed", type=float, default=0.04,
                   help="use a wheel's rows only where it moves faster than this [m/s] "
                   "(default: %(default)s)")
    _add_topic_options(i)
    i.set_defaults(func=cmd_identify)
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
