"""One line of ``twomr check-driver``'s pass/fail table, and the table.

Pure module (standard library).  The checks of :mod:`.driver_check` and
:mod:`.dead_man` return :class:`Check`; :mod:`.busy_machine` reads them.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Check", "failed", "format_table", "unjudged"]


class Check(NamedTuple):
    """One line of the pass/fail table.

    ``ok`` None: not judged, the data cannot tell (an outside force moved the
    base in a way that a driver fault would too); the detail says why.
    """

    name: str
    ok: bool | None
    detail: str


def failed(checks) -> list:
    """Return the names of the checks judged and not passed."""
    return [c.name for c in checks if c.ok is not None and not c.ok]


def unjudged(checks) -> list:
    """Return the names of the checks that could not be judged (``ok`` None)."""
    return [c.name for c in checks if c.ok is None]


def _result(ok) -> str:
    return "n/j" if ok is None else ("pass" if ok else "FAIL")


def format_table(checks) -> str:
    """Make the pass/fail table ``check-driver`` prints (``n/j``: not judged)."""
    w = max(len(c.name) for c in checks)
    lines = [f"{'check':<{w}}  result  detail", f"{'-' * w}  ------  ------"]
    lines += [f"{c.name:<{w}}  {_result(c.ok):<6}  {c.detail}" for c in checks]
    return "\n".join(lines)
