"""``twomr``: the package's command line, one module per verb (ros2cli's shape).

Each verb module has ``NAME``, ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args)``; :data:`VERBS` names them in
the order ``twomr --help`` shows.  ``twomr VERB ...`` imports that verb's
module alone (as ros2cli loads its verbs from entry points): a command does
not pay for the imports of the others (bags, ROS, commissioning), only
``twomr --help`` and a mistyped verb load them all.  Every expected failure
becomes one line on stderr and an exit status here, in :func:`main`: 0
success, 2 bad input (nothing done, nothing written), 1 a failed run, 130
Ctrl-C, 143 SIGTERM and 129 SIGHUP (each unwinds the command as Ctrl-C does:
staging paths removed, workers and nodes stopped).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from contextlib import contextmanager

from . import common
from .outputs import Terminated

#: The verbs' modules, in the order of ``twomr --help``; a verb's name is its
#: module's with ``-`` for ``_`` (each module's ``NAME``; a test checks).
VERBS = ("sim", "bringup", "report", "replay", "rerun", "demo", "check_driver", "montecarlo",
         "excite", "identify", "tune", "commission", "urdf", "mjcf", "security")


def verb(module: str):
    """Import and return the verb module ``module`` (one of :data:`VERBS`)."""
    return importlib.import_module(f"{__name__}.{module}")


def build_parser(only: str | None = None) -> common.Parser:
    """Build the ``twomr`` parser: one subparser per verb, or for the verb named ``only``."""
    p = common.Parser(prog="twomr", description="Kiwi-drive (TWOMR) adaptive sliding mode "
                      "control: offline simulation, bring-up, bags and real-base tools.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=common.Parser)
    p.verbs = {}                       # name -> the verb's own parser (its errors)
    for module in VERBS:
        if only is not None and module != only.replace("-", "_"):
            continue
        v_mod = verb(module)
        v = sub.add_parser(v_mod.NAME, help=v_mod.HELP, description=v_mod.DESCRIPTION)
        p.verbs[v_mod.NAME] = v
        v_mod.add_arguments(v)
        v.set_defaults(func=v_mod.run)
    return p


def _usage_errors() -> tuple:
    """Return the exceptions that mean bad input (exit 2), imported only when one is raised."""
    from twomr_control.parameters.config import ConfigError

    from ..bags.bag_source import BagError
    from ..engine.mujoco_plant import MujocoUnavailable
    from ..engine.timeseries import InputFileError
    from .outputs import OutputError
    return ConfigError, InputFileError, BagError, OutputError, common.UsageError, \
        MujocoUnavailable


def main(argv=None) -> int:
    """Run ``twomr ARGS``; returns the exit status (argparse's own 0 or 2 included)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    first = argv[0] if argv else ""
    try:
        parser = build_parser(first if first.replace("-", "_") in VERBS else None)
        args, extra = parser.parse_known_args(argv)
        if extra:                      # said by the verb, pointing at its own --help
            parser.verbs[args.command].error(f"unrecognized arguments: {' '.join(extra)}")
    except SystemExit as exc:          # --help, or a bad option (one line printed)
        return int(exc.code or 0)
    if getattr(verb(args.func.__module__.rsplit(".", 1)[1]), "USES_ROS", False):
        from twomr_control.contracts.environment import ros_env_problem
        problem = ros_env_problem()
        if problem is None and not getattr(args, "secure", None):
            from ..system.keystore import env_security_problem
            problem = env_security_problem()     # the environment's route into security
        if problem is not None:           # before rclpy or Fast DDS print a screenful
            common.error(args.command, problem)
            return 2
    try:
        from ..bags.bag_source import salvaging
        with _signals_unwind(), salvaging(getattr(args, "salvage", False)):
            return args.func(args)
    except common.RunFailed as exc:
        common.error(args.command, exc)
        return 1
    except KeyboardInterrupt as exc:      # Ctrl-C, or SIGTERM / SIGHUP (Terminated)
        name = "interrupted" if not isinstance(exc, Terminated) else \
            f"stopped by {signal.Signals(exc.signum).name}"
        print(f"twomr {args.command}: {name}; nothing more was written", file=sys.stderr)
        return 128 + getattr(exc, "signum", signal.SIGINT)
    except OSError as exc:            # a disk full, a folder removed under us...
        where = f": {exc.filename}" if exc.filename else ""
        common.error(args.command, f"{exc.strerror or exc}{where}")
        return 1
    except Exception as exc:
        return _expected(args.command, exc)


@contextmanager
def _signals_unwind():
    """Turn SIGTERM and SIGHUP into :class:`Terminated` in this process while inside.

    So they unwind the command as Ctrl-C does: staging paths are removed,
    workers and nodes stopped.  A forked child (a worker) that inherits the
    handler takes the signal's default action instead.
    """
    pid = os.getpid()

    def handler(signum, frame):
        if os.getpid() != pid:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        raise Terminated(signum)
    old = {s: signal.signal(s, handler) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _expected(command: str, exc: Exception) -> int:
    """Exit status 2 and one line for the exceptions that mean bad input; re-raise others."""
    from ..bags.bag_source import BagDamaged
    from ..bags.pairing import PairingError
    from ..commissioning.driver_check import NothingAnswers
    from ..commissioning.identify import NotIdentifiable
    if isinstance(exc, BagDamaged):       # the bag's bytes fail their own check: exit 1
        common.error(command, exc)
        return 1
    if isinstance(exc, PairingError):     # the bag's data, not the command line: exit 1
        common.error(command, exc)
        return 1
    if isinstance(exc, _usage_errors()):
        common.error(command, exc)
        return 2
    if isinstance(exc, NotIdentifiable):  # the data cannot fix the constants: it says which
        print(f"twomr {command}: not identifiable: {exc}", file=sys.stderr)
        return 2
    if isinstance(exc, NothingAnswers):   # no driver (check-driver), as bad input: nothing sent
        print(f"twomr {command}: {exc}", file=sys.stderr)
        return 2
    raise exc


__all__ = ["VERBS", "build_parser", "main", "verb"]
