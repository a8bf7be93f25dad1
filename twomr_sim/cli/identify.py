"""``twomr identify``: estimate the plant's constants from a bag of an excitation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twomr_control.parameters.config import load_scenario
from twomr_control.robot.kinematics import layout_jacobian

from ..commissioning.identification_report import (
    report_json, report_markdown, residual_plot, summary_table, validation_plot,
    validation_table)
from ..bags.bag_source import BagDamaged, BagError, stored_scenario
from ..bags.samples import samples_from_bag
from ..commissioning.identified_params import params_yaml
from ..commissioning.identify import identify
from ..commissioning.validation import MAX_LAG, identified_model, validate
from ..engine.plant import robot_params
from . import common, outputs

NAME = "identify"
HELP = "estimate the plant's constants from a bag of an excitation"
DESCRIPTION = (
    "Estimate alpha, beta, mu_max, k_friction and the inertia from a bag with odom and "
    "wheel_voltages (best: a recorded excitation, twomr excite), by least squares on the "
    "body-frame dynamics integrated over windows.  The mass must be given: scaling alpha, "
    "beta, friction, mass and inertia together leaves the motion unchanged.  Writes a params "
    "file with a plant_node block (the estimates) and a controller_node block (the matching "
    "nominal_* values); beside it NAME.md and NAME.json (estimates, intervals, parameter "
    "correlation, condition number, and the validation: the model simulated over the "
    "held-out last part of the bag, its fit in percent and the residual auto- and "
    "cross-correlations with 99 % bounds) and two figures.  Exit 2 when the data cannot fix "
    "alpha, mu_max or the inertia (e.g. constant speed only): it names them instead of "
    "giving wrong numbers.")


def add_arguments(parser) -> None:
    """Declare ``twomr identify``'s options."""
    parser.add_argument("bag", help="rosbag2 folder")
    common.add_salvage(parser)
    parser.add_argument("--mass", type=common.positive("kg", 1e4), required=True,
                        help="the robot's mass [kg] (weigh it)")
    parser.add_argument("--inertia", type=common.positive("kg m^2", 1e4),
                        help="yaw inertia [kg m^2] if known (default: estimated)")
    parser.add_argument("--out", required=True, type=common.non_empty,
                        help="params file to write, e.g. out/identified.yaml (new, unless "
                        "--force)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --out and the files beside it")
    parser.add_argument("--holdout", type=common.number(float, 0.0, 0.5, unit="-"),
                        default=0.25,
                        help="share of the bag (its end) kept out of the fit to validate the "
                        "model on, 0 to 0.5; 0: no validation (default: %(default)s)")
    common.add_params(parser, default=False, what="params file with the base's layout "
                      "(wheel_*, r_o) and gravity (default: the one stored in the bag, else "
                      "the paper's)")
    common.add_overrides(parser, example="plant_node.wheel_radius:=0.03")
    parser.add_argument("--window", type=common.positive("s", 60.0), default=0.5,
                        help="integration window [s] (default: %(default)s)")
    parser.add_argument("--min-wheel-speed", type=common.positive("m/s", 100.0), default=0.04,
                        help="use a wheel's rows only where it moves faster than this [m/s] "
                        "(default: %(default)s)")
    common.add_topic_options(parser)


def output_files(out: Path) -> dict:
    """Name the files ``twomr identify --out OUT.yaml`` writes, by role."""
    return {"params": out, "report": out.with_suffix(".md"), "json": out.with_suffix(".json"),
            "residuals": out.with_name(out.stem + "_residuals.png"),
            "validation": out.with_name(out.stem + "_validation.png")}


def _split(t, holdout: float) -> int:
    """Index where the held-out part starts (``len(t)`` for none)."""
    if holdout == 0.0:
        return len(t)
    n = int(np.searchsorted(t, t[0] + (1.0 - holdout) * (t[-1] - t[0])))
    if len(t) - n < 4 * MAX_LAG:
        raise common.UsageError(f"--holdout {holdout:g} leaves {len(t) - n} samples; at least "
                                f"{4 * MAX_LAG} are needed (a larger share or a longer bag)")
    return n


def run(args) -> int:
    """Check the inputs, regress, validate, then write the params file and its report."""
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise common.UsageError(f"--out {out}: expected a .yaml file name")
    files = output_files(out)
    common.existing_path(args.bag, "bag")
    params = common.params_with_overrides(args, bag=args.bag)
    for path in files.values():
        outputs.check_out(path, args.force, kind="file", inputs=[args.bag, *(params or ())])
    try:
        scenario = load_scenario(params) if params else stored_scenario(args.bag)
        if scenario is None:
            scenario = load_scenario(common.default_config())
        p = scenario.plant
        t, z, u = samples_from_bag(args.bag, common.topic_names(args))
    except BagDamaged:
        raise                         # exit 1, said as it is
    except BagError as exc:
        raise common.UsageError(str(exc)) from None
    n = _split(t, args.holdout)
    res = identify(t[:n], z[:n], u[:n], layout_jacobian(p), args.mass, p["gravity"],
                   inertia=args.inertia, window=args.window, v_min=args.min_wheel_speed)
    val = None if n == len(t) else validate(identified_model(res, robot_params(p)), t[n:],
                                            z[n:], u[n:], res.estimates["twist_lag"].value)
    source = str(args.bag)
    names = {k: v.name for k, v in files.items() if val is not None or k != "validation"}
    writers = {
        files["params"]: lambda f: f.write_text(params_yaml(res, source)),
        files["report"]: lambda f: f.write_text(report_markdown(res, val, source, names)),
        files["json"]: lambda f: f.write_text(report_json(res, val, source)),
        files["residuals"]: lambda f: residual_plot(res, f)}
    if val is not None:
        writers[files["validation"]] = lambda f: validation_plot(val, f)
    outputs.staged_files(writers, replace=args.force)
    if val is None:           # --force over an earlier run's figure of a validation not made
        files["validation"].unlink(missing_ok=True)
    print(summary_table(res))
    if val is not None:
        print(f"\nvalidation on the last {args.holdout:.0%} of the bag:\n"
              + validation_table(val))
    print("wrote " + ", ".join(str(f) for f in writers))
    return 0
