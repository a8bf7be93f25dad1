"""Read the numbers of a run from a bag column by column: no message objects kept.

Pure module (numpy, the standard library).  :func:`twomr_sim.bags.reader.load_messages`
deserializes every message into a rosbags object (about 2 KB each in memory
and tens of microseconds to build), which made a 15-minute real-time bag cost
2.1 GB and a minute.  A run needs a few numbers per message: its header stamp,
a pose, a twist, three floats.  Here those are read straight from the CDR
bytes at the offsets the message definitions fix (the strings' lengths move
them, so those are read first), into ``array`` columns of 8 bytes per number;
:func:`load_columns` returns them as numpy arrays.  A message the fast path
cannot read (big-endian CDR, a short buffer) goes through the full
deserializer instead, so the result never depends on which path read it;
``test_bag_columns.py`` holds both paths equal on every alignment the
strings can cause.
"""

from __future__ import annotations

import struct
from array import array

import numpy as np

__all__ = ["ODOM_FIELDS", "FIELDS", "fields", "join", "last_per_stamp", "load_columns"]

_LE = (b"\x00\x01", b"\x00\x03")       # plain CDR / PL-CDR, little endian
_U32 = struct.Struct("<I")
_HEAD = struct.Struct("<iI")
_D3 = struct.Struct("<3d")
_D6 = struct.Struct("<6d")
_D7 = struct.Struct("<7d")

#: Numbers read per odometry message: position, orientation quaternion, twist.
ODOM_FIELDS = ("x", "y", "qx", "qy", "qz", "qw", "vx", "vy", "w")
#: Numbers read per message of each type (after the stamp, when it has a header).
FIELDS = {"nav_msgs/msg/Odometry": ODOM_FIELDS,
          "geometry_msgs/msg/TwistStamped": ("vx", "vy", "w"),
          "geometry_msgs/msg/AccelStamped": ("ax", "ay", "aw"),
          "geometry_msgs/msg/Vector3Stamped": ("x", "y", "z"),
          "geometry_msgs/msg/Twist": ("vx", "vy", "w"),
          "std_msgs/msg/Float64MultiArray": ("u1", "u2", "u3")}


def _align(off: int, n: int) -> int:
    return off + (-off % n)


def _string_end(buf, off: int) -> int:
    """Offset after the CDR string at ``off`` (uint32 length with its NUL, then bytes)."""
    (n,) = _U32.unpack_from(buf, off)
    return off + 4 + n


def _header(buf) -> tuple:
    """``(stamp [ns], offset after frame_id)`` of a std_msgs/Header at the payload's start."""
    sec, nsec = _HEAD.unpack_from(buf, 0)
    return sec * 1_000_000_000 + nsec, _string_end(buf, 8)


def _fast(raw, msgtype: str):
    """``(stamp or None, numbers)`` from little-endian CDR, or None when it cannot."""
    if bytes(raw[:2]) not in _LE:
        return None
    buf = memoryview(raw)[4:]                 # offsets count from after the encapsulation
    if msgtype == "nav_msgs/msg/Odometry":
        stamp, off = _header(buf)
        off = _align(_string_end(buf, _align(off, 4)), 8)     # child_frame_id, then doubles
        x, y, _z, qx, qy, qz, qw = _D7.unpack_from(buf, off)
        vx, vy, _vz, _wx, _wy, w = _D6.unpack_from(buf, off + 56 + 288)   # after 36 covariances
        return stamp, (x, y, qx, qy, qz, qw, vx, vy, w)
    if msgtype in ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/AccelStamped"):
        stamp, off = _header(buf)
        a, b, _c, _d, _e, f = _D6.unpack_from(buf, _align(off, 8))
        return stamp, (a, b, f)
    if msgtype == "geometry_msgs/msg/Vector3Stamped":
        stamp, off = _header(buf)
        return stamp, _D3.unpack_from(buf, _align(off, 8))
    if msgtype == "geometry_msgs/msg/Twist":
        a, b, _c, _d, _e, f = _D6.unpack_from(buf, 0)
        return None, (a, b, f)
    if msgtype == "std_msgs/msg/Float64MultiArray":
        (dims,) = _U32.unpack_from(buf, 0)
        off = 4
        for _ in range(dims):                 # label, size, stride
            off = _align(_string_end(buf, off), 4) + 8
        (n,) = _U32.unpack_from(buf, off + 4)  # after data_offset: the data's length
        if n != 3:
            return None, None                 # not three wheels: not a voltage command
        return None, _D3.unpack_from(buf, _align(off + 8, 8))
    return None


def _slow(msg, msgtype: str):
    """Return the same numbers from a deserialized message (the fallback; the tests' truth)."""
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
    raise ValueError(f"no columns for message type {msgtype!r}")


def fields(raw, msgtype: str, deserialize=None):
    """Return ``(stamp [ns] or None, numbers or None)`` of one message's CDR bytes.

    ``numbers`` as :data:`FIELDS` names them (None: a Float64MultiArray that is
    not three voltages).  ``deserialize(raw, msgtype)`` is the fallback for
    bytes the fast path cannot read; without it such a message is a ValueError.
    """
    try:
        got = _fast(raw, msgtype)
    except struct.error:
        got = None
    if got is not None:
        return got
    if deserialize is None:
        raise ValueError(f"cannot read a {msgtype} from {len(raw)} bytes of CDR")
    msg = deserialize(raw, msgtype)
    if msg is None:
        return None, None
    return _slow(msg, msgtype)


class _Column:
    """Stamps (or record times), record times and numbers of one topic, 8 bytes each."""

    def __init__(self, width: int):
        self.width = width
        self.stamp, self.rec, self.vals = array("q"), array("q"), array("d")

    def add(self, stamp: int, rec: int, vals) -> None:
        self.stamp.append(stamp)
        self.rec.append(rec)
        self.vals.extend(vals)

    def arrays(self) -> dict:
        return {"stamp": np.frombuffer(self.stamp, dtype=np.int64).copy(),
                "rec": np.frombuffer(self.rec, dtype=np.int64).copy(),
                "vals": np.frombuffer(self.vals, dtype=float).reshape(-1, self.width).copy()}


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


def load_columns(bag, wanted: dict, deserialize, on_other=None) -> dict:
    """Read the topics of ``wanted`` (``{topic: type}``) from ``bag``'s messages as columns.

    ``bag``: a :class:`twomr_sim.bags.reader.BagSource`.  Returns ``{topic:
    {"stamp", "rec", "vals"}}`` in the bag's order (``stamp`` is the header
    stamp, or the record time for types without a header).  ``on_other(topic,
    type, t, raw)`` gets
    the messages of types without columns (a controller's ``~/status``).
    """
    cols = {t: _Column(len(FIELDS[typ])) for t, typ in wanted.items() if typ in FIELDS}
    for topic, msgtype, t_rec, raw in bag.messages(set(wanted)):
        col = cols.get(topic)
        if col is None:
            if on_other is not None:
                on_other(topic, msgtype, t_rec, raw)
            continue
        stamp, vals = fields(raw, msgtype, deserialize)
        if vals is None:
            continue
        col.add(t_rec if stamp is None else stamp, t_rec, vals)
    return {t: c.arrays() for t, c in cols.items()}
