"""Which recorded voltage answers which odometry message: the one rule every reader uses.

A controller answers each odometry message with one ``wheel_voltages``
message, and the driver holds that voltage until the next answer.  When the
controller's own ``~/u`` topic is in the bag (stamped with the odometry it
answers) the pairing is exact, by stamp.  Without it (a bag of another
controller, ``ros2 bag record`` of the bare topics) only record times are
left, and the rule is:

    the voltage paired with odometry ``k`` is the last ``wheel_voltages``
    recorded before odometry ``k + 1`` was (for the last odometry: the last
    one recorded at all); it *answers* odometry ``k`` when it was recorded
    at or after odometry ``k``, else it is the previous answer, still held.

That voltage is the one applied over ``[t_k, t_k+1)``: what identification
needs, what a report draws at row ``k``, and (when it answers) what a rerun
compares with the core's answer to odometry ``k``.  A reference
(``cmd_vel``) is paired the other way: the last one recorded at or before
odometry ``k``, the one the controller had when it answered.
"""

from __future__ import annotations

import numpy as np


def voltage_rows(odom_times, voltage_times) -> tuple:
    """``(index, answers)`` per odometry message, by record times (any unit, sorted).

    ``index[k]``: the voltage paired with odometry ``k`` (-1: none recorded
    before odometry ``k + 1``); ``answers[k]``: True when that voltage was
    recorded at or after odometry ``k`` (it answers it, not an earlier one).
    """
    odom = np.asarray(odom_times, dtype=float)
    volts = np.asarray(voltage_times, dtype=float)
    nxt = np.append(odom[1:], np.inf)
    index = np.searchsorted(volts, nxt, side="left") - 1
    answers = index >= 0
    answers[answers] = volts[index[answers]] >= odom[answers]
    return index, answers


def reference_rows(odom_times, reference_times) -> np.ndarray:
    """Index of the reference in force at each odometry message (-1: none yet)."""
    return np.searchsorted(np.asarray(reference_times, dtype=float),
                           np.asarray(odom_times, dtype=float), side="right") - 1


__all__ = ["reference_rows", "voltage_rows"]
