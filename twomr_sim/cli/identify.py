"""``twomr identify``: estimate the plant's constants from a bag of an excitation."""

from __future__ import annotations

from pathlib import Path

from twomr_control.config import load_scenario
from twomr_control.model import layout_jacobian

from ..analysis.identification_report import residual_plot, summary_table
from ..bags.reader import BagError, stored_scenario
from ..bags.samples import samples_from_bag
from ..commissioning.identified_params import params_yaml
from ..commissioning.identify import identify
from . import common

NAME = "identify"
HELP = "estimate the plant's constants from a bag of an excitation"
DESCRIPTION = (
    "Estimate alpha, beta, mu_max, k_friction and the inertia from a bag with odom and "
    "wheel_voltages (best: a recorded excitation, twomr excite), by least squares on the "
    "body-frame dynamics integrated over windows.  The mass must be given: scaling alpha, "
    "beta, friction, mass and inertia together leaves the motion unchanged.  Writes a params "
    "file with a plant_node block (the estimates) and a controller_node block (the matching "
    "nominal_* values), and a residual plot next to it.  Exit 2 when the data cannot fix "
    "alpha, mu_max or the inertia (e.g. constant speed only): it names them instead of "
    "giving wrong numbers.")


def add_arguments(parser) -> None:
    """Declare ``twomr identify``'s options."""
    parser.add_argument("bag", help="rosbag2 folder")
    parser.add_argument("--mass", type=common.positive("kg", 1e4), required=True,
                        help="the robot's mass [kg] (weigh it)")
    parser.add_argument("--inertia", type=common.positive("kg m^2", 1e4),
                        help="yaw inertia [kg m^2] if known (default: estimated)")
    parser.add_argument("--out", required=True, type=common.non_empty,
                        help="params file to write, e.g. out/identified.yaml (new, unless "
                        "--force)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --out and its residual plot")
    common.add_params(parser, default=False, what="params file with the base's layout "
                      "(wheel_*, r_o) and gravity (default: the one stored in the bag, else "
                      "the paper's)")
    parser.add_argument("--window", type=common.positive("s", 60.0), default=0.5,
                        help="integration window [s] (default: %(default)s)")
    parser.add_argument("--min-wheel-speed", type=common.positive("m/s", 100.0), default=0.04,
                        help="use a wheel's rows only where it moves faster than this [m/s] "
                        "(default: %(default)s)")
    common.add_topic_options(parser)


def run(args) -> int:
    """Check the inputs, regress, then write the params file and its plot."""
    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        raise common.UsageError(f"--out {out}: expected a .yaml file name")
    plot = out.with_name(out.stem + "_residuals.png")
    common.check_out(out, args.force, kind="file")
    common.check_out(plot, args.force, kind="file")
    common.existing_path(args.bag, "bag")
    files = common.params_of(args)
    try:
        scenario = load_scenario(files) if files else stored_scenario(args.bag)
        if scenario is None:
            scenario = load_scenario(common.default_config())
        p = scenario.plant
        t, z, u = samples_from_bag(args.bag, common.topic_names(args))
        res = identify(t, z, u, layout_jacobian(p), args.mass, p["gravity"],
                       inertia=args.inertia, window=args.window, v_min=args.min_wheel_speed)
    except BagError as exc:
        raise common.UsageError(str(exc)) from None
    common.staged_file(out, params_yaml(res, str(args.bag)))
    residual_plot(res, plot)
    print(summary_table(res))
    print(f"wrote {out} and {plot}")
    return 0
