"""Run a bring-up for a verb (bringup, demo, excite) and say what happened, in one place.

The library (:class:`twomr_sim.ros.bringup.Bringup`) returns an outcome and
prints nothing; this module turns it into lines on stderr and an exit
status: 2 when another system is on the topics (nothing was mixed) or no
driver answers a run against a real base, 1 when a node died, lockstep
stalled or the recorder failed (also when that happened as the run was
being stopped), 130 on Ctrl-C and 143 on SIGTERM once every node has stopped
and the bag is closed.
"""

from __future__ import annotations

import sys

from .common import UsageError, signal_status


def run_system(command: str, quiet: bool = False, report_interrupted: bool = False,
               **options) -> tuple:
    """Build and run a bring-up: ``(status, bringup)``; bad input raises UsageError.

    ``bringup`` is None when the run could not start or ended in an error.
    ``report_interrupted``: an interrupted run still says how it ended and
    hands back its bring-up (``twomr bringup``: the bag it closed); either way
    its status is 130 (Ctrl-C) or 143 (SIGTERM), or 1 if it also failed.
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
    if outcome.interrupted and not report_interrupted:
        return signal_status(outcome.stop_reason, 130) if outcome.status == 0 else 1, None
    for line in outcome.lines(verbose=not quiet):
        _say(command, line)
    if outcome.interrupted and outcome.status == 0:
        return signal_status(outcome.stop_reason), b
    return outcome.status, b


def _say(command: str, line: str) -> None:
    print(f"twomr {command}: {line}", file=sys.stderr)
