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
    if kind == "sensor_msgs/msg/JointState":        # N wheels' voltages (2 and 9: not)
        wheels = (2, 3, 4, 5, 8, 9)[n % 6]
        return T[kind](header=_header(rng, n), name=["j" * (k + n % 4) for k in range(wheels)],
                       position=rng.normal(size=n % 3), velocity=rng.normal(size=(n + 1) % 4),
                       effort=rng.normal(size=wheels))
    dims = [T["std_msgs/msg/MultiArrayDimension"](label="w" * k, size=3, stride=3)
            for k in range(n % 3)]
    return T[kind](layout=T["std_msgs/msg/MultiArrayLayout"](dim=dims, data_offset=n),
                   data=rng.normal(size=3 if n != 4 else 2))


def _pack(raws, rng):
    """One buffer with the messages at random gaps: ``(buf, start, end)``."""
    parts, start, end, at = [], [], [], 0
    for raw in raws:
        gap = bytes(rng.integers(0, 256, int(rng.integers(0, 9)), dtype=np.uint8))
        parts += [gap, raw]
        start.append(at + len(gap))
        at += len(gap) + len(raw)
        end.append(at)
    return np.frombuffer(b"".join(parts), np.uint8), np.array(start), np.array(end)


@pytest.mark.parametrize("kind", list(columns.FIELDS))
def test_the_fast_path_reads_what_the_deserializer_reads(kind):
    rng = np.random.default_rng(len(kind))
    msgs = [_message(kind, rng, n) for n in range(10) for _ in range(3)]
    for little in (True, False):
        raws = [STORE.serialize_cdr(m, kind, little_endian=little) for m in msgs]
        buf, start, end = _pack(raws, rng)
        stamp, vals, state = columns.fields_block(buf, start, end, kind)
        for i, raw in enumerate(raws):
            want_stamp, want = columns._slow(STORE.deserialize_cdr(raw, kind), kind)
            if not little:
                assert state[i] == columns.FALLBACK, (kind, i)     # big endian: the fallback
                continue
            if want is None:                                      # not three voltages
                assert state[i] == columns.SKIP, (kind, i)
                continue
            assert state[i] == columns.READ, (kind, i)             # not by the fallback
            assert np.array_equal(vals[i], want, equal_nan=True), (kind, i)  # NaN: no wheel
            assert (stamp is None) == (want_stamp is None)
            assert stamp is None or stamp[i] == want_stamp
        # and the reader of blocks gives the same columns whichever path read a row
        cols, _ = columns.read_blocks([("/t", kind, buf, np.arange(len(raws)), start, end)],
                                      {"/t": kind}, STORE.deserialize_cdr)
        rows = [columns._slow(STORE.deserialize_cdr(r, kind), kind) for r in raws]
        kept = [(i, s, v) for i, (s, v) in enumerate(rows) if v is not None]
        assert np.array_equal(cols["/t"]["vals"], np.array([v for _, _, v in kept]).reshape(
            len(kept), -1), equal_nan=True)
        assert cols["/t"]["stamp"].tolist() == [i if s is None else s for i, s, _ in kept]


@pytest.mark.parametrize("kind", list(columns.FIELDS))
def test_short_or_foreign_bytes_go_to_the_fallback(kind):
    rng = np.random.default_rng(7)
    raw = STORE.serialize_cdr(_message(kind, rng, 3), kind)
    cuts = list(range(0, len(raw), 5))
    buf = np.frombuffer(raw, np.uint8)
    stamp, vals, state = columns.fields_block(buf, np.zeros(len(cuts), np.int64),
                                              np.array(cuts), kind)
    full = columns.fields_block(buf, np.array([0]), np.array([len(raw)]), kind)
    # a cut either loses bytes the numbers need (the fallback), or only what
    # follows them (a Float64MultiArray's padding, an odometry's covariance)
    read = state == columns.READ
    assert (state[~read] == columns.FALLBACK).all() and not read[:4].any()
    assert (vals[read] == full[1][0]).all()
    assert stamp is None or (stamp[read] == full[0][0]).all()
    empty = columns.fields_block(np.zeros(0, np.uint8), np.zeros(2, np.int64),
                                 np.zeros(2, np.int64), kind)[2]
    assert (empty == columns.FALLBACK).all()                  # empty messages
    junk = np.frombuffer(bytes([0, 1, 0, 0]) + b"\xff" * 60, np.uint8)   # huge string lengths
    _, _, state = columns.fields_block(junk, np.array([0]), np.array([len(junk)]), kind)
    assert state[0] in (columns.FALLBACK, columns.READ)


def test_a_stamp_join_keeps_the_last_message_of_a_stamp():
    col = {"stamp": np.array([5, 3, 5, 9]), "rec": np.arange(4),
           "vals": np.array([[1.0], [2.0], [3.0], [4.0]])}
    stamps, rows = columns.last_per_stamp(col)
    assert stamps.tolist() == [3, 5, 9] and rows.tolist() == [1, 2, 3]
    found, vals = columns.join(np.array([1, 3, 5, 7, 9, 11]), col)
    assert found.tolist() == [False, True, True, False, True, False]
    assert vals[:, 0].tolist() == [2.0, 3.0, 4.0]


def test_a_run_ends_at_its_last_reference_sample():
    # odometry recorded while the nodes stop is not part of the run: the ideal path of
    # those rows would go on along the profile while nothing commands the base
    from twomr_sim.bags.bag_report import until_reference_ends
    nan = float("nan")
    run = {"t": np.arange(6) * 0.1, "x": np.arange(6.0),
           "vx_d": np.array([nan, 0.1, 0.1, 0.1, nan, nan])}
    cut_run, cut = until_reference_ends(run)
    assert cut == 2 and list(cut_run["x"]) == [0.0, 1.0, 2.0, 3.0]
    for vx_d in (np.full(6, nan), np.full(6, 0.1)):   # no reference column; one to the end
        whole = dict(run, vx_d=vx_d)
        kept, cut = until_reference_ends(whole)
        assert kept is whole and cut == 0
