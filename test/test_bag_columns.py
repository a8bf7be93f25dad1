"""The column reader of bags (bags/columns.py) against rosbags' deserializer.

Every message type the report reads, with header frame ids of every length 0-9 (the
strings move the doubles' 8-byte alignment), random numbers, serialized by rosbags'
own CDR serializer: the fast path reads exactly what the deserializer reads.  A
big-endian message goes through the fallback with the same result.
"""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from twomr_sim.bags import columns

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types


def _header(rng, n):
    stamp = T["builtin_interfaces/msg/Time"](sec=int(rng.integers(0, 2**31 - 1)),
                                             nanosec=int(rng.integers(0, 10**9)))
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id="f" * n)


def _v3(rng):
    return T["geometry_msgs/msg/Vector3"](*rng.normal(size=3).tolist())


def _twist(rng):
    return T["geometry_msgs/msg/Twist"](linear=_v3(rng), angular=_v3(rng))


def _message(kind, rng, n):
    if kind == "nav_msgs/msg/Odometry":
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](*rng.normal(size=3).tolist()),
            orientation=T["geometry_msgs/msg/Quaternion"](*q.tolist()))
        return T[kind](header=_header(rng, n), child_frame_id="c" * (9 - n),
                       pose=T["geometry_msgs/msg/PoseWithCovariance"](
                           pose=pose, covariance=rng.normal(size=36)),
                       twist=T["geometry_msgs/msg/TwistWithCovariance"](
                           twist=_twist(rng), covariance=rng.normal(size=36)))
    if kind == "geometry_msgs/msg/TwistStamped":
        return T[kind](header=_header(rng, n), twist=_twist(rng))
    if kind == "geometry_msgs/msg/AccelStamped":
        return T[kind](header=_header(rng, n), accel=T["geometry_msgs/msg/Accel"](
            linear=_v3(rng), angular=_v3(rng)))
    if kind == "geometry_msgs/msg/Vector3Stamped":
        return T[kind](header=_header(rng, n), vector=_v3(rng))
    if kind == "geometry_msgs/msg/Twist":
        return _twist(rng)
    dims = [T["std_msgs/msg/MultiArrayDimension"](label="w" * k, size=3, stride=3)
            for k in range(n % 3)]
    return T[kind](layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=n),
                   data=rng.normal(size=3 if n != 4 else 2))


@pytest.mark.parametrize("kind", list(columns.FIELDS))
def test_the_fast_path_reads_what_the_deserializer_reads(kind):
    rng = np.random.default_rng(len(kind))
    for n in range(10):
        msg = _message(kind, rng, n)
        for little in (True, False):
            raw = STORE.serialize_cdr(msg, kind, little_endian=little)
            got = columns.fields(raw, kind, STORE.deserialize_cdr)
            want = columns._slow(STORE.deserialize_cdr(raw, kind), kind)
            assert got == want, (kind, n, little)
            if little:
                assert columns._fast(raw, kind) == want     # not by the fallback
            else:
                assert columns._fast(raw, kind) is None     # big endian: the fallback


def test_a_short_buffer_without_a_fallback_is_refused():
    raw = STORE.serialize_cdr(_message("nav_msgs/msg/Odometry", np.random.default_rng(0), 3),
                              "nav_msgs/msg/Odometry")
    with pytest.raises(ValueError, match="cannot read a nav_msgs/msg/Odometry"):
        columns.fields(raw[:60], "nav_msgs/msg/Odometry")


def test_a_stamp_join_keeps_the_last_message_of_a_stamp():
    col = {"stamp": np.array([5, 3, 5, 9]), "rec": np.arange(4),
           "vals": np.array([[1.0], [2.0], [3.0], [4.0]])}
    stamps, rows = columns.last_per_stamp(col)
    assert stamps.tolist() == [3, 5, 9] and rows.tolist() == [1, 2, 3]
    found, vals = columns.join(np.array([1, 3, 5, 7, 9, 11]), col)
    assert found.tolist() == [False, True, True, False, True, False]
    assert vals[:, 0].tolist() == [2.0, 3.0, 4.0]
