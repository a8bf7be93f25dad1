"""``twomr commission --simulate``: the whole commissioning loop on a simulated robot."""

from __future__ import annotations

import json
import os

from twomr_control.config import load_scenario

from ..commissioning.identification_report import (report_json, report_markdown,
                                                   residual_plot, summary_table,
                                                   validation_plot)
from ..commissioning import loop, tuner, tuning
from ..commissioning.identified_params import params_yaml
from . import common, tune

NAME = "commission"
HELP = "excite, identify, tune, verify and run a simulated robot, with a report"
DESCRIPTION = (
    "With --simulate: the commissioning loop of a real base, on the robot that --params "
    "describes (plant_node is the robot, controller_node the stock settings): the "
    "excitation of twomr excite (disturbance off), twomr identify on its first 75 %% and a "
    "validation on the rest, twomr tune with its Monte-Carlo verification, then the U-turn "
    "with the stock and with the tuned settings. Writes to --out: identified.yaml (and its "
    ".md, .json, figures), tuned.yaml, summary.md and summary.json. On a real base run the "
    "same steps one by one with the driver in place of the plant (identification.md, "
    "\"Commissioning a base\"). Exit 1 when the tuned settings miss --spec.")


def add_arguments(parser) -> None:
    """Declare ``twomr commission``'s options."""
    parser.add_argument("--simulate", action="store_true",
                        help="run the loop on the simulated robot of --params (required: on a "
                        "real base the steps run one by one)")
    common.add_params(parser, what="params file of the robot (plant_node) and its stock "
                      "controller")
    parser.add_argument("--duration", type=common.number(float, 10.0, 3600.0, unit="s"),
                        default=loop.DURATION,
                        help="length of the excitation [s] (default: %(default)s)")
    tune.add_verification_options(parser)
    common.add_out(parser)


def run(args) -> int:
    """Check the inputs, run the loop, then write everything into a new --out."""
    if not args.simulate:
        raise common.UsageError("only --simulate is a single command; on a real base run "
                                "twomr excite, twomr identify and twomr tune in turn "
                                "(identification.md, \"Commissioning a base\")")
    spec = tune.parse_spec(args.spec)
    files = common.params_of(args)
    base = load_scenario(files)
    out = common.check_out(args.out, args.force, inputs=files or ())
    mass = base.plant["mass"]
    print(f"1/4 excitation: {args.duration:g} s, fastest wheel {loop.WHEEL_SPEED:g} m/s")
    sc, ex = loop.excite(files, args.duration)
    print("2/4 identify (first 75 %) and validate (last 25 %)")
    res, val = loop.identify_run(sc, ex, mass)
    print(summary_table(res))
    ident = loop.as_identified(res, val, "the simulated excitation")
    print("3/4 tune and verify")
    force = base.plant["disturbance_amplitude"]
    workers = args.workers or os.cpu_count() or 1
    result = tuner.tune(ident, files, force, args.verify_runs, args.seed, spec, workers)
    blocks = tuner.tuned_blocks(files, ident, result.choices)
    header = [f"twomr commission --simulate --params {common.params_label(files)}: the "
              "controller derived from the identification (control_design.md section 8).",
              *result.notes]
    if result.misses:
        header.append("MISSES THE SPEC: " + "; ".join(result.misses))
    with common.staged_folder(out, replace=args.force) as tmp:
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
        runs = {"stock": loop.final_runs(files, workers),
                "tuned": loop.final_runs([str(tuned)], workers)}
        summary = _summary(runs)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
        (tmp / "summary.md").write_text(_summary_md(summary, files, result))
    print("\n".join(_table(summary)))
    print(f"wrote {out}")
    if result.misses:
        print("twomr commission: the predicted figures miss the spec: "
              + "; ".join(result.misses))
        return 1
    return 0


def _summary(runs: dict) -> dict:
    out = {}
    for which, r in runs.items():
        out[which] = {law: {"final_distance": r[law]["final_distance_to_ideal_end"],
                            "chattering_max": max(r[law]["chattering_index"])}
                      for law in ("aismc", "ismc", "pid")}
        out[which]["claims"] = {c.name: c.holds for c in r["claims"]}
    return out


def _table(summary: dict) -> list:
    lines = ["| settings | AISMC end [cm] | ISMC end [cm] | PI end [cm] | chattering AISMC / "
             "PI [V/s] | claims |", "|---|---|---|---|---|---|"]
    for which, s in summary.items():
        held = sum(1 for v in s["claims"].values() if v)
        failed = [k for k, v in s["claims"].items() if v is False]
        lines.append(f"| {which} | {100 * s['aismc']['final_distance']:.2f} | "
                     f"{100 * s['ismc']['final_distance']:.2f} | "
                     f"{100 * s['pid']['final_distance']:.2f} | "
                     f"{s['aismc']['chattering_max']:.1f} / {s['pid']['chattering_max']:.1f} "
                     f"| {held}/{len(s['claims'])}"
                     + (f" (fail {', '.join(failed)})" if failed else "") + " |")
    return lines


def _summary_md(summary: dict, files, result) -> str:
    lines = [f"# twomr commission --simulate: {common.params_label(files)}", "",
             "The robot of the params file, excited, identified, tuned and run on the U-turn "
             "(final distance to the ideal end; chattering the largest wheel's).", "",
             *_table(summary), "", "## The tuning's verification", "",
             *[f"    {n}" for n in result.notes], "",
             "Files: identified.yaml (and .md, .json, figures), tuned.yaml (every choice with "
             "its reason), summary.json."]
    if result.misses:
        lines += ["", "**Misses the spec:** " + "; ".join(result.misses)]
    return "\n".join(lines) + "\n"
