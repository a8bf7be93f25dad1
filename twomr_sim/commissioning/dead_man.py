"""The dead-man check of ``twomr check-driver``: does the driver apply 0 V once commands stop.

Pure module (numpy).  Judged by what the driver says it applied where it
publishes that (``applied_voltages``), else by the motion, which an outside
force (a slope, a person, a scripted disturbance) can make too: then the
check says it cannot tell, and names no cause (driver_contract.md).
"""

from __future__ import annotations

import numpy as np

from .checks import Check

__all__ = ["applied_stop", "dead_man_check"]


def applied_stop(applied, t_last_command: float) -> float | None:
    """Return when [s after the last command] the driver's applied voltages went to 0 V.

    On every wheel, and stayed there; None: never, or nothing said after it.
    """
    after = [a for a in applied if a["rx"] >= t_last_command]
    stop = None
    for a in after:
        zero = all(abs(v) < 1e-9 for v in a["u"])
        if zero and stop is None:
            stop = a["rx"] - t_last_command
        elif not zero:
            stop = None
    return stop


def dead_man_check(samples, t_last_command: float, moving: np.ndarray, limit: float,
                   applied=(), unbidden: float = 0.0) -> Check:
    """Check that the driver applies 0 V within ``limit`` [s] after the last command.

    Where the driver says what it applied (``applied``: its ``applied_voltages``,
    as plant_node publishes them), that decides: a base that moves on under
    0 V applied is coasting or pushed by an outside force (a slope, a person,
    a scripted disturbance), not held by the driver.  Otherwise the motion
    does: stopped when the twist fell below 20 % of ``moving`` (its norm while
    pushed) and stayed below.  ``unbidden``: the largest twist norm the base
    showed with no command, in the rest phases; when the base still moves and it
    moved unbidden too, the motion cannot tell a held voltage from an outside
    force, and the check is not judged (``ok`` None) instead of blaming the driver.
    """
    ref = float(np.linalg.norm(moving))
    after = [s for s in samples if s["rx"] >= t_last_command]
    if applied:
        stop = applied_stop(applied, t_last_command)
        if stop is None:
            return Check("dead-man", False, "the driver's applied_voltages never went to 0 V "
                         f"after the last command (contract: within input_timeout; limit here "
                         f"{limit:g} s)")
        detail = (f"applied 0 V {stop:.3f} s after the last command, by its applied_voltages "
                  f"(limit {limit:g} s)")
        moved = _motion_stop(after, ref) is None if ref > 0.0 and after else False
        if moved:
            detail += ("; the base moved on under 0 V applied: coasting or an outside force, "
                       "not the driver's voltage")
        return Check("dead-man", stop <= limit, detail)
    if ref == 0.0 or not after:
        return Check("dead-man", False, "no motion or no odometry to judge the stop by")
    stop_t = _motion_stop(after, ref)
    if stop_t is None:
        still = f"still moving {after[-1]['rx'] - t_last_command:.2f} s after the last command"
        if unbidden >= 0.2 * ref:
            return Check("dead-man", None, (
                f"{still}, but it also moved with no command in the rest phases (|twist| up "
                f"to {unbidden:.3g}, {100 * unbidden / ref:.0f} % of a push): an outside force "
                "would do the same, so the motion cannot tell whether the driver applied 0 V; "
                "have the driver publish what it applied (applied_voltages), or repeat with "
                "the base on level ground, untouched"))
        return Check("dead-man", False, f"{still}: the driver must apply 0 V when commands "
                     f"stop (contract: within input_timeout; limit here {limit:g} s)")
    dt = stop_t - t_last_command
    return Check("dead-man", dt <= limit, f"stopped {dt:.3f} s after the last command "
                 f"(limit {limit:g} s)")


def _motion_stop(after, ref: float) -> float | None:
    """Return when [monotonic s] the twist fell below 20 % of ``ref`` for good, or None."""
    stop_t = None
    for s in after:
        slow = float(np.linalg.norm(s["twist"])) < 0.2 * ref
        if slow and stop_t is None:
            stop_t = s["rx"]
        elif not slow:
            stop_t = None
    return stop_t
