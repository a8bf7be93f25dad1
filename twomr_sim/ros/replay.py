"""``twomr replay BAG``: publish a bag's messages on their topics with their timing.

Messages go out as the serialized CDR stored in the bag (``publish`` of
bytes), under the types recorded in the bag, at their record times scaled
by ``rate``.  With ``clock`` the bag's time is published on ``/clock``
before each message, so nodes with ``use_sim_time`` follow it.
"""

from __future__ import annotations

import time

from ..bags.bag_source import BagError, BagSource
from .recorder import message_class
from .session import MATCH_SETTLE


def parse_remaps(items) -> dict:
    """``["OLD:=NEW", ...]`` -> ``{OLD: NEW}``; ValueError for a NEW that is no topic name."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name
    out = {}
    for item in items or ():
        if ":=" not in item:
            raise ValueError(f"--remap {item!r}: expected OLD:=NEW")
        old, new = item.split(":=", 1)
        try:
            validate_topic_name(new)
        except InvalidTopicNameException:
            raise ValueError(f"--remap {item!r}: {new!r} is not a ROS topic name (letters, "
                             "digits, _ and /, not starting with a digit)") from None
        out[old] = new
    return out


def check_replay(bag, topics, remaps: dict, start=None) -> None:
    """Refuse, before publishing, what would fail half-way (ValueError).

    A remap of a topic not replayed, two types on one name, a ``start``
    after the bag's end.
    """
    for old in remaps:
        if old not in topics:
            raise ValueError(f"--remap {old}:=...: the bag has no topic {old} to replay "
                             "(it has: " + ", ".join(sorted(topics)) + ")")
    names = {}
    for t in topics:
        names.setdefault(remaps.get(t, t), set()).add(bag.topics[t])
    for name, types in sorted(names.items()):
        if len(types) > 1:
            raise ValueError(f"--remap: {name} would carry " + " and ".join(sorted(types))
                             + "; one topic has one type: remap one of them elsewhere")
    length = (bag.end_time - bag.start_time) / 1e9
    if start is not None and start > length:
        raise ValueError(f"--start {start:g}: after the bag's end (it holds {length:.3f} s "
                         "of messages)")


def open_bag(path, topics=None, namespace=None):
    """``(bag, topics)``: the :class:`BagSource` and the topics to replay.

    ``namespace`` keeps one robot's topics of a bag that holds several (those
    under it, and global ones such as /clock that belong to no robot's namespace
    in the bag).
    """
    bag = BagSource(path)
    if namespace and not topics:
        ns = namespace.rstrip("/") + "/"
        spaces = {t.rsplit("/", 1)[0] for t in bag.topics if t.count("/") > 1}
        topics = [t for t in bag.topics if t.startswith(ns) or not any(
            t.startswith(sp + "/") for sp in spaces)]
        if not any(t.startswith(ns) for t in topics):
            bag.close()
            raise BagError(f"{path}: no topic under {namespace} (bag has: "
                           + ", ".join(sorted(bag.topics)) + ")")
    if topics:
        missing = [t for t in topics if t not in bag.topics]
        if missing:
            bag.close()
            raise BagError(f"{path}: no topic(s) " + ", ".join(missing) + " (bag has: "
                           + ", ".join(sorted(bag.topics)) + ")")
    else:
        topics = list(bag.topics)
    for t in topics:
        try:
            message_class(bag.topics[t])
        except (ImportError, AttributeError, ValueError):
            bag.close()
            raise BagError(f"{path}: topic {t} has type {bag.topics[t]}, which this ROS "
                           "install does not have") from None
    return bag, sorted(topics)


def settle_time(discovered_in: float) -> float:
    """[s] to wait, once our writers see every reader, before the first message.

    Discovery is one exchange seen from both ends: a reader's process learns of
    our writers about as late as we learned of it (``discovered_in`` [s], from our
    publishers' creation), and later still when its process is the busier one;
    so as long again, and at least :data:`~twomr_sim.ros.session.MATCH_SETTLE`.
    """
    return max(MATCH_SETTLE, float(discovered_in))


def replay(node, bag, topics, rate=1.0, loop=False, start=None, end=None, clock=False,
           remaps=None, should_stop=lambda: False, qos_depth=1000, wait=2.0) -> int:
    """Publish until the end (or ``should_stop()``); returns the number of messages sent.

    Before the first message, waits up to ``wait`` seconds for every topic to
    have a subscriber (DDS discovery takes a moment; a message published
    before a subscriber is matched is lost to it); at the end, waits for the
    subscribers to acknowledge what was sent.
    """
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock
    remaps = remaps or {}
    pubs = {t: node.create_publisher(message_class(bag.topics[t]), remaps.get(t, t),
                                     QoSProfile(depth=qos_depth)) for t in topics}
    clock_pub = node.create_publisher(Clock, "/clock", 10) if clock else None
    began = time.monotonic()
    deadline = began + wait
    while time.monotonic() < deadline and not should_stop() and \
            any(p.get_subscription_count() == 0 for p in pubs.values()):
        time.sleep(0.05)
    if any(p.get_subscription_count() > 0 for p in pubs.values()):
        # our writers see the readers; the readers learn of our writers in the same
        # exchange, later on a busy machine (a volatile reader drops what came before
        # that): as long again as our side took, and never less than MATCH_SETTLE
        time.sleep(settle_time(time.monotonic() - began))
    t_begin = bag.start_time + int((start or 0.0) * 1e9)
    t_stop = bag.start_time + int(end * 1e9) if end is not None else None
    sent = 0
    while True:
        wall0, first = None, None
        for topic, _, t_rec, raw in bag.messages(set(topics), t_begin, t_stop):
            if should_stop():
                break
            if first is None:
                first, wall0 = t_rec, time.monotonic()
            due = wall0 + (t_rec - first) / 1e9 / rate
            while True:
                lag = due - time.monotonic()
                if lag <= 0 or should_stop():
                    break
                time.sleep(min(lag, 0.05))
            if clock_pub is not None:
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(t_rec, 1_000_000_000)
                clock_pub.publish(msg)
            pubs[topic].publish(bytes(raw))
            sent += 1
        if not loop or should_stop():
            break
    for p in pubs.values():
        p.wait_for_all_acked(Duration(seconds=2.0))
    return sent


def replay_bag(path, topics=None, remaps=(), namespace=None, **options) -> tuple:
    """``twomr replay``: open the bag, publish it from a node of its own.

    Returns ``(sent, topics, signal, verified)``: ``signal`` is the name of the
    signal that stopped it (``"SIGINT"``, ``"SIGTERM"``), or None when it ran
    out; ``verified`` what the bag's checks said (a salvage: what it left out).

    ``remaps``: ``OLD:=NEW`` strings; ``options`` go to :func:`replay`.
    Ctrl-C / SIGTERM stop it cleanly.  Raises :class:`BagError` or ValueError
    (bad remap) before anything is published.
    """
    import os

    from ..system.plan import default_ros_env
    from .session import private_node, stop_signals
    remap = parse_remaps(remaps)
    bag, names = open_bag(path, topics, namespace)
    try:
        check_replay(bag, names, remap, options.get("start"))
    except ValueError:
        bag.close()
        raise
    os.environ.update(default_ros_env())
    stop = []
    try:
        with stop_signals(stop.append), private_node("twomr_replay") as (_, node):
            sent = replay(node, bag, names, remaps=remap, should_stop=lambda: bool(stop),
                          **options)
    finally:
        bag.close()
    return sent, sorted({remap.get(t, t) for t in names}), stop[0] if stop else None, \
        bag.verified.describe()
