"""Whether ``twomr check-driver`` saw enough to judge the motion, or the machine was too busy.

Pure module (numpy).  A good driver can fail the timing and motion checks
when this test or the driver is starved of CPU; :func:`busy_verdict` says when
what the test saw (its own send gaps, bursty or sparse odometry, a saturated
CPU) explains such failures, and :func:`judged_busy` whether it explains all of
them: ``twomr check-driver`` then reports "too busy" (exit 3), never a wiring
fault it cannot know.
"""

from __future__ import annotations

import numpy as np

from .checks import failed, unjudged

__all__ = ["BUSY_CPU", "BUSY_RECEIVE_GAP", "BUSY_SEND_GAP", "BUSY_STAMP_PERIODS",
           "JUDGED_PHASES", "LOAD_SENSITIVE", "busy_verdict", "cpu_busy_fraction",
           "judged_busy", "proc_stat_times"]

#: [s] the longest gap between two of the test's own voltage messages in a push before
#: the test calls itself starved: 2.5 x its 20-ms send period, half the contract's
#: 100-ms input_timeout, after which a driver's dead-man may cut the push.
BUSY_SEND_GAP = 0.05
#: [s] the longest gap between two odometry receptions in a push before the test calls
#: the delivery bursty: a quarter of the 0.5-s settling time the steady twist skips.
BUSY_RECEIVE_GAP = 0.125
#: Longest stamp interval in a push, in control periods, before the driver's odometry
#: is called too sparse to judge by.
BUSY_STAMP_PERIODS = 20.0
#: CPU time over wall time of all cores together [-] above which the machine is called
#: saturated: a driver on it (or this test) gets its share late.
BUSY_CPU = 0.9
#: Phases the timing and motion checks are judged on.
JUDGED_PHASES = ("stream", "wheel 1", "wheel 2", "wheel 3", "combination a", "combination b",
                 "body vx", "body vy", "body w", "dead-man push")


#: Checks that a starved test or driver can fail on a good base (timing and motion);
#: the others (stamp order, frames, joints, finite values) fail only on a real fault.
LOAD_SENSITIVE = ("odometry rate", "stamp jitter", "wheel ", "wiring", "layout fit",
                  "combination ", "body ", "dead-man")


def judged_busy(checks, busy: str | None) -> bool:
    """Tell whether the failed ``checks`` are all ones that ``busy`` (a verdict) explains."""
    names = failed(checks) + unjudged(checks)
    return busy is not None and bool(names) and all(
        n.startswith(LOAD_SENSITIVE) for n in names)


def cpu_busy_fraction(before: tuple, after: tuple) -> float | None:
    """Busy share of all cores between two ``/proc/stat`` readings ``(busy, total)`` [-]."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return (after[0] - before[0]) / (after[1] - before[1])


def proc_stat_times(text: str) -> tuple:
    """``(busy, total)`` jiffies of the ``cpu`` line of ``/proc/stat``'s text."""
    f = [int(x) for x in text.split("\n", 1)[0].split()[1:]]
    idle = f[3] + (f[4] if len(f) > 4 else 0)          # idle + iowait
    total = sum(f[:8])                                  # (guest time is inside user)
    return total - idle, total


def busy_verdict(samples, phases, sends, period: float, cpu: float | None = None) -> str | None:
    """Say why the machine (or the driver) was too busy to judge the motion, or None.

    Judged over the rest stream and the pushes (:data:`JUDGED_PHASES`), from
    what the test saw:

    * ``sends``: the monotonic times [s] of its own voltage messages; a gap
      over :data:`BUSY_SEND_GAP` means this process was starved, and a
      driver's dead-man may have cut a push short;
    * odometry receive times: a gap over :data:`BUSY_RECEIVE_GAP` means the
      messages reached the test in bursts (the receiving side was starved);
    * odometry stamps: an interval over :data:`BUSY_STAMP_PERIODS` control
      periods means the driver itself published too rarely to judge by;
    * ``cpu``: the busy share of all cores over the test [-]
      (:func:`cpu_busy_fraction`); above :data:`BUSY_CPU` the machine was
      saturated, and a driver on it misses its rate through no fault of its
      own.

    A failed motion check under any of these says nothing about the wiring;
    ``twomr check-driver`` then reports "too busy" and exits 3.
    """
    why = []
    send = np.asarray(sends, float)
    worst_send = worst_rx = worst_stamp = 0.0
    for name in JUDGED_PHASES:
        if name not in phases:
            continue
        t0, t1 = phases[name]
        s = send[(send >= t0) & (send < t1)]
        if len(s) > 1:
            worst_send = max(worst_send, float(np.max(np.diff(s))))
        got = [x for x in samples if t0 <= x["rx"] < t1]
        rx = np.array([t0] + [x["rx"] for x in got] + [t1])
        worst_rx = max(worst_rx, float(np.max(np.diff(rx))))
        st = np.array([x["stamp"] for x in got], np.int64)
        if len(st) > 1:
            worst_stamp = max(worst_stamp, float(np.max(np.diff(st))) / 1e9)
    if worst_send > BUSY_SEND_GAP:
        why.append(f"this test's own voltage messages came up to {worst_send * 1e3:.0f} ms "
                   f"apart (sent every 20 ms; a driver's dead-man may have cut a push)")
    if worst_rx > BUSY_RECEIVE_GAP:
        why.append(f"odometry reached it in bursts up to {worst_rx * 1e3:.0f} ms apart")
    if worst_stamp > BUSY_STAMP_PERIODS * period:
        why.append(f"the driver's odometry stamps were up to {worst_stamp * 1e3:.0f} ms "
                   f"apart ({worst_stamp / period:.0f} control periods)")
    if cpu is not None and cpu > BUSY_CPU:
        why.append(f"the CPUs were {cpu:.0%} busy during the test")
    return "; ".join(why) or None
