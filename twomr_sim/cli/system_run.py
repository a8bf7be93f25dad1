"""Run a bring-up for a verb (bringup, demo, excite) and say what happened, in one place.

The library (:class:`twomr_sim.ros.bringup.Bringup`) returns an outcome and
prints nothing; this module turns it into lines on stderr and an exit
status: 2 when another system is on the topics (nothing was mixed) or no
driver answers a run against a real base, 1 when a node died, lockstep
stalled or the recorder failed, 130 on Ctrl-C (0 for ``twomr bringup``,
which a Ctrl-C ends as ``ros2 launch`` is ended).
"""

from __future__ import annotations

import sys

from .common import UsageError


def run_system(command: str, quiet: bool = False, ctrl_c_ends_run: bool = False,
               **options) -> tuple:
    """Build and run a bring-up: ``(status, bringup)``; bad input raises UsageError.

    ``bringup`` is None when the run could not start or ended in an error.
    ``ctrl_c_ends_run``: Ctrl-C is how this run ends (``twomr bringup``): its
    outcome counts; otherwise an interrupted run has status 130.
    """
    from ..ros.bringup import Bringup, ForeignSystemError, NoDriverError
    from ..ros.recorder import RecordError
    try:
        b = Bringup(quiet=quiet, **options)
    except (RecordError, FileNotFoundError) as exc:
        raise UsageError(str(exc)) from None
    try:
        outcome = b.run()
    except (ForeignSystemError, NoDriverError) as exc:   # nothing started, nothing mixed
        _say(command, f"error: {exc}")
        return 2, None
    except RuntimeError as exc:          # the recorder never saw a publisher, etc.
        _say(command, f"error: {exc}")
        return 1, None
    if outcome.interrupted and not ctrl_c_ends_run:
        return 130, None
    for line in outcome.lines(verbose=not quiet):
        _say(command, line)
    return outcome.status, b


def _say(command: str, line: str) -> None:
    print(f"twomr {command}: {line}", file=sys.stderr)
