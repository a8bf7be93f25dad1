"""Lockstep as bring-up sees it: simulated time, the step rate, and why a run stalled.

Pure module (standard library).  The rclpy side feeds :meth:`SimClock.at`
from ``/clock`` (a subscription, or the recorder's tap on its bytes) and
:attr:`SimClock.arrivals` from the topics it watches once ``/clock`` is
quiet; :func:`diagnose_stall` turns those times into one sentence.
"""

from __future__ import annotations

import struct
import time

#: [s] wall: lockstep must publish its first /clock within this after the nodes start
START_TIMEOUT = 60.0


def clock_from_cdr(data: bytes) -> tuple:
    """``(sec, nanosec)`` of a serialized ``rosgraph_msgs/Clock`` (after the CDR header)."""
    return struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)


class SimClock:
    """Simulated time and when it last moved (wall, monotonic)."""

    def __init__(self, step_period: float):
        self.step_period = step_period   #: the plant's period [s]
        self.sim_time = 0.0              #: latest simulated time [s]
        self.seen = None                 #: monotonic time sim time last changed [s]
        self.first_step = None           #: (sim time, monotonic) of the first step
        self.arrivals = {}               #: topic -> monotonic time of its last message

    def at(self, sec: int, nanosec: int) -> None:
        """Take one /clock reading."""
        t = sec + nanosec * 1e-9
        if t != self.sim_time or self.seen is None:
            self.seen = time.monotonic()
            if self.first_step is None and t > 0.0:
                self.first_step = (t, self.seen)
        self.sim_time = t

    def arrived(self, topic: str) -> None:
        """Note a message on a watched topic."""
        self.arrivals[topic] = time.monotonic()

    def quiet(self, since_start: float | None) -> float:
        """Wall seconds since sim time last moved (or since ``since_start``) [s]."""
        since = self.seen if self.seen is not None else since_start
        return 0.0 if since is None else time.monotonic() - since

    def step_rate(self) -> float | None:
        """Return simulated steps per wall second from the first step to the last [1/s]."""
        if self.first_step is None or self.seen is None:
            return None
        t0, w0 = self.first_step
        wall = self.seen - w0
        return (self.sim_time - t0) / self.step_period / wall if wall > 0 else None


def diagnose_stall(clock: SimClock, started_at: float, stall_timeout: float,
                   stopped_nodes=tuple) -> str | None:
    """Why simulated time stopped advancing, or None while it moves.

    ``started_at``: monotonic time the nodes started [s]; ``stopped_nodes()``:
    the names the kernel holds stopped (asked only once a stall is seen).
    What still arrives after the stall began says which node is silent (a
    stalled plant resends its odometry).
    """
    now = time.monotonic()
    if clock.seen is None:
        if now - started_at < START_TIMEOUT:
            return None
        since, what = started_at, "lockstep did not start"
    elif now - clock.seen < stall_timeout:
        return None
    else:
        since, what = clock.seen, f"sim time stuck at {clock.sim_time:.3f} s"
    ages = {n.rsplit("/", 1)[1]: now - t for n, t in clock.arrivals.items()}
    held = list(stopped_nodes())
    stopped = [f"{name} is stopped (state T: SIGSTOP?)" for name in held]
    odom, volts = ages.get("odom"), ages.get("wheel_voltages")
    # a node the kernel holds stopped is the fact; the arrival ages are a guess that a
    # starved monitor (the plant's resends processed late) can get the wrong way round
    if ("controller_node" in held) != ("plant_node" in held):
        controller_silent = "controller_node" in held
    else:
        controller_silent = odom is not None and (volts is None or volts > odom + 0.05)
    if odom is None:
        missing = "no odometry from plant_node yet"
    elif controller_silent:
        missing = (f"no wheel_voltages from controller_node answering the odometry at "
                   f"t = {clock.sim_time:.3f} s")
    else:
        missing = "no odometry from plant_node after the last wheel_voltages"
    heard = ", ".join(f"last {k} {v:.1f} s ago" for k, v in sorted(ages.items()))
    return (f"stalled: {what} for {now - since:.1f} s wall: {missing}"
            + (f"; {'; '.join(stopped)}" if stopped else "")
            + (f" ({heard})" if heard else ""))


__all__ = ["START_TIMEOUT", "SimClock", "clock_from_cdr", "diagnose_stall"]
