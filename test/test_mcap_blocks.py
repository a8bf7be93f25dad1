"""The mcap chunk reader (bags/mcap_blocks.py) against rosbags' own message reader.

A bag of several chunks, written by rosbags, with header frame ids of every
length, record times out of order and repeated, voltage arrays of two values
among three, and a status topic: its columns read chunk by chunk equal those
read from rosbags' messages, bit for bit, and so does the same file without
its message indexes (every record then walked).  A damaged chunk is an
error, a file that is not mcap is left to rosbags.
"""

import struct
import zlib

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from twomr_sim.bags import columns, mcap_blocks
from twomr_sim.bags.bag_source import BagSource
from twomr_sim.bags.reader import deserialize

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
WANTED = {"/odom": "nav_msgs/msg/Odometry", "/cmd": "geometry_msgs/msg/Twist",
          "/u": "std_msgs/msg/Float64MultiArray",
          "/status": "diagnostic_msgs/msg/DiagnosticArray"}
N = 3000          # steps; about 3 MB of messages: four 1-MiB chunks


def _odom(rng, k):
    stamp = T["builtin_interfaces/msg/Time"](sec=k // 7, nanosec=(k % 7) * 1000)  # repeats
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](*rng.normal(size=3).tolist()),
        orientation=T["geometry_msgs/msg/Quaternion"](*rng.normal(size=4).tolist()))
    v3 = T["geometry_msgs/msg/Vector3"]
    twist = T["geometry_msgs/msg/Twist"](linear=v3(*rng.normal(size=3).tolist()),
                                         angular=v3(*rng.normal(size=3).tolist()))
    return T["nav_msgs/msg/Odometry"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="o" * (k % 10)),
        child_frame_id="b" * (k % 3),
        pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist,
                                                         covariance=np.zeros(36)))


def _status(k):
    kv = T["diagnostic_msgs/msg/KeyValue"](key="controller", value=f"law{k}")
    st = T["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name="c", message="",
                                                   hardware_id="", values=[kv])
    return T["diagnostic_msgs/msg/DiagnosticArray"](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](
            sec=0, nanosec=0), frame_id=""), status=[st])


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("mcap") / "bag"
    rng = np.random.default_rng(3)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conn = {t: w.add_connection(t, typ, typestore=STORE) for t, typ in WANTED.items()}
        for k in range(N):
            t = 10_000 + k * 1000 + (-1500 if k % 13 == 0 else 0)   # some out of order
            t = t - 1000 if k % 17 == 0 else t                      # some repeated
            w.write(conn["/odom"], t, STORE.serialize_cdr(_odom(rng, k),
                                                          WANTED["/odom"]))
            tw = T["geometry_msgs/msg/Twist"](
                linear=T["geometry_msgs/msg/Vector3"](*rng.normal(size=3).tolist()),
                angular=T["geometry_msgs/msg/Vector3"](*rng.normal(size=3).tolist()))
            w.write(conn["/cmd"], t + 1, STORE.serialize_cdr(tw, WANTED["/cmd"]))
            arr = T["std_msgs/msg/Float64MultiArray"](
                layout=T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
                data=rng.normal(size=2 if k % 3 == 0 else 3))
            w.write(conn["/u"], t + 2, STORE.serialize_cdr(arr, WANTED["/u"]))
            if k % 50 == 7:
                w.write(conn["/status"], 10**9 - k, STORE.serialize_cdr(
                    _status(k), WANTED["/status"]))     # the last written is the earliest
    return path


def _read(source, src):
    def read(raw, typ):
        return deserialize(src.decode, raw, typ)
    return columns.read_blocks(source, WANTED, read, first={"/status"})


def _equal(a, b):
    assert set(a[0]) == set(b[0]) == {"/odom", "/cmd", "/u"}
    for topic in a[0]:
        for key in ("stamp", "rec", "vals"):
            x, y = a[0][topic][key], b[0][topic][key]
            assert x.dtype == y.dtype and x.shape == y.shape, (topic, key)
            assert np.array_equal(x, y), (topic, key)
    assert a[1] == b[1]


def _chunk_records(path):
    data = next(path.glob("*.mcap")).read_bytes()
    off, out = 8, []
    while off < len(data):
        op, n = struct.unpack_from("<BQ", data, off)
        out.append((op, off, 9 + n))
        off += 9 + n
        if op == 0x0F:
            break
    return data, out, off


def test_chunks_read_as_blocks_equal_rosbags_messages(bag):
    src = BagSource(bag)
    try:
        fast = columns.load_columns(src, WANTED, lambda r, t: deserialize(src.decode, r, t),
                                    first={"/status"})
        slow = _read(columns.joined(src.messages(set(WANTED)), size=500), src)
    finally:
        src.close()
    _, recs, _ = _chunk_records(bag)
    assert sum(op == 0x06 for op, _, _ in recs) >= 3        # several chunks were read
    _equal(fast, slow)
    assert len(fast[0]["/odom"]["rec"]) == N and len(fast[0]["/u"]["rec"]) == N - N // 3
    assert (np.diff(fast[0]["/odom"]["rec"]) >= 0).all()   # in record-time order
    assert fast[1]["/status"][0] == 10**9 - (N - 1 - (N - 1 - 7) % 50)


def test_a_file_without_message_indexes_is_walked_record_by_record(bag, tmp_path):
    data, recs, end = _chunk_records(bag)
    kept = b"".join(data[o:o + n] for op, o, n in recs if op != 0x07)
    stripped = tmp_path / "stripped.mcap"
    stripped.write_bytes(data[:8] + kept + data[end:])
    src = BagSource(bag)
    try:
        want = _read(columns.joined(src.messages(set(WANTED))), src)
        got = _read(mcap_blocks.blocks([stripped], set(WANTED)), src)
    finally:
        src.close()
    _equal(got, want)


def test_a_damaged_chunk_is_an_error_and_a_foreign_file_is_left_to_rosbags(bag, tmp_path):
    data, recs, _ = _chunk_records(bag)
    op, off, n = next(r for r in recs if r[0] == 0x06)
    # rosbags writes no CRC (0): give the first chunk its right one, then damage it
    fixed = bytearray(data)
    struct.pack_into("<I", fixed, off + 9 + 24, zlib.crc32(data[off + 9 + 40:off + n]))
    good = tmp_path / "crc.mcap"
    good.write_bytes(bytes(fixed))
    assert sum(len(b[3]) for b in mcap_blocks.blocks([good], set(WANTED))) == 3 * N + N // 50
    fixed[off + n - 100] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(fixed))
    with pytest.raises(ValueError, match="CRC"):
        list(mcap_blocks.blocks([bad], set(WANTED)))
    other = tmp_path / "other.db3"
    other.write_bytes(b"SQLite format 3\x00" + bytes(100))
    with pytest.raises(mcap_blocks.Unsupported):
        list(mcap_blocks.blocks([other], set(WANTED)))


def test_a_bag_the_chunk_reader_refuses_is_read_through_its_messages(bag):
    src = BagSource(bag)

    class Refusing:
        decode = src.decode

        def chunk_blocks(self, wanted):
            raise mcap_blocks.Unsupported("for the test")

        def messages(self, wanted):
            return src.messages(wanted)
    try:
        got = columns.load_columns(Refusing(), WANTED,
                                   lambda r, t: deserialize(src.decode, r, t),
                                   first={"/status"})
        want = _read(columns.joined(src.messages(set(WANTED))), src)
    finally:
        src.close()
    _equal(got, want)
