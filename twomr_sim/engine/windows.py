"""The paper's metric windows, and which rows or steps of a run they take.

Pure module (numpy).  Windows are half-open ``[a, b)`` [s].  One rule for
single runs (:mod:`twomr_sim.analysis.metrics`) and for both batch engines
(:mod:`twomr_sim.engine.batch_numpy`, :mod:`twomr_sim.engine.batch_jit`), kept
in the engine so that the engine needs nothing from the layers above it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PAPER_WINDOWS", "chattering_span", "covers", "window_masks"]

#: The windows the paper's claims speak of [s].
PAPER_WINDOWS = {
    "friction": (2.0, 15.0),        # friction only
    "disturbance": (15.0, 25.0),    # n = 5 cos(t) on
    "late_disturbance": (20.0, 25.0),
    "after": (25.0, 50.0),
}


def covers(t_first: float, t_last: float, period: float, a: float, b: float) -> bool:
    """Tell whether rows from ``t_first`` to ``t_last`` [s], one per ``period``, span ``[a, b)``.

    The one rule for "the run covers this window", for single runs and the
    batch alike: the rows start by ``a`` and reach the window's last period.
    """
    return t_first <= a + 1e-9 and t_last >= b - period - 1e-9


def window_masks(steps: int, period_ns: int, t_end: float) -> tuple:
    """Which steps each metric window and the chattering sum take (all runs alike).

    Returns ``(names, in_window, chattering)``: the :data:`PAPER_WINDOWS` names,
    a ``(windows, steps + 1)`` boolean array (``a - 1e-9 <= t < b - 1e-9``, as
    the metrics of a single run) and a ``(steps + 1,)`` one (``t < t_end - 1e-9``:
    the profile's time).  Both engines read these.
    """
    t = np.array([kk * period_ns / 1e9 for kk in range(steps + 1)])
    names = tuple(PAPER_WINDOWS)
    inwin = np.array([(t >= a - 1e-9) & (t < b - 1e-9)
                      for a, b in (PAPER_WINDOWS[k] for k in names)]).reshape(len(names), -1)
    return names, inwin, t < t_end - 1e-9


def chattering_span(chat, period_ns: int) -> float:
    """Time [s] from the first to the last step the chattering sums (NaN for under two)."""
    rows = np.flatnonzero(chat)
    if len(rows) < 2:
        return math.nan
    return rows[-1] * period_ns / 1e9 - rows[0] * period_ns / 1e9
