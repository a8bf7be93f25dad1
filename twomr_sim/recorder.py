"""Record topics to a rosbag2 bag (format 9, mcap or sqlite3) with ``rosbags``.

Messages are taken as serialized CDR (``raw=True`` subscriptions) and
written as they are, so nothing is re-encoded on the way and the bag reads
back in Jazzy's ``ros2 bag`` and with ``rosbags``.
"""

from __future__ import annotations

import importlib
from pathlib import Path

from rclpy.qos import QoSProfile
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class RecordError(RuntimeError):
    """The bag cannot be written where asked (exists, not writable)."""


def message_class(type_name: str):
    """``'nav_msgs/msg/Odometry'`` -> the rclpy message class."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def check_target(path) -> Path:
    """Refuse a target that exists or whose parent cannot be written."""
    path = Path(path)
    if path.exists():
        raise RecordError(f"{path}: exists; a bag is never overwritten or appended to, "
                          "choose a new folder")
    parent = path.parent if str(path.parent) else Path(".")
    parent.mkdir(parents=True, exist_ok=True)
    probe = parent / f".twomr-write-test-{path.name}"
    try:
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as exc:
        raise RecordError(f"{path}: cannot write into {parent}: {exc.strerror}") from None
    return path


class BagRecorder:
    """Subscribes to ``topics`` (``[(name, type), ...]``) on ``node`` and writes a bag.

    Call :meth:`close` once the node has stopped spinning; the bag is then
    finalized (metadata.yaml written).  ``counts`` holds messages per topic.
    """

    def __init__(self, node, path, topics, storage: str = "mcap", custom_data=None):
        self.path = check_target(path)
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=STORAGE[storage])
        self.writer.open()
        for key, value in (custom_data or {}).items():
            self.writer.set_custom_data(key, value)
        self.counts = {}
        self.clock = node.get_clock()
        self._subs = []
        for name, type_name in topics:
            conn = self.writer.add_connection(name, type_name, typestore=self.store)
            self.counts[name] = 0
            self._subs.append(node.create_subscription(
                message_class(type_name), name, self._callback(conn, name),
                QoSProfile(depth=1000), raw=True))
        self.closed = False

    def unmatched(self) -> list:
        """Topics that no publisher has been matched to yet."""
        return [s.topic_name for s in self._subs if s.get_publisher_count() == 0]

    def all_matched(self) -> bool:
        return not self.unmatched()

    def _callback(self, conn, name):
        write, now = self.writer.write, self.clock.now

        def on_message(data: bytes) -> None:
            if not self.closed:
                write(conn, now().nanoseconds, data)
                self.counts[name] += 1
        return on_message

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self.writer.close()
