"""What every ``twomr`` verb shares: options declared once, input checks, errors, outputs.

A verb module (ros2cli's shape) has ``NAME``, ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args) -> int``.  Options that several
verbs take are declared here, once: ``--params`` (repeatable, read in order
as ROS reads several ``--params-file``; ``--config`` is its old name, kept
hidden), ``-p NODE.NAME:=VALUE``, ``--controllers``, ``--storage``,
``--namespace``, ``--out`` and the bag topic names.  Numbers are checked by
their argparse ``type`` (finite, in range, a stated maximum), so a bad one
is refused before any work.

Exit statuses, mapped in one place (:func:`twomr_sim.cli.main`): 0 success,
2 bad input (:class:`UsageError`, a bad params or input file), 1 a run that
failed (:class:`RunFailed`, an OS error while writing), 130 Ctrl-C (143 SIGTERM),
after the run stopped cleanly.  Each
error is one line on stderr.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from twomr_control.parameters.table import CONTROLLERS

from ..system.foreign import FOREIGN_CHECK
from .outputs import check_out, staged_file

PACKAGE = "twomr"
#: The longest run ``twomr sim`` keeps in memory, in control periods [-] (about
#: 22 floats each: 2e6 rows are ~350 MB, plus the figures).
MAX_ROWS = 2_000_000
#: The longest real-time or lockstep run a command accepts [s] (one day).
MAX_DURATION = 86_400.0


class UsageError(ValueError):
    """Bad command-line input; exit status 2, nothing done."""


def three_wheels_only(scenario, verb: str) -> None:
    """Refuse (UsageError) a base of N != 3 wheels for a verb that drives three only.

    ``sim``, ``bringup``, ``report``, ``rerun``, ``replay``, ``urdf``,
    ``excite``, ``identify``, ``montecarlo`` and ``check-driver`` take any
    omni base (model.md section 8); tuning and commissioning are written for
    three wheels (their rules of thumb and their driver runs are the
    three-wheel check-driver's).
    """
    n = {len(scenario.plant["wheel_angles"]), len(scenario.controller["nominal_wheel_angles"])}
    if n != {3}:
        raise UsageError(f"{verb} drives three-wheel bases only; these params have "
                         f"{max(n)} wheels (twomr sim and bringup run any omni base)")


class RunFailed(RuntimeError):
    """A run that could not finish (a node died, a service is unreachable); exit status 1."""


#: Exit status of a run that a signal ended after stopping cleanly (128 + the signal).
SIGNAL_STATUS = {"SIGINT": 130, "SIGTERM": 143, "SIGHUP": 129}


def signal_status(name: str | None, otherwise: int = 0) -> int:
    """Exit status for a run a signal ended (``name``), else ``otherwise``."""
    return SIGNAL_STATUS.get(name, otherwise) if name else otherwise


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``twomr VERB: error: ... (see twomr VERB --help)``."""

    def error(self, message):
        """Print the problem in one line and exit 2 (argparse prints the usage too)."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# ------------------------------------------------------------------ numbers

def number(kind=float, low=None, high=None, low_open=False, unit=""):
    """Make an argparse ``type``: a finite ``kind`` in ``[low, high]`` (``(low, high]``)."""
    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text!r} is not finite; expected {accepted}")
        if (low is not None and (value < low or (low_open and value == low))) or \
                (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{text} is out of range; expected {accepted}")
        return value
    what = "an integer" if kind is int else "a number"
    bounds = ([] if low is None else [f"{'>' if low_open else '>='} {low:g}"]) + \
        ([] if high is None else [f"<= {high:g}"])
    accepted = what + "".join(" " + b for b in bounds[:1]) + \
        "".join(" and " + b for b in bounds[1:]) + (f" [{unit}]" if unit else "")
    parse.__name__ = kind.__name__      # argparse names the type in some messages
    return parse


def positive(unit="", high=None, kind=float):
    """Make an argparse ``type``: a finite number > 0 (at most ``high``)."""
    return number(kind, 0, high, low_open=True, unit=unit)


#: A duration a command runs for [s]: > 0, at most :data:`MAX_DURATION`.
duration = positive("s", MAX_DURATION)


def name_list(text: str, option: str, choices=CONTROLLERS) -> list:
    """``"aismc,ismc"`` -> ``["aismc", "ismc"]``; UsageError naming a bad or repeated name."""
    names = [c.strip() for c in (text or "").split(",") if c.strip()]
    bad = [c for c in names if c not in choices]
    if bad or not names:
        raise UsageError(f"{option} {text!r}: "
                         + (f"unknown controller {bad[0]!r}; " if bad else "")
                         + "expected a comma-separated list of " + ", ".join(choices))
    if len(set(names)) != len(names):
        raise UsageError(f"{option} {text!r}: a controller is named twice")
    return names


def one_controller(args) -> str | None:
    """Return the one controller a verb that runs one law was given (None: the file's)."""
    if args.controllers is None:
        return None
    names = name_list(args.controllers, "--controllers")      # (an empty one is refused)
    if len(names) != 1:
        raise UsageError(f"--controllers {args.controllers!r}: this command runs one "
                         "controller; name one of " + ", ".join(CONTROLLERS))
    return names[0]


# ------------------------------------------------------------- options

def share_dir() -> Path:
    """Return the share folder: the ament index on a ROS install, else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # not installed with colcon: use the checkout
        return Path(__file__).resolve().parents[2]


def default_config() -> Path:
    """Return the paper's scenario, the default ``--params``."""
    return share_dir() / "config" / "paper_uturn.yaml"


def add_params(parser, default=True, what="ROS 2 parameters file") -> None:
    """``--params FILE`` (repeatable, read in order; hidden alias ``--config``)."""
    text = (f"{what}; repeat it to read several in order, later keys winning, as "
            "--ros-args --params-file does (default: "
            + (f"{default_config()})" if default else "the one stored in the bag)"))
    parser.add_argument("--params", action="append", metavar="FILE", help=text)
    parser.add_argument("--config", action="append", dest="params", help=argparse.SUPPRESS)
    parser.set_defaults(params_default=default)


def params_of(args) -> list | None:
    """Return the ``--params`` files in order; none given: the default (paper's or None)."""
    if args.params:
        return list(args.params)
    return [str(default_config())] if args.params_default else None


def params_label(files) -> str:
    """How a report names the params files: ``a.yaml`` or ``a.yaml + b.yaml``.

    The file :func:`params_with_overrides` writes for ``-p`` items is named by them.
    """
    return " + ".join(_OVERRIDE_FILES.get(str(f), str(f)) for f in files)


#: ``{path: "-p a.b:=v ..."}`` of the files :func:`params_with_overrides` wrote.
_OVERRIDE_FILES: dict = {}


def params_with_overrides(args, bag=None) -> list | None:
    """Return :func:`params_of`'s files, with a last one holding the ``-p`` items if any.

    ``bag``: for the commands whose params default to a bag's own (report,
    rerun, identify): with ``-p`` and no ``--params``, the items go on top of the
    params and overrides the bag stores (written out as two more files first);
    a bag that stores none is a UsageError.

    For the commands that hand their params files on to library code that reads
    them again (tune, commission, demo, check-driver): the items become one more
    params file, read last as ``--ros-args -p`` is, and checked with the others
    before any work (a bad one: UsageError naming it).  The file lives in a
    temporary folder removed when the command ends; reports name it by its items.
    """
    import atexit
    import shutil
    import tempfile

    import yaml

    from twomr_control.parameters.config import ConfigError, load_scenario
    files = params_of(args)
    over = overrides_of(args)
    if not over:
        return files
    items = " ".join(f"-p {p}" for p in args.param)
    folder = Path(tempfile.mkdtemp(prefix="twomr-p-"))
    atexit.register(shutil.rmtree, folder, True)
    if not files and bag is not None:   # on top of what the bag was recorded with
        import json

        from ..bags.bag_source import custom_data
        meta = custom_data(bag)
        if "twomr.params" not in meta:
            raise UsageError(f"-p: {bag} stores no params file to put the items on: give "
                             "--params FILE")
        stored = folder / "bag_params.yaml"
        stored.write_text(meta["twomr.params"])
        _OVERRIDE_FILES[str(stored)] = f"{bag}[metadata twomr.params]"
        files = [str(stored)]
        kept = json.loads(meta.get("twomr.overrides", "{}") or "{}")
        if kept:
            path = folder / "bag_overrides.yaml"
            path.write_text(yaml.safe_dump({n: {"ros__parameters": v} for n, v in kept.items()},
                                           sort_keys=False))
            _OVERRIDE_FILES[str(path)] = f"{bag}[metadata twomr.overrides]"
            files.append(str(path))
    try:
        load_scenario(files or [str(default_config())], overrides=over,
                      overrides_source="-p")
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    path = folder / "overrides.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": values}
                                    for node, values in over.items()}, sort_keys=False))
    _OVERRIDE_FILES[str(path)] = items
    return [*(files or [str(default_config())]), str(path)]


def add_overrides(parser, example="controller_node.rho:=[4.0,4.0,6.0]") -> None:
    """``-p/--param NODE.NAME:=VALUE`` (repeatable)."""
    parser.add_argument("--param", "-p", action="append", metavar="NODE.NAME:=VALUE",
                        help=f"override one parameter on top of the params files, e.g. "
                        f"{example} (repeatable; checked like the file, before any work)")


def add_salvage(parser) -> None:
    """Declare ``--salvage``: use a damaged bag's intact chunks, and say what was left out."""
    parser.add_argument("--salvage", action="store_true",
                        help="a damaged mcap bag (a chunk whose CRC fails, a file cut short) "
                        "is refused by default (exit 1); with this, its intact chunks are "
                        "used and what was left out is said (twomr_msgs_docs/reliability.md)")


def overrides_of(args, controller=None) -> dict | None:
    """``-p`` items (and a controller) as ``{node: {name: value}}``; UsageError if malformed."""
    from ..system.plan import parse_param_override
    extra = {}
    for item in getattr(args, "param", None) or ():
        try:
            node, name, value = parse_param_override(item)
        except ValueError as exc:
            raise UsageError(str(exc)) from None
        extra.setdefault(node, {})[name] = value
    if controller:
        extra.setdefault("controller_node", {})["controller"] = controller
    return extra or None


def add_controllers(parser, default=None, one=False) -> None:
    """Declare ``--controllers LIST`` (hidden aliases ``--controller``, ``--compare``)."""
    text = ("the controller to run: " + ", ".join(CONTROLLERS) if one else
            "comma-separated controllers to run, in order, e.g. aismc,ismc,pid")
    text += " (default: " + (default if default else "the file's controller_node.controller") \
        + ")"
    parser.add_argument("--controllers", metavar="LIST", default=default, help=text)
    for alias in ("--controller", "--compare"):
        parser.add_argument(alias, dest="controllers", help=argparse.SUPPRESS)


def add_storage(parser) -> None:
    """``--storage mcap|sqlite3`` and ``--compression zstd|lz4`` (mcap chunks)."""
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap",
                        help="bag storage (default: %(default)s)")
    add_compression(parser)


def add_compression(parser, where: str = "") -> None:
    """``--compression none|zstd|lz4``: the recorder's mcap chunks (``where``: when it applies)."""
    from ..bags.recovery import COMPRESSIONS
    parser.add_argument("--compression", choices=("none", *COMPRESSIONS), default="none",
                        help=where + "compress the mcap bag's chunks, as rosbag2's mcap "
                        "presets do (zstd: smaller, lz4: faster to write; indexes stay "
                        "uncompressed, every reader of twomr reads both; default: "
                        "%(default)s)")


def compression_of(args) -> str | None:
    """Return ``--compression`` as the recorder takes it: None for none."""
    c = getattr(args, "compression", "none")
    return None if c in (None, "none") else c


#: Environment variable that sets the default of ``--foreign-check`` [s].
FOREIGN_CHECK_ENV = "TWOMR_FOREIGN_CHECK"


def add_foreign_check(parser) -> None:
    """``--foreign-check SECONDS``: discovery before the nodes start (default 3 s, or env)."""
    parser.add_argument(
        "--foreign-check", type=number(float, 0.0, 60.0, unit="s"), metavar="SECONDS",
        default=os.environ.get(FOREIGN_CHECK_ENV, str(FOREIGN_CHECK)),
        help="seconds of DDS discovery before any node starts, to refuse a run when another "
        "system is on its topics (exit 2); 0 skips the look, for a ROS_DOMAIN_ID known to be "
        f"this run's alone (default: ${FOREIGN_CHECK_ENV}, else {FOREIGN_CHECK:g})")


def namespace(text: str) -> str:
    """Parse a ROS namespace, ``""`` or ``/a/b`` (argparse ``type``; adds a leading slash)."""
    if text in ("", "/"):
        return ""
    ns = text if text.startswith("/") else "/" + text
    parts = ns.rstrip("/").split("/")[1:]
    for part in parts:
        if not part or not (part[0].isalpha() or part[0] == "_") or \
                not all(c.isalnum() or c == "_" for c in part):
            raise argparse.ArgumentTypeError(
                f"{text!r} is not a ROS namespace: expected name[/name...], with or "
                "without a leading /, of letters, digits and _ (a name does not start with "
                "a digit)")
    return ns.rstrip("/")


def add_namespace(parser, text="ROS namespace of the robot, e.g. /robot1") -> None:
    """``--namespace NS``."""
    parser.add_argument("--namespace", type=namespace, default=None, help=text)


def add_out(parser, what="output folder", required=True) -> None:
    """``--out`` (``--force`` replaces an existing folder)."""
    parser.add_argument("--out", required=required, type=non_empty,
                        help=f"{what} (new; an existing one is refused unless --force)")
    parser.add_argument("--force", action="store_true",
                        help="replace an existing --out (its old content is removed once "
                        "the new one is complete)")


def non_empty(text: str) -> str:
    """Refuse an empty path (argparse ``type``)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path; name a folder or file")
    return text


def add_topic_options(parser) -> None:
    """Topic names to read from a bag (robots often record under other names)."""
    add_namespace(parser, "the robot's namespace in the bag, e.g. /robot1 (default: the one "
                  "bring-up stored in the bag, else the namespace of the bag's one <ns>/odom "
                  "topic)")
    parser.add_argument("--odom-topic", help="(default: <namespace>/odom)")
    parser.add_argument("--cmd-vel-topic", help="(default: <namespace>/cmd_vel)")
    parser.add_argument("--voltage-topic", help="(default: <namespace>/wheel_voltages)")
    parser.add_argument("--state-ns", help="namespace of the controller's state topics "
                        "(default: <namespace>/controller_node)")


def topic_names(args) -> dict:
    """Return the bag topic options as the bag reader takes them."""
    return {"odom": args.odom_topic, "cmd_vel": args.cmd_vel_topic,
            "wheel_voltages": args.voltage_topic, "state": args.state_ns,
            "namespace": args.namespace}


def existing_path(text: str, what="file") -> Path:
    """Return ``text`` as a Path; a UsageError unless it exists."""
    p = Path(text)
    if not p.exists():
        raise UsageError(f"{text}: no such {what}")
    return p


# ------------------------------------------------------------- outputs
# (the output rule lives in .outputs: the verbs import it from there)

def text_out(args, inputs=()):
    """Return the checked ``--out`` file of a command that prints without it, or None.

    ``args.out`` and ``args.force`` as :func:`check_out` takes them, before any
    work; :func:`write_text_out` writes the text there (or to stdout).
    """
    return check_out(args.out, args.force, kind="file", inputs=inputs) if args.out else None


def add_model_options(parser, example: str, suffix: str, model: str) -> None:
    """Declare the options of a verb that writes the base's model (urdf, mjcf)."""
    add_params(parser, what="params file whose plant_node block gives the base")
    add_overrides(parser, example=example)
    parser.add_argument("--out", type=non_empty, metavar=f"FILE.{suffix}",
                        help=f"write the {model} to this new file (refused if it exists "
                        "unless --force) instead of stdout")
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    parser.add_argument("--name", default="twomr", type=non_empty,
                        help=f"the model's name in the {model} (default: %(default)s)")


def write_model(args, make) -> int:
    """Check the params (and the output), then write ``make(plant values, name)``'s text.

    ``make`` may raise ValueError for params that make no base (wheels heavier than
    the robot, say): a UsageError then.
    """
    from twomr_control.parameters.config import load_scenario
    files = params_of(args)
    scenario = load_scenario(files, overrides=overrides_of(args))
    try:
        text = make(scenario.plant, args.name)
    except ValueError as exc:
        raise UsageError(f"the params do not make a base: {exc}") from None
    write_text_out(text_out(args, files or ()), text, args.force)
    return 0


def write_text_out(out, text: str, force: bool) -> None:
    """Write ``text`` to ``out`` (staged; says so), or to stdout when ``out`` is None."""
    if out is None:
        sys.stdout.write(text)
    else:
        staged_file(out, text, replace=force)
        print(f"wrote {out}")


def error(command: str, message) -> None:
    """Print one error line for ``twomr COMMAND``."""
    text = " ".join(str(message).split("\n"))
    print(f"twomr {command}: error: {text}", file=sys.stderr)


__all__ = ["MAX_DURATION", "MAX_ROWS", "Parser", "RunFailed", "SIGNAL_STATUS", "UsageError",
           "add_controllers", "add_foreign_check", "add_namespace", "add_out", "add_overrides",
           "add_compression", "add_params", "add_salvage", "add_storage", "add_topic_options",
           "compression_of",
           "default_config", "duration", "error", "existing_path", "name_list", "namespace",
           "non_empty", "number",
           "one_controller", "overrides_of", "params_label", "params_of", "positive", "share_dir",
           "signal_status", "text_out", "topic_names", "write_text_out"]
