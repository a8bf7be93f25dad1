"""``twomr``: the package's command line, one module per verb (ros2cli's shape).

Each verb module has ``NAME``, ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args)``; :data:`VERBS` lists them in
the order ``twomr --help`` shows.  Every expected failure becomes one line on
stderr and an exit status here, in :func:`main`: 0 success, 2 bad input
(nothing done, nothing written), 1 a failed run, 130 Ctrl-C.
"""

from __future__ import annotations

import sys

from twomr_control.config import ConfigError

from ..bags.reader import BagError
from ..commissioning.driver_check import NothingAnswers
from ..commissioning.identify import NotIdentifiable
from ..engine.timeseries import InputFileError
from . import (bringup, check_driver, commission, common, demo, excite, identify, montecarlo,
               replay, report, rerun, sim, tune, urdf)

#: The verbs, in the order of ``twomr --help``.
VERBS = (sim, bringup, report, replay, rerun, demo, check_driver, montecarlo, excite,
         identify, tune, commission, urdf)


def build_parser() -> common.Parser:
    """Build the ``twomr`` parser with one subparser per verb."""
    p = common.Parser(prog="twomr", description="Kiwi-drive (TWOMR) adaptive sliding mode "
                      "control: offline simulation, bring-up, bags and real-base tools.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND",
                           parser_class=common.Parser)
    for verb in VERBS:
        v = sub.add_parser(verb.NAME, help=verb.HELP, description=verb.DESCRIPTION)
        verb.add_arguments(v)
        v.set_defaults(func=verb.run)
    return p


def main(argv=None) -> int:
    """Run ``twomr ARGS``; returns the exit status (argparse's own 0 or 2 included)."""
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:          # --help, or a bad option (one line printed)
        return int(exc.code or 0)
    try:
        return args.func(args)
    except (ConfigError, InputFileError, BagError, common.UsageError) as exc:
        common.error(args.command, exc)
        return 2
    except NotIdentifiable as exc:    # the data cannot fix the constants: it says which
        print(f"twomr {args.command}: not identifiable: {exc}", file=sys.stderr)
        return 2
    except NothingAnswers as exc:     # no driver (check-driver), as bad input: nothing sent
        print(f"twomr {args.command}: {exc}", file=sys.stderr)
        return 2
    except common.RunFailed as exc:
        common.error(args.command, exc)
        return 1
    except KeyboardInterrupt:
        print(f"twomr {args.command}: interrupted; nothing more was written", file=sys.stderr)
        return 130
    except OSError as exc:            # a disk full, a folder removed under us...
        where = f": {exc.filename}" if exc.filename else ""
        common.error(args.command, f"{exc.strerror or exc}{where}")
        return 1


__all__ = ["VERBS", "build_parser", "main"]
