"""``twomr tune``: controller settings from an identification, verified by Monte-Carlo."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import yaml

from twomr_control.parameters.config import load_scenario

from ..analysis.noise_floor import noise_floor
from ..bags.bag_source import BagDamaged, BagError
from ..bags.reader import read_run
from ..commissioning import tuner, tuning, verification
from ..commissioning.rest_noise import pose_at_rest, rest_noise
from . import common, outputs

NAME = "tune"
HELP = "derive the controller's settings from twomr identify's results, and verify them"
DESCRIPTION = (
    "Read what twomr identify wrote (ID.yaml and the ID.json beside it: the estimates, "
    "their 95 % intervals, the twist's noise and lag) and derive every controller "
    "setting from it: the nominal model and its friction compensation, the observer, "
    "rho, delta and the dead zone from the noise, a_max, a_hat(0) and the adaptation rate "
    "from the uncertainty and the disturbance bound, ISMC's G and PI's gains "
    "(control_design.md section 8). Then a Monte-Carlo verifies them: the base robot with "
    "every identified constant drawn in its interval and its own noise seed, AISMC, ISMC "
    "and PI; it tries the layer delta at 0.5, 0.7 and 1 x the derived one and keeps the one "
    "with the smallest 95th percentile of the final distance whose chattering stays at "
    "PI's. "
    "Writes TUNED.yaml, a complete params file with every choice's reason as a comment "
    "and the verification in its header. Exit 1 when the predicted percentiles miss "
    "--spec (the file is still written, and says so).")


def add_arguments(parser) -> None:
    """Declare ``twomr tune``'s options."""
    parser.add_argument("--identified", required=True, metavar="ID.yaml",
                        help="the params file twomr identify wrote (ID.json must be beside it)")
    common.add_params(parser, what="params file of the base: the robot (plant_node: its "
                      "sensor, delay, disturbance), the reference and the controller to start "
                      "from")
    common.add_overrides(parser, example="controller_node.pid_kp:=[15.0,15.0,30.0]")
    parser.add_argument("--out", required=True, type=common.non_empty,
                        help="tuned params file to write, e.g. out/tuned.yaml (new, unless "
                        "--force)")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--noise-from", metavar="BAG",
                        help="a bag with the base at rest in it (twomr excite records a rest "
                        "phase first, --rest): the odometry's twist noise measured where the "
                        "reference is zero (after 0.5 s to stop) replaces the identification's "
                        "residual noise; a bag without 100 such rows is refused")
    parser.add_argument("--disturbance", type=common.number(float, 0.0, 1e4, unit="N"),
                        help="largest matched disturbance per wheel the base must reject [N] "
                        "(default: the base's plant_node.disturbance_amplitude)")
    add_verification_options(parser)


def add_verification_options(parser) -> None:
    """``--verify-runs``, ``--seed``, ``--spec``, ``--workers`` (tune and commission)."""
    parser.add_argument("--verify-runs", type=common.number(int, 0, 10_000, unit="runs"),
                        default=8, help="Monte-Carlo runs per law and candidate; 0: no "
                        "verification (default: %(default)s)")
    parser.add_argument("--seed", type=common.number(int, 0, 2**31 - 1, unit="-"), default=1,
                        help="seed of the Monte-Carlo draw (default: %(default)s)")
    parser.add_argument("--spec", default=verification.DEFAULT_SPEC,
                        help="bounds on the predicted percentiles of AISMC, comma-separated "
                        "FIGURE_p50<=V or FIGURE_p95<=V with FIGURE final_distance [m], "
                        "chattering [V/s] or a_hat_ratio (a_hat_w / a_max_w) [-] "
                        "(default: %(default)s)")
    parser.add_argument("--workers", type=common.number(int, 1, 256, unit="processes"),
                        help="processes for the verification (default: the CPU count)")
    parser.add_argument("--integral", choices=tuning.INTEGRALS, default="auto",
                        help="the integral in sigma: pose (the pose error against the "
                        "reference path), measurement (the measured twist's error), or auto: "
                        "pose when the base's rest phase shows an odometry pose that does not "
                        "random-walk and whose noise fits the dead zone (control_design.md "
                        "section 10) (default: %(default)s)")


def parse_spec(text: str):
    """``--spec`` as a :class:`~twomr_sim.analysis.spec.Spec`, or UsageError naming the item."""
    try:
        return verification.parse_spec(text)
    except ValueError as exc:
        raise common.UsageError(str(exc)) from None


def read_identified(path: str) -> tuning.Identified:
    """Read the :class:`~twomr_sim.commissioning.tuning.Identified` of ``path`` and its JSON.

    The JSON beside the YAML holds the estimates and their intervals; the
    YAML's ``plant_node`` values win where the user edited them
    (:meth:`~twomr_sim.commissioning.tuning.Identified.with_edits`).
    """
    yaml_path = common.existing_path(path, "file")
    js = Path(yaml_path).with_suffix(".json")
    if not js.is_file():
        raise common.UsageError(f"--identified {path}: no {js.name} beside it (twomr identify "
                                "writes both)")
    try:
        ident = tuning.Identified.from_json(json.loads(js.read_text()))
    except (ValueError, KeyError, TypeError) as exc:
        raise common.UsageError(f"{js}: not twomr identify's JSON ({exc!r})") from None
    try:                 # the file as the user left it: edits are honoured
        doc = yaml.safe_load(Path(yaml_path).read_text()) or {}
        written = doc["plant_node"]["ros__parameters"] or {}
        if not isinstance(written, dict):
            raise TypeError("plant_node.ros__parameters is not a mapping")
    except (yaml.YAMLError, KeyError, TypeError, AttributeError) as exc:
        raise common.UsageError(f"--identified {path}: not the params file twomr identify "
                                f"writes ({exc})") from None
    ident, notes = ident.with_edits(written)
    for line in notes:
        print(f"--identified {path}: {line}")
    return ident


def standstill_noise(bag: str):
    """Measure a bag's twist noise and pose where the base is at rest (see rest_noise).

    Returns ``(RestNoise, PoseAtRest or None)``
    (:mod:`~twomr_sim.commissioning.rest_noise`); a bag without enough rows at
    rest is a UsageError that says how to record one; the pose part is None
    (and says why) when its segments are too short.
    """
    try:
        common.existing_path(bag, "bag")
    except common.UsageError as exc:
        raise common.UsageError(f"--noise-from {exc}") from None
    try:
        run, _ = read_run(bag)
    except BagDamaged:
        raise                         # exit 1, said as it is
    except BagError as exc:
        raise common.UsageError(f"--noise-from {bag}: {exc}") from None
    ref = np.column_stack([run["vx_d"], run["vy_d"], run["w_d"]])
    try:
        rest = rest_noise(run["t"], np.column_stack([run["vx"], run["vy"], run["w"]]), ref)
    except ValueError as exc:
        raise common.UsageError(f"--noise-from {bag}: {exc}") from None
    return rest, rest_pose(run, ref, f"--noise-from {bag}")


def rest_pose(run: dict, ref, source: str):
    """Return the run's :class:`~twomr_sim.commissioning.rest_noise.PoseAtRest`, or None (said)."""
    try:
        pose = pose_at_rest(run["t"], np.column_stack([run["x"], run["y"], run["theta"]]),
                            np.column_stack([run["vx"], run["vy"], run["w"]]), ref)
    except ValueError as exc:
        print(f"{source}: the odometry pose is not judged ({exc})")
        return None
    print(f"{source}: {pose.describe()}")
    return pose


def run(args) -> int:
    """Check every input, derive, verify, then write the tuned params file."""
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise common.UsageError(f"--out {out}: expected a .yaml file name")
    files = common.params_with_overrides(args)
    outputs.check_out(out, args.force, kind="file",
                      inputs=[args.identified, args.noise_from, *(files or ())])
    spec = parse_spec(args.spec)
    ident = read_identified(args.identified)
    base = load_scenario(files)
    common.three_wheels_only(base, "tune")
    try:                         # the identified constants against the table's ranges
        load_scenario(files, overrides={"plant_node": {k: v for k, v in ident.values.items()}},
                      overrides_source=f"--identified {args.identified}")
    except Exception as exc:
        raise common.UsageError(str(exc)) from None
    pose_rest = None
    if args.noise_from:
        rest, pose_rest = standstill_noise(args.noise_from)
        print(f"--noise-from {args.noise_from}: {rest.describe()}")
        ident = tuning.Identified(ident.values, ident.intervals, rest.std, ident.lag,
                                  ident.period)
    force = base.plant["disturbance_amplitude"] if args.disturbance is None else args.disturbance
    workers = args.workers or os.cpu_count() or 1
    result = tuner.tune(ident, files, force, args.verify_runs, args.seed, spec, workers,
                        pose_rest=pose_rest, integral=args.integral)
    aismc = result.stats.get("aismc")
    floor = noise_floor(base, ident.noise).describe(
        aismc["final_distance"][50] if aismc else None, "the verification's AISMC p50")
    header = [f"twomr tune --identified {args.identified} --params "
              f"{common.params_label(files)}: the base with the controller derived from the "
              "identification (control_design.md section 8).",
              f"Disturbance bound {force:g} N per wheel; twist noise "
              f"{[round(s, 5) for s in ident.noise]}; spec {args.spec}.", *result.notes,
              floor[0].upper() + floor[1:] + "."]
    if result.misses:
        header.append("MISSES THE SPEC: " + "; ".join(result.misses))
    blocks = tuner.tuned_blocks(files, ident, result.choices)
    choices, missed = result.choices, result.misses
    outputs.staged_file(out, tuning.tuned_yaml(blocks, choices, header), replace=args.force)
    print("\n".join(result.notes))
    print(floor)
    print(f"wrote {out}")
    if missed:
        print("twomr tune: the predicted figures miss the spec: " + "; ".join(missed))
        return 1
    return 0
