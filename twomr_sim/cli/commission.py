"""``twomr commission --simulate``: the whole commissioning loop on a simulated robot."""

from __future__ import annotations

import json
import os

import numpy as np

from twomr_control.parameters.config import load_scenario

from ..commissioning.identification_report import (against_robot, against_robot_table,
                                                   report_json, report_markdown,
                                                   residual_plot, summary_table,
                                                   validation_plot)
from ..analysis.noise_floor import noise_floor
from ..commissioning import loop, tuner, tuning
from ..commissioning.identified_params import params_yaml
from . import common, outputs, tune

NAME = "commission"
#: The laws ``--driver`` runs with each setting unless ``--controllers`` names others.
DRIVER_LAWS = ("aismc", "pid")
#: [s] ``--driver`` waits before each run after the first (``--between``).
BETWEEN = 10.0
HELP = "excite, identify, tune, verify and run a simulated robot; validate on a real base"
DESCRIPTION = (
    "With --simulate: the commissioning loop of a real base, on the robot that --params "
    "describes (plant_node is the robot, controller_node the stock settings): the "
    "excitation of twomr excite (disturbance off), twomr identify on its first 75 % and a "
    "validation on the rest, twomr tune with its Monte-Carlo verification, then the U-turn "
    "with the stock and with the tuned settings, both on the robot itself over --seeds "
    "noise seeds (median and p95). Writes to --out: identified.yaml (and its "
    ".md, .json, figures), tuned.yaml, summary.md and summary.json. On a real base run the "
    "same steps one by one with the driver in place of the plant (identification.md, "
    "\"Commissioning a base\"), then validate with --driver: the U-turn through the "
    "running driver with the stock settings (--params) and with --tuned, once per law of "
    "--controllers, each run recorded (bags/), reported together (report/) and summed up "
    "in summary.md and summary.json (the end error against ground_truth/odom where the "
    "driver publishes one, else against the base's odometry; --between seconds to put the "
    "base back between runs). Exit 1 when the tuned settings miss --spec (--simulate) or a "
    "run fails (--driver).")


def add_arguments(parser) -> None:
    """Declare ``twomr commission``'s options."""
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--simulate", action="store_true",
                      help="run the loop on the simulated robot of --params (on a real base "
                      "the steps run one by one, then --driver validates)")
    mode.add_argument("--driver", action="store_true",
                      help="validate on the running driver of a real base: the U-turn with "
                      "the stock and with the --tuned settings (stop any controller first)")
    parser.add_argument("--tuned", metavar="FILE",
                        help="--driver: the tuned settings (tuned.yaml of twomr tune or "
                        "commission --simulate), read after --params")
    parser.add_argument("--controllers", metavar="LIST",
                        help="--driver: comma-separated laws to run with each setting, in "
                        f"order (default: {','.join(DRIVER_LAWS)})")
    parser.add_argument("--run-duration", type=common.number(float, 1.0, 3600.0, unit="s"),
                        default=None, help="--driver: length of each U-turn [s] (default: "
                        "trajectory_node.duration, 50 s for the paper's U-turn)")
    parser.add_argument("--between", type=common.number(float, 0.0, 3600.0, unit="s"),
                        default=None, help="--driver: pause before each run after the "
                        f"first, to put the base back [s] (default: {BETWEEN:g})")
    common.add_namespace(parser, "--driver: the robot's namespace, e.g. /robot1")
    common.add_params(parser, what="params file of the robot (plant_node) and its stock "
                      "controller")
    common.add_overrides(parser, example="plant_node.odom_twist_noise_std:=[0.005,0.005,0.035]")
    parser.add_argument("--duration", type=common.number(float, 10.0, 3600.0, unit="s"),
                        default=loop.DURATION,
                        help="--simulate: length of the excitation [s] (default: "
                        "%(default)s)")
    parser.add_argument("--seeds", type=common.number(int, 1, 1000, unit="runs"), default=5,
                        help="--simulate: noise seeds of the final U-turns, each setting and "
                        "law on the same ones (plant_node.noise_seed, +1, ...; default: "
                        "%(default)s)")
    tune.add_verification_options(parser)
    common.add_compression(parser, where="--driver, its recorded runs: ")
    common.add_out(parser)


def run(args) -> int:
    """Check the inputs, run the loop, then write everything into a new --out."""
    if args.driver:
        return _driver(args)
    if not args.simulate:
        raise common.UsageError("say --simulate (the whole loop on a simulated robot) or "
                                "--driver --tuned FILE (the validation on a real base, after "
                                "twomr excite, identify and tune: identification.md, "
                                "\"Commissioning a base\")")
    for option, value in (("--tuned", args.tuned), ("--controllers", args.controllers),
                          ("--run-duration", args.run_duration), ("--between", args.between),
                          ("--namespace", args.namespace)):
        if value is not None:
            raise common.UsageError(f"{option} is for --driver; --simulate "
                                    + ("tunes the settings itself" if option == "--tuned"
                                       else "runs AISMC, ISMC and PI on the simulated robot"))
    spec = tune.parse_spec(args.spec)
    files = common.params_with_overrides(args)
    base = load_scenario(files)
    common.three_wheels_only(base, "commission")
    out = outputs.check_out(args.out, args.force, inputs=files or ())
    mass = base.plant["mass"]
    print(f"1/4 excitation: {args.duration:g} s, fastest wheel {loop.WHEEL_SPEED:g} m/s")
    sc, ex = loop.excite(files, args.duration)
    print("2/4 identify (first 75 %) and validate (last 25 %)")
    res, val = loop.identify_run(sc, ex, mass)
    print(summary_table(res))
    truth = against_robot(res, base.plant)
    print(f"against the simulated robot's own constants (physics: {base.plant['physics']}):")
    print(against_robot_table(truth))
    ident = loop.as_identified(res, val, "the simulated excitation")
    print("3/4 tune and verify")
    force = base.plant["disturbance_amplitude"]
    workers = args.workers or os.cpu_count() or 1
    ref = np.column_stack([ex["vx_d"], ex["vy_d"], ex["w_d"]])
    pose_rest = tune.rest_pose(ex, ref, "the excitation's rest phase")
    result = tuner.tune(ident, files, force, args.verify_runs, args.seed, spec, workers,
                        pose_rest=pose_rest, integral=args.integral)
    blocks = tuner.tuned_blocks(files, ident, result.choices)
    header = [f"twomr commission --simulate --params {common.params_label(files)}: the "
              "controller derived from the identification (control_design.md section 8).",
              *result.notes]
    if result.misses:
        header.append("MISSES THE SPEC: " + "; ".join(result.misses))
    with outputs.staged_folder(out, replace=args.force) as tmp:
        names = {"params": "identified.yaml", "report": "identified.md",
                 "json": "identified.json", "residuals": "identified_residuals.png",
                 "validation": "identified_validation.png"}
        (tmp / names["params"]).write_text(params_yaml(res, "the simulated excitation"))
        (tmp / names["report"]).write_text(report_markdown(res, val, "the simulated "
                                                           "excitation", names))
        (tmp / names["json"]).write_text(report_json(res, val, "the simulated excitation"))
        residual_plot(res, tmp / names["residuals"])
        validation_plot(val, tmp / names["validation"])
        tuned = tmp / "tuned.yaml"
        tuned.write_text(tuning.tuned_yaml(blocks, result.choices, header))
        print("4/4 the U-turn with the stock and the tuned settings")
        seeds = [base.plant["noise_seed"] + i for i in range(args.seeds)]
        runs = {"stock": loop.final_runs(loop.robot_with(files), seeds, workers),
                "tuned": loop.final_runs(loop.robot_with(files, [str(tuned)]), seeds,
                                         workers)}
        summary = _summary(runs)
        summary["verdict"] = verdict(result)
        summary["seeds_differ"] = noisy(base.plant)
        summary["identified_vs_robot"] = {
            "physics": base.plant["physics"],
            "constants": {n: {"identified": e, "robot": t, "ratio": r, "meaning": m}
                          for n, e, t, r, m in truth}}
        if any(base.plant["odom_twist_noise_std"]):
            floor = noise_floor(base, base.plant["odom_twist_noise_std"])
            summary["noise_floor"] = {"p50": floor.p50, "p95": floor.p95,
                                      "seeds": floor.seeds, "noise": list(floor.noise),
                                      "line": floor.describe(summary["tuned"]["aismc"][
                                          "final_distance"], "the tuned AISMC's p50")}
        else:                                # no twist noise: no floor to state
            summary["noise_floor"] = {"p50": 0.0, "p95": 0.0, "seeds": 0, "noise": [0.0] * 3,
                                      "line": ""}
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "summary.md").write_text(_summary_md(summary, files, result))
    print("\n".join(_table(summary)))
    if summary["noise_floor"]["line"]:
        print(summary["noise_floor"]["line"])
    print(f"wrote {out}")
    if summary["verdict"] != "met":
        print(f"twomr commission: {summary['verdict']}")
        return 1
    return 0


def verdict(result) -> str:
    """Return ``met``, or ``NOT MET: ...`` naming what the tuned settings miss.

    Every bound of the spec, and every constraint of tune's own (chattering
    against PI, room for a_hat on each axis).
    """
    missed = [f"the spec's {m}" for m in result.misses]
    missed += [n[len("NOT MET: "):] for n in result.notes if n.startswith("NOT MET: ")]
    return "met" if not missed else "NOT MET: " + "; ".join(missed)


def noisy(plant) -> bool:
    """Tell whether the noise seeds give different runs (twist or pose noise on the odometry)."""
    return any(plant["odom_twist_noise_std"]) or any(plant["odom_pose_noise_std"])


def _claims_cell(claims: dict) -> str:
    """Return the claims cell of one setting: held, failed and not judged, of one total."""
    held = [k for k, v in claims.items() if v and all(x is True for x in v)]
    failed = [k for k, v in claims.items() if any(x is False for x in v)]
    unjudged = [k for k, v in claims.items() if all(x is None for x in v)]
    cell = f"{len(held)} of {len(claims)} held on every seed"
    if failed:
        cell += f"; failed on some seed: {', '.join(failed)}"
    if unjudged:
        cell += f"; not judged: {', '.join(unjudged)} (they do not apply to these settings)"
    return cell


def _summary(runs: dict) -> dict:
    """Per setting and law: the final distance and chattering over the seeds (p50, p95)."""
    out = {}
    for which, r in runs.items():
        out[which] = {}
        for law in ("aismc", "ismc", "pid"):
            d = np.array([m["final_distance_to_ideal_end"] for m in r[law]], float)
            c = np.array([max(m["chattering_index"]) for m in r[law]], float)
            drift = np.array([m.get("final_odometry_drift", np.nan) for m in r[law]], float)
            out[which][law] = {"final_distance": float(np.median(d)),
                               "odometry_drift": float(np.median(drift)),
                               "final_distance_p95": float(np.percentile(d, 95)),
                               "final_distance_runs": d.tolist(),
                               "chattering_max": float(np.median(c))}
        names = [c.name for c in r["claims"][0]]
        out[which]["claims"] = {n: [next(c.holds for c in seed if c.name == n)
                                    for seed in r["claims"]] for n in names}
    return out


def _table(summary: dict) -> list:
    """Return the summary's table: the verdict first, then one row per setting.

    With noise, each end figure is ``p50 / p95`` over the seeds; without it the seeds
    give one run, and the table says so instead of a p95 equal to its p50.
    """
    spread = summary.get("seeds_differ", True)
    end_head = "p50 / p95 [cm]" if spread else "[cm]"
    lines = [f"**Verdict: {summary.get('verdict', 'met')}**", "",
             *([] if spread else ["One run per setting: the robot has no odometry noise, so "
                                  "every seed gives the same run.", ""]),
             f"| settings | AISMC end {end_head} | ISMC end {end_head} | PI end {end_head} | "
             "chattering AISMC / PI p50 [V/s] | the paper's claims |",
             "|---|---|---|---|---|---|"]

    def end(s):
        if not spread:
            return f"{100 * s['final_distance']:.2f}"
        return f"{100 * s['final_distance']:.2f} / {100 * s['final_distance_p95']:.2f}"
    for which, s in ((k, summary[k]) for k in ("stock", "tuned")):
        lines.append(f"| {which} | {end(s['aismc'])} | {end(s['ismc'])} | {end(s['pid'])} | "
                     f"{s['aismc']['chattering_max']:.1f} / {s['pid']['chattering_max']:.1f} "
                     f"| {_claims_cell(s['claims'])} |")
    return lines


def _summary_md(summary: dict, files, result) -> str:
    n = len(summary['stock']['aismc']['final_distance_runs'])
    over = (f"over {n} noise seeds (final distance to the ideal end, median and 95th "
            "percentile; chattering the largest wheel's, median)") if summary.get(
        "seeds_differ", True) else ("once: the robot has no odometry noise, so every seed "
                                    "gives the same run")
    floor = summary["noise_floor"]["line"]
    lines = [f"# twomr commission --simulate: {common.params_label(files)}", "",
             "The robot of the params file, excited, identified, tuned and run on the U-turn: "
             "both rows on the robot itself (its plant_node block, not the identified "
             f"model), {over}.", "",
             *_table(summary), "",
             *([floor[0].upper() + floor[1:] + " (twomr_msgs_docs/identification.md).", ""]
               if floor else []), "## Identified against the robot's own constants", "",
             f"Known here (physics: {summary['identified_vs_robot']['physics']}); on a real "
             "base only the identification exists.", "",
             against_robot_table([(n, c["identified"], c["robot"], c["ratio"], c["meaning"])
                                  for n, c in summary["identified_vs_robot"]["constants"]
                                  .items()]),
             "## The tuning's verification", "",
             *[f"    {n}" for n in result.notes], "",
             "Files: identified.yaml (and .md, .json, figures), tuned.yaml (every choice with "
             "its reason), summary.json."]
    return "\n".join(lines) + "\n"


def _driver(args) -> int:
    """Check everything, then the U-turns through the driver, then the report and summary."""
    import time

    from ..bags.bag_report import report_bags
    from ..bags.bag_source import BagDamaged, BagError
    from ..commissioning import driver_runs
    from twomr_control.contracts.environment import ros_env_problem
    from .system_run import run_system
    if not args.tuned:
        raise common.UsageError("--driver needs --tuned FILE: the settings to validate "
                                "(tuned.yaml of twomr tune or commission --simulate)")
    common.existing_path(args.tuned)
    files = common.params_with_overrides(args) or []
    laws = common.name_list(args.controllers or ",".join(DRIVER_LAWS), "--controllers")
    between = BETWEEN if args.between is None else args.between
    runs = driver_runs.plan_runs(files, args.tuned, laws)
    params = {r.setting: r.params for r in runs}           # each setting's files, once
    scenarios = {s: load_scenario(list(p)) for s, p in params.items()}   # checked first
    duration = args.run_duration or scenarios["stock"].trajectory["duration"]
    out = outputs.check_out(args.out, args.force, inputs=[*files, args.tuned])
    problem = ros_env_problem()          # (only --driver starts rclpy)
    if problem is not None:
        raise common.UsageError(problem)
    with outputs.staged_folder(out, replace=args.force) as tmp:
        (tmp / "bags").mkdir()
        for i, r in enumerate(runs):
            if i and between:
                print(f"put the base back at a start with room for the U-turn; {r.label} "
                      f"starts in {between:g} s")
                time.sleep(between)
            print(f"{i + 1}/{len(runs)} {r.label}: {r.law} with the {r.setting} settings, "
                  f"{duration:g} s")
            rc, _ = run_system("commission", quiet=True, params=list(r.params),
                               duration=duration, record=str(tmp / "bags" / r.label),
                               compression=common.compression_of(args),
                               namespace=args.namespace or "",
                               extra={"controller_node": {"controller": r.law}},
                               nodes=("trajectory_node", "controller_node"))
            if rc in common.SIGNAL_STATUS.values():
                raise KeyboardInterrupt         # Ctrl-C: the staged folder goes
            if rc:
                raise common.RunFailed(f"{r.label} did not finish (status {rc}); nothing "
                                       "was written")
        try:
            _, metrics = report_bags([str(tmp / "bags" / r.label) for r in runs],
                                     tmp / "report", None, [r.label for r in runs],
                                     scenarios["stock"])
        except BagDamaged:
            raise                         # exit 1, said as it is
        except BagError as exc:
            raise common.RunFailed(f"the runs' bags cannot be read: {exc}") from None
        rows = driver_runs.summary(runs, metrics)
        (tmp / "summary.json").write_text(json.dumps(rows, indent=2) + "\n")
        (tmp / "summary.md").write_text(driver_runs.summary_markdown(
            rows, common.params_label([*files, args.tuned]), duration))
    print("\n".join(driver_runs.table(rows)))
    print(f"wrote {out}")
    return 0
