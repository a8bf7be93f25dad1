"""Read the numbers of a run from a bag column by column: no message objects kept.

Pure module (numpy, the standard library).  :func:`twomr_sim.bags.reader.load_messages`
deserializes every message into a rosbags object (about 2 KB each in memory
and tens of microseconds to build), which made a 15-minute real-time bag cost
2.1 GB and a minute.  A run needs a few numbers per message: its header stamp,
a pose, a twist, three floats.  Here those are read straight from the CDR
bytes at the offsets the message definitions fix, for a whole block of
messages at once (:func:`fields_block`: numpy gathers; the strings' lengths
move the offsets, so those are read first, row by row in the same gathers).
A block comes from an mcap chunk as it lies on disk (decompressed if it is)
(:mod:`twomr_sim.bags.mcap_blocks`) or, for every other bag, from the
messages rosbags yields, joined.  A message the fast path cannot read
(big-endian CDR, a short buffer, more than eight array dimensions) goes
through the full deserializer instead (:func:`_slow`), so the result never
depends on which path read it; ``test_bag_columns.py`` holds both paths
equal on every alignment the strings can cause, and both block sources equal
on recorded bags.
"""

from __future__ import annotations

import math

import numpy as np

from .mcap_blocks import Unsupported, gather

__all__ = ["MAX_WHEELS", "ODOM_FIELDS", "FIELDS", "fields_block", "join", "joined",
           "last_per_stamp", "load_columns", "read_blocks"]

#: Numbers read per odometry message: position, orientation quaternion, twist.
ODOM_FIELDS = ("x", "y", "qx", "qy", "qz", "qw", "vx", "vy", "w")
#: Numbers read per message of each type (after the stamp, when it has a header).
FIELDS = {"nav_msgs/msg/Odometry": ODOM_FIELDS,
          "geometry_msgs/msg/TwistStamped": ("vx", "vy", "w"),
          "geometry_msgs/msg/AccelStamped": ("ax", "ay", "aw"),
          "geometry_msgs/msg/Vector3Stamped": ("x", "y", "z"),
          "geometry_msgs/msg/Twist": ("vx", "vy", "w"),
          "std_msgs/msg/Float64MultiArray": ("u1", "u2", "u3"),
          # the stamped voltages of N != 3 wheels (effort), NaN after the N-th
          "sensor_msgs/msg/JointState": tuple(f"u{i + 1}" for i in range(8))}

#: Most wheels whose stamped voltages (JointState effort) a bag's columns hold [-].
MAX_WHEELS = 8
_JOINTS = "sensor_msgs/msg/JointState"

#: Row states of :func:`fields_block`.
READ, SKIP, FALLBACK = 1, 0, -1
_MAX_DIMS = 8           # MultiArrayDimension entries read by the fast path
_MAX_NAMES = 64         # JointState names (and positions, velocities) read by the fast path
_BLOCK = 8192           # messages joined into one block on the generic path


def _align(off: np.ndarray, n: int) -> np.ndarray:
    return off + (-off % n)


class _Rows:
    """Gathers from one byte buffer at per-row offsets, marking rows that overrun."""

    def __init__(self, buf: np.ndarray, start: np.ndarray, end: np.ndarray):
        self.buf, self.end = buf, end
        self.p = start + 4                    # CDR offsets count from after the encapsulation
        self.ok = end - start >= 4
        if len(buf) < 2:                      # nothing to read: every row falls back
            self.ok[:] = False
            self.buf = buf = np.zeros(64, np.uint8)
        at = np.where(self.ok, start, 0)
        second = buf[at + 1]
        self.ok &= (buf[at] == 0) & ((second == 1) | (second == 3))  # little-endian CDR

    def take(self, off: np.ndarray, dtype: str, count: int = 1) -> np.ndarray:
        """``count`` numbers of ``dtype`` at payload offset ``off`` per row, shape (n, count)."""
        self.ok &= (off >= 0) & (self.p + off + np.dtype(dtype).itemsize * count <= self.end)
        return gather(self.buf, np.where(self.ok, self.p + off, 0), dtype, count)

    def string_end(self, off: np.ndarray) -> np.ndarray:
        """Offset after the CDR string at ``off`` (uint32 length with its NUL, then bytes)."""
        n = self.take(off, "<u4")[:, 0].astype(np.int64)
        return np.where(self.ok, off + 4 + n, off)

    def header(self) -> tuple:
        """``(stamp [ns], offset after frame_id)`` of a std_msgs/Header at the payload's start."""
        zero = np.zeros(len(self.p), np.int64)
        sec = self.take(zero, "<i4")[:, 0].astype(np.int64)
        nsec = self.take(zero + 4, "<u4")[:, 0].astype(np.int64)
        return sec * 1_000_000_000 + nsec, self.string_end(zero + 8)


def fields_block(buf: np.ndarray, start: np.ndarray, end: np.ndarray, msgtype: str) -> tuple:
    """Read the :data:`FIELDS` of messages ``buf[start[i]:end[i]]`` (CDR) at once.

    ``buf``: uint8 array; ``start``/``end``: int64 arrays.  Returns ``(stamp,
    vals, state)``: ``stamp`` [ns] per row (None for types without a header),
    ``vals`` of shape (n, len(FIELDS[msgtype])), ``state`` per row
    :data:`READ`, :data:`SKIP` (a Float64MultiArray that is not three
    voltages) or :data:`FALLBACK` (bytes this path cannot read: deserialize).
    """
    r = _Rows(buf, np.asarray(start, np.int64), np.asarray(end, np.int64))
    n = len(r.p)
    zero = np.zeros(n, np.int64)
    stamp, skip = None, np.zeros(n, bool)
    if msgtype == "nav_msgs/msg/Odometry":
        stamp, off = r.header()
        off = _align(r.string_end(_align(off, 4)), 8)          # child_frame_id, then doubles
        pose = r.take(off, "<f8", 7)
        twist = r.take(off + 56 + 288, "<f8", 6)              # after 36 covariances
        vals = np.concatenate([pose[:, [0, 1, 3, 4, 5, 6]], twist[:, [0, 1, 5]]], axis=1)
    elif msgtype in ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/AccelStamped"):
        stamp, off = r.header()
        vals = r.take(_align(off, 8), "<f8", 6)[:, [0, 1, 5]]
    elif msgtype == "geometry_msgs/msg/Vector3Stamped":
        stamp, off = r.header()
        vals = r.take(_align(off, 8), "<f8", 3)
    elif msgtype == "geometry_msgs/msg/Twist":
        vals = r.take(zero, "<f8", 6)[:, [0, 1, 5]]
    elif msgtype == "std_msgs/msg/Float64MultiArray":
        dims = r.take(zero, "<u4")[:, 0].astype(np.int64)
        r.ok &= dims <= _MAX_DIMS
        off = zero + 4
        for d in range(int(dims[r.ok].max(initial=0))):       # label, size, stride
            more = r.ok & (dims > d)
            off = np.where(more, _align(r.string_end(off), 4) + 8, off)
        count = r.take(off + 4, "<u4")[:, 0]                 # after data_offset: the length
        skip = r.ok & (count != 3)                             # not three wheels: no command
        r.ok &= ~skip
        vals = r.take(_align(off + 8, 8), "<f8", 3)
        r.ok |= skip                                           # a skip is read, not failed
    elif msgtype == "sensor_msgs/msg/JointState":     # N wheels' voltages: the effort
        stamp, off = r.header()
        off = _align(off, 4)
        names = r.take(off, "<u4")[:, 0].astype(np.int64)
        r.ok &= names <= _MAX_NAMES
        off = off + 4
        for d in range(int(names[r.ok].max(initial=0))):        # name: N strings
            off = np.where(r.ok & (names > d), _align(r.string_end(off), 4), off)
        for _ in ("position", "velocity"):                       # float64[]: skipped
            off = _align(off, 4)
            count = r.take(off, "<u4")[:, 0].astype(np.int64)
            r.ok &= count <= _MAX_NAMES
            off = np.where(count > 0, _align(off + 4, 8) + 8 * count, off + 4)
        off = _align(off, 4)
        count = r.take(off, "<u4")[:, 0].astype(np.int64)
        skip = r.ok & ((count < 3) | (count > MAX_WHEELS))        # not N wheels' voltages
        r.ok &= ~skip
        first = _align(off + 4, 8)
        vals = np.full((len(start), MAX_WHEELS), np.nan)
        for j in range(MAX_WHEELS):
            has = r.ok & (count > j)
            v = r.take(np.where(has, first + 8 * j, 0), "<f8")[:, 0]
            vals[:, j] = np.where(has, v, np.nan)
        r.ok |= skip
    else:
        raise ValueError(f"no columns for message type {msgtype!r}")
    state = np.where(r.ok, np.where(skip, SKIP, READ), FALLBACK).astype(np.int8)
    if stamp is not None:
        stamp = np.where(r.ok, stamp, 0)
    return stamp, np.where(r.ok[:, None], vals, 0.0 if msgtype != _JOINTS else np.nan), state


def _slow(msg, msgtype: str):
    """Return ``(stamp or None, numbers or None)`` of a deserialized message (the fallback)."""
    stamp = None
    if hasattr(msg, "header"):
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if msgtype == "nav_msgs/msg/Odometry":
        p, q, t = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        return stamp, (p.x, p.y, q.x, q.y, q.z, q.w, t.linear.x, t.linear.y, t.angular.z)
    if msgtype == "geometry_msgs/msg/TwistStamped":
        t = msg.twist
        return stamp, (t.linear.x, t.linear.y, t.angular.z)
    if msgtype == "geometry_msgs/msg/AccelStamped":
        a = msg.accel
        return stamp, (a.linear.x, a.linear.y, a.angular.z)
    if msgtype == "geometry_msgs/msg/Vector3Stamped":
        return stamp, (msg.vector.x, msg.vector.y, msg.vector.z)
    if msgtype == "geometry_msgs/msg/Twist":
        return None, (msg.linear.x, msg.linear.y, msg.angular.z)
    if msgtype == "std_msgs/msg/Float64MultiArray":
        return None, (tuple(float(v) for v in msg.data) if len(msg.data) == 3 else None)
    if msgtype == "sensor_msgs/msg/JointState":
        u = [float(v) for v in msg.effort]
        if not 3 <= len(u) <= MAX_WHEELS:
            return stamp, None
        return stamp, tuple(u) + (math.nan,) * (MAX_WHEELS - len(u))
    raise ValueError(f"no columns for message type {msgtype!r}")


class _Column:
    """Stamps (or record times), record times and numbers of one topic, block by block."""

    def __init__(self, width: int):
        self.width, self.parts = width, []

    def add(self, stamp: np.ndarray, rec: np.ndarray, vals: np.ndarray) -> None:
        if len(rec):
            self.parts.append((stamp, rec, vals))

    def arrays(self) -> dict:
        """Return the columns in the bag's order: by record time, ties in file order."""
        if not self.parts:
            return {"stamp": np.zeros(0, np.int64), "rec": np.zeros(0, np.int64),
                    "vals": np.zeros((0, self.width))}
        stamp, rec, vals = (np.concatenate(c) for c in zip(*self.parts))
        self.parts = []
        if (np.diff(rec) < 0).any():
            order = np.argsort(rec, kind="stable")
            stamp, rec, vals = stamp[order], rec[order], vals[order]
        return {"stamp": stamp.astype(np.int64, copy=False),
                "rec": rec.astype(np.int64, copy=False),
                "vals": np.ascontiguousarray(vals, dtype=float)}


def last_per_stamp(col: dict) -> tuple:
    """Return ``(stamps, rows)``: each stamp once, sorted, with the row of its last message.

    A dict keyed by stamp keeps the last message of a stamp; so does this.
    """
    s = col["stamp"]
    order = np.argsort(s, kind="stable")
    ss = s[order]
    last = np.ones(len(ss), bool)
    last[:-1] = ss[1:] != ss[:-1]
    return ss[last], order[last]


def join(stamps: np.ndarray, col: dict) -> tuple:
    """Return ``(found, values)``: ``col``'s numbers on the rows ``stamps`` (a stamp join)."""
    own, rows = last_per_stamp(col)
    pos = np.searchsorted(own, stamps)
    pos_c = np.minimum(pos, max(len(own) - 1, 0))
    found = (pos < len(own)) & (own[pos_c] == stamps) if len(own) else \
        np.zeros(len(stamps), bool)
    return found, col["vals"][rows[pos_c[found]]] if len(own) else col["vals"][:0]


def joined(messages, size: int = _BLOCK):
    """Turn ``(topic, type, t, raw)`` messages into blocks of up to ``size`` per topic.

    Yields ``(topic, msgtype, buf, log_time, start, end)`` as
    :func:`twomr_sim.bags.mcap_blocks.blocks` does, each block's messages in
    the order they came.
    """
    pending = {}
    for topic, msgtype, t, raw in messages:
        got = pending.setdefault(topic, (msgtype, [], []))
        got[1].append(t)
        got[2].append(bytes(raw))
        if len(got[1]) >= size:
            yield _block(topic, *pending.pop(topic))
    for topic, got in pending.items():
        yield _block(topic, *got)


def _block(topic, msgtype, times, raws) -> tuple:
    lens = np.array([len(r) for r in raws], np.int64)
    ends = np.cumsum(lens)
    return (topic, msgtype, np.frombuffer(b"".join(raws), np.uint8), np.array(times, np.int64),
            ends - lens, ends)


def read_blocks(source, wanted: dict, deserialize, first=()) -> tuple:
    """Read blocks ``(topic, msgtype, buf, log_time, start, end)`` into columns.

    Returns ``({topic: {"stamp", "rec", "vals"}}, {topic: (t, raw)})``: the
    columns of the topics of ``wanted`` (``{topic: type}``) that have
    :data:`FIELDS` (``stamp`` is the header stamp, or the record time for
    types without a header), and for each topic of ``first`` the CDR bytes of
    its earliest message.  ``deserialize(raw, msgtype)`` reads the messages
    the fast path cannot (it may return None for an unreadable one).
    """
    cols = {t: _Column(len(FIELDS[typ])) for t, typ in wanted.items() if typ in FIELDS}
    firsts = {}
    for topic, msgtype, buf, rec, start, end in source:
        col = cols.get(topic)
        if col is None:
            if topic in first and len(rec):
                i = int(np.argmin(rec))
                if topic not in firsts or rec[i] < firsts[topic][0]:
                    firsts[topic] = (int(rec[i]), bytes(buf[start[i]:end[i]]))
            continue
        stamp, vals, state = fields_block(buf, start, end, msgtype)
        stamp = rec.copy() if stamp is None else stamp
        for i in np.flatnonzero(state == FALLBACK):
            msg = deserialize(bytes(buf[start[i]:end[i]]), msgtype)
            s, v = _slow(msg, msgtype) if msg is not None else (None, None)
            state[i] = SKIP if v is None else READ
            if v is not None:
                vals[i] = v
                stamp[i] = rec[i] if s is None else s
        keep = state == READ
        col.add(stamp[keep], rec[keep], vals[keep])
    return {t: c.arrays() for t, c in cols.items()}, firsts


def load_columns(bag, wanted: dict, deserialize, first=()) -> tuple:
    """Read the topics of ``wanted`` (``{topic: type}``) from ``bag`` as columns.

    ``bag``: a :class:`twomr_sim.bags.bag_source.BagSource`; its mcap chunks
    (compressed or not) are read as blocks (``bag.chunk_blocks``), anything else
    message by message and joined.  Returns what :func:`read_blocks` returns.
    """
    chunk_blocks = getattr(bag, "chunk_blocks", None)
    if chunk_blocks is not None:
        try:
            return read_blocks(chunk_blocks(set(wanted)), wanted, deserialize, first)
        except Unsupported:
            pass                      # read it through rosbags, from the start
    return read_blocks(joined(bag.messages(set(wanted))), wanted, deserialize, first)
