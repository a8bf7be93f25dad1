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


class PairingError(ValueError):
    """A bag whose voltages do not pair one-to-one with the steps they were applied to.

    ``str()`` names the bag, the first bad step and what was wrong there; the
    commands that read bags answer it with exit status 1 (the data, not the
    command line, is at fault).
    """


def check_pairing(odom_stamps, answers=None, applied=None, lockstep: bool = False):
    """Return None when a bag's voltages pair one-to-one with its steps, else why not.

    ``odom_stamps``: every odometry message's stamp [ns] as recorded (a lockstep
    resend repeats one); ``answers``: ``(stamps, values (n, 3))`` of the
    controller's stamped answers (``wheel_voltages_stamped``, else ``~/u``), or
    None; ``applied``: the same of what the plant held over each step
    (``applied_voltages``), or None; ``lockstep``: the bag is of a lockstep run
    (it holds ``/clock``), where each step is stepped by the answer to it.

    The rules, checked on lockstep bags only (in real time a driver applies the
    latest answer whenever it comes, so answers and steps are not one-to-one,
    and ``applied_voltages`` is what was held):

    * one step, one answer: the answers stamped with one step all hold the
      same voltages (a resend's answer repeats the first);
    * what was applied is what answered: the voltage the plant held over the
      step at ``t_k`` equals the answer stamped ``t_k`` (a plant that steps on
      a stale answer breaks this from the first resend on);
    * with neither stamped answers nor applied voltages, a resent odometry
      leaves no way to tell which unstamped voltage stepped which period.

    A step whose answer the bag does not hold (a recording that ended, or
    lost a message) is not judged: the rules speak of what is there.  The
    returned sentence names the first bad step's time from the first odometry
    stamp [s].
    """
    if not lockstep:
        return None
    odom = np.asarray(odom_stamps, dtype=np.int64)
    t0 = int(odom.min()) if len(odom) else 0

    def at(stamp) -> str:
        return f"step t = {(int(stamp) - t0) / 1e9:.3f} s"

    def volts(row) -> str:
        return "[" + ", ".join(f"{float(x):.6g}" for x in row if x == x) + "]"

    if answers is not None and len(answers[0]):
        s, v = np.asarray(answers[0], np.int64), _padded(answers[1], len(answers[0]))
        order = np.argsort(s, kind="stable")
        s, v = s[order], v[order]
        same = s[1:] == s[:-1]
        differ = same & np.any(v[1:] != v[:-1], axis=1)
        if differ.any():
            j = int(np.argmax(differ))
            return (f"{at(s[j])}: two different answers stamped with it "
                    f"({volts(v[j])} and {volts(v[j + 1])} V)")
    if applied is not None and len(applied[0]):
        a_s = np.asarray(applied[0], np.int64)
        a_v = _padded(applied[1], len(a_s))
        order = np.argsort(a_s, kind="stable")          # the first bad step in time
        a_s, a_v = a_s[order], a_v[order]
        if answers is not None and len(answers[0]):
            own, first = np.unique(s, return_index=True)
            pos = np.minimum(np.searchsorted(own, a_s), len(own) - 1)
            has = own[pos] == a_s
            bad = np.zeros(len(a_s), bool)
            bad[has] = np.any(a_v[has] != v[first[pos[has]]], axis=1)
            if bad.any():
                j = int(np.argmax(bad))
                return (f"{at(a_s[j])}: the plant applied {volts(a_v[j])} V, but the answer "
                        f"stamped with that step was {volts(v[first[pos[j]]])} V (it held another "
                        "step's answer, or 0 V: see the plant's /diagnostics)")
        return None
    if answers is None or not len(answers[0]):
        order = np.sort(odom)
        again = order[1:] == order[:-1]
        if again.any():
            return (f"{at(order[1:][again][0])}: its odometry was published again (a "
                    "resend) and the bag's voltages carry no stamps: which voltage stepped "
                    "which period cannot be told")
    return None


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


__all__ = ["PairingError", "check_pairing", "reference_rows", "voltage_rows"]


def _padded(values, n: int) -> np.ndarray:
    """Return ``values`` as ``(n, width)`` with the NaN after N wheels' voltages made 0.

    Three wheels: width 3; N != 3 (JointState effort): the column's width,
    NaN beyond the N-th; 0 there lets two rows of the same N compare.
    """
    v = np.asarray(values, float).reshape(n, -1)
    return np.where(np.isnan(v), 0.0, v)
