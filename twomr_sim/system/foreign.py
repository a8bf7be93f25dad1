"""Is another system on this run's topics?  The judgement, apart from the ROS graph calls.

Pure module (standard library).  Before the nodes start, any publisher on
this run's topics is foreign, and so is a reader of ``wheel_voltages`` that
is not a known listener (it may be a driver our controller would drive);
once they run, a second publisher of a topic is.  Listeners (rqt, ``ros2
topic echo``, recorders) never are.
"""

from __future__ import annotations

import os
from typing import NamedTuple

#: Topics several systems share by design: never a sign of a foreign system.
SHARED = ("/diagnostics", "/tf")
#: What a base publishes (a real driver, or a simulator in its place) in driver mode.
BASE_TOPICS = ("/odom", "/joint_states", "/robot_description", "/applied_voltages")
#: [s] of discovery before the nodes start, to see another system on our topics, by
#: default (2 s missed a second system in lockstep at full speed once: its 2 cores were busy)
FOREIGN_CHECK = 3.0
#: How ROS names an endpoint whose node name discovery has not brought yet.
UNKNOWN = "_NODE_NAME_UNKNOWN_"


class ForeignSystemError(RuntimeError):
    """Another system publishes on this system's topics (or drives wheel_voltages)."""


#: Topics a system uses outside its namespace (ROS time): a namespace cannot separate
#: two systems on them.
GLOBAL_TOPICS = ("/clock",)


class NoDriverError(RuntimeError):
    """A run against a real base found no driver publishing its odometry."""


class Endpoint(NamedTuple):
    """One endpoint of the graph as the judgement needs it."""

    node: str          #: full node name, e.g. /robot1/plant_node
    ours: bool         #: this bring-up's own node
    listener: bool     #: a known listener (recorder, echo, rqt)


def foreign_endpoints(topics, publishers, subscribers, started: bool,
                      driver: bool) -> list:
    """``[(topic, "publisher" | "subscriber", node)]`` of another system on ``topics``.

    ``publishers(topic)`` / ``subscribers(topic)`` list :class:`Endpoint`;
    ``driver``: the plant's place is taken by a real driver (its odometry,
    joint_states, ground truth and description, and its reading of
    wheel_voltages are expected).
    """
    found = []
    for topic in topics:
        if topic in SHARED or (driver and topic.endswith(BASE_TOPICS)):
            continue
        pubs = [e for e in publishers(topic) if not e.ours]
        if (started and len(pubs) > 1) or (not started and pubs):
            found += [(topic, "publisher", e.node) for e in pubs]
        if not started and not driver and topic.endswith("/wheel_voltages"):
            found += [(topic, "subscriber", e.node) for e in subscribers(topic)
                      if not e.ours and not e.listener]
    return found


def refusal(found: list, started: bool) -> ForeignSystemError:
    """Make the error naming one of ``found``: named nodes first, publishers before readers."""
    found = sorted(found, key=lambda f: (UNKNOWN in f[2], f[1] != "publisher"))
    topic, kind, who = found[0]
    more = f" (and {len(found) - 1} more endpoint(s))" if len(found) > 1 else ""
    what = "another system is on this run's topics" if not started else \
        "a second publisher appeared on this run's topics"
    domain = os.environ.get("ROS_DOMAIN_ID", "0")
    if topic in GLOBAL_TOPICS:         # no namespace separates these: only a domain does
        advice = (f"{topic} is global, so a namespace does not separate two systems that "
                  f"both use it (two lockstep runs, say): give each its own ROS_DOMAIN_ID "
                  f"(now {domain}), or stop the other one")
    else:
        advice = (f"on one ROS_DOMAIN_ID (now {domain}) give each system its own "
                  "--namespace or domain, or stop the other one")
    return ForeignSystemError(f"{what}: {kind} {who} on {topic}{more}; {advice}")


def all_unnamed(found: list) -> bool:
    """Tell whether every endpoint found still lacks its node name."""
    return bool(found) and all(UNKNOWN in f[2] for f in found)


__all__ = ["Endpoint", "FOREIGN_CHECK", "ForeignSystemError", "GLOBAL_TOPICS", "NoDriverError",
           "SHARED",
           "UNKNOWN", "all_unnamed",
           "foreign_endpoints", "refusal"]
