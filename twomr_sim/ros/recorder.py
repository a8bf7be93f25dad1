"""Record topics to a rosbag2 bag (format 9, mcap or sqlite3) with ``rosbags``.

Messages are taken as serialized CDR (``raw=True`` subscriptions) and
written as they are, so nothing is re-encoded on the way and the bag reads
back in Jazzy's ``ros2 bag`` and with ``rosbags``.

If the recorder is killed (SIGKILL) before it can close the bag, there is no
``metadata.yaml``; what was flushed is still there: with sqlite3 every
message up to the last commit (each second), with mcap every finished
1 MiB chunk.  :mod:`twomr_sim.bags.reader` reads such a bag by scanning the
storage file (``twomr report`` says it recovered it).
"""

from __future__ import annotations

import importlib
import json
import shutil
import struct
import zlib
from pathlib import Path

from rclpy.qos import QoSProfile
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ..bags.integrity import MESSAGES_CRC, TABLES_KEY, message_crc, tables_crc
from ..bags.recovery import COMPRESSIONS

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
FLUSH_PERIOD = 1.0   # [s] wall: at most this much is lost if the recorder is SIGKILLed


class RecordError(RuntimeError):
    """The bag cannot be written where asked (exists, not writable)."""


#: Where a chunk record's CRC lies [bytes from the record's start]: opcode (1) and length
#: (8), then message start and end time and the uncompressed size (8 each) (MCAP spec).
CHUNK_CRC_AT = 1 + 8 + 3 * 8


def with_chunk_crcs(writer) -> bool:
    """Have rosbags' mcap storage ``writer`` write each chunk's CRC-32; True where it does.

    rosbags writes every chunk with CRC 0 ("not available"), so a bag damaged on
    disk could not be told from a good one. Each chunk's CRC is that of its
    uncompressed records (MCAP spec), known when the chunk closes: it is written
    into the chunk record just written, before the next one. Guarded: a rosbags
    whose storage writer lacks these attributes keeps writing CRC 0 (the readers
    then say the bag could not be verified).
    """
    storage = getattr(writer, "storage", None)
    close_chunk = getattr(storage, "close_chunk", None)
    if close_chunk is None or not hasattr(storage, "chunk") or not hasattr(storage, "bio"):
        return False

    def close_chunk_with_crc():
        crc = zlib.crc32(storage.chunk.bio.getbuffer())
        start = storage.bio.tell()
        close_chunk()
        end = storage.bio.tell()
        storage.bio.seek(start + CHUNK_CRC_AT)
        storage.bio.write(struct.pack("<I", crc))
        storage.bio.seek(end)
    storage.close_chunk = close_chunk_with_crc
    return True


def check_compression(storage: str, compression: str | None) -> None:
    """Refuse a compression the storage cannot take (RecordError), before anything is written.

    mcap bags compress their chunks (``zstd`` or ``lz4``, what rosbag2's mcap
    plugin writes with its ``zstd_fast`` / ``fastwrite`` presets); the indexes
    and the summary stay as they are, so a reader still seeks by time.
    """
    if compression is None:
        return
    if compression not in COMPRESSIONS:
        raise RecordError(f"--compression {compression}: expected one of "
                          + ", ".join(COMPRESSIONS))
    if storage != "mcap":
        raise RecordError(f"--compression {compression}: compresses mcap chunks; use "
                          f"--storage mcap (not {storage})")


def compress_chunks_lz4(writer) -> None:
    """Have rosbags' mcap storage ``writer`` compress its chunks with lz4 (its zstd: built in).

    rosbags' own chunk compression is zstd; lz4 (the ``lz4`` package rosbags reads
    with) takes its place in the same two attributes.  RecordError where this
    rosbags lacks them.
    """
    import lz4.frame
    storage = getattr(writer, "storage", None)
    if not hasattr(storage, "compressor") or not hasattr(storage, "compression"):
        raise RecordError("--compression lz4: this rosbags cannot be made to write lz4 "
                          "chunks; use --compression zstd")
    storage.compression, storage.compressor = "lz4", lz4.frame.compress


def message_class(type_name: str):
    """``'nav_msgs/msg/Odometry'`` -> the rclpy message class."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


#: Free space a new bag needs before recording starts [bytes] (a 50-s paper run
#: is about 30 MB in mcap).
MIN_FREE_BYTES = 64 * 2**20


def check_target(path) -> Path:
    """Refuse a target that exists, cannot be written, or sits on a nearly full disk."""
    path = Path(path)
    if path.exists():
        raise RecordError(f"{path}: exists; a bag is never overwritten or appended to, "
                          "choose a new folder")
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        probe = parent / f".twomr-write-test-{path.name}"
        probe.write_bytes(b"x")
        probe.unlink()
    except OSError as exc:
        raise RecordError(f"{path}: cannot write into {parent}: {exc.strerror}") from None
    free = shutil.disk_usage(parent).free
    if free < MIN_FREE_BYTES:
        raise RecordError(f"{path}: only {free / 2**20:.0f} MiB free on its disk; a bag "
                          f"needs at least {MIN_FREE_BYTES / 2**20:.0f} MiB")
    return path


class BagRecorder:
    """Subscribes to ``topics`` (``[(name, type), ...]``) on ``node`` and writes a bag.

    Call :meth:`close` once the node has stopped spinning; the bag is then
    finalized (metadata.yaml written).  ``counts`` holds messages per topic.
    ``taps`` (``{name: f}``) are called with each recorded message's CDR bytes
    of that topic, after it is written: bring-up reads sim time from /clock so,
    without a second subscription.
    """

    def __init__(self, node, path, topics, storage: str = "mcap", custom_data=None, taps=None,
                 compression: str | None = None):
        self.path = check_target(path)
        check_compression(storage, compression)
        self.store = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=9, storage_plugin=STORAGE[storage])
        if compression:
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        if compression == "lz4":
            compress_chunks_lz4(self.writer)
        with_chunk_crcs(self.writer)
        for key, value in (custom_data or {}).items():
            self.writer.set_custom_data(key, value)
        self.counts = {}
        #: sqlite3: each topic's running CRC of its messages (integrity.MESSAGES_CRC), since
        #: sqlite's own check does not cover the bytes inside a message
        self.crcs = {} if storage == "sqlite3" else None
        self.clock = node.get_clock()
        self._subs = []
        for name, type_name in topics:
            conn = self.writer.add_connection(name, type_name, typestore=self.store)
            self.counts[name] = 0
            self._subs.append(node.create_subscription(
                message_class(type_name), name,
                self._callback(conn, name, (taps or {}).get(name)),
                QoSProfile(depth=1000), raw=True))
        self.closed = False
        self.flushes = 0
        node.create_timer(FLUSH_PERIOD, self.flush)

    def flush(self) -> None:
        """Make what is written so far survive a SIGKILL of this process.

        sqlite3: commit the open transaction (rosbags commits only at close);
        mcap: push finished chunks (1 MiB each) from Python's buffer to the OS.
        Both reach into the rosbags storage writer, guarded so a rosbags
        without those attributes only loses this protection.
        """
        if self.closed:
            return
        storage = getattr(self.writer, "storage", None)
        conn = getattr(storage, "conn", None)
        bio = getattr(storage, "bio", None)
        if conn is not None:
            conn.commit()
        elif bio is not None:
            bio.flush()
        self.flushes += 1

    def unmatched(self) -> list:
        """Topics that no publisher has been matched to yet."""
        return [s.topic_name for s in self._subs if s.get_publisher_count() == 0]

    def all_matched(self) -> bool:
        return not self.unmatched()

    def _callback(self, conn, name, tap=None):
        write, now, crcs = self.writer.write, self.clock.now, self.crcs

        def on_message(data: bytes) -> None:
            if not self.closed:
                t = now().nanoseconds
                write(conn, t, data)
                self.counts[name] += 1
                if crcs is not None:
                    crcs[name] = message_crc(crcs.get(name, 0), t, data)
                if tap is not None:
                    tap(data)
        return on_message

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            if self.crcs is not None:
                stored = {n: [self.counts[n], self.crcs.get(n, 0)] for n in self.counts
                          if self.counts[n]}
                conn = getattr(getattr(self.writer, "storage", None), "conn", None)
                if conn is not None:       # the topics, types and definitions as written
                    conn.commit()
                    stored[TABLES_KEY] = list(tables_crc(conn))
                self.writer.set_custom_data(MESSAGES_CRC, json.dumps(stored, sort_keys=True))
            self.writer.close()
            from ..bags.integrity import seal_mcap
            for f in sorted(self.path.glob("*.mcap")):
                seal_mcap(f)      # the data section's and summary's CRCs (rosbags: 0)
