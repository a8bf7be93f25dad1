"""One line of ``twomr check-driver``'s pass/fail table, and the table.

Pure module (standard library).  The checks of :mod:`.driver_check` and
:mod:`.dead_man` return :class:`Check`; :mod:`.busy_machine` reads them.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Check", "format_table"]


class Check(NamedTuple):
    """One line of the pass/fail table."""

    name: str
    ok: bool
    detail: str


def format_table(checks) -> str:
    """Make the pass/fail table ``check-driver`` prints."""
    w = max(len(c.name) for c in checks)
    lines = [f"{'check':<{w}}  result  detail", f"{'-' * w}  ------  ------"]
    lines += [f"{c.name:<{w}}  {'pass' if c.ok else 'FAIL':<6}  {c.detail}" for c in checks]
    return "\n".join(lines)
