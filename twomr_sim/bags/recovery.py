"""Read what a killed recorder left: a bag folder without ``metadata.yaml``.

Pure module (standard library only).  An mcap file is scanned record by
record (schemas, channels and messages, inside uncompressed chunks) up to
the first incomplete record; an sqlite3 file is read with SQL (every
committed message, a hot journal rolled back on a copy).  Each yields
``(topic, msgtype, timestamp_ns, data)``.
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
from pathlib import Path

MCAP_MAGIC = b"\x89MCAP0\r\n"


class _Buf:
    def __init__(self, data: bytes):
        self.d, self.i = data, 0

    def take(self, n: int) -> bytes:
        if self.i + n > len(self.d):
            raise EOFError
        out = self.d[self.i:self.i + n]
        self.i += n
        return out

    def u16(self):
        return struct.unpack("<H", self.take(2))[0]

    def u32(self):
        return struct.unpack("<I", self.take(4))[0]

    def u64(self):
        return struct.unpack("<Q", self.take(8))[0]

    def string(self) -> str:
        return self.take(self.u32()).decode()


def _records(data: bytes):
    """``(opcode, content)`` of each complete record; stops at a truncated one."""
    b = _Buf(data)
    while True:
        try:
            op = b.take(1)[0]
            content = b.take(b.u64())
        except EOFError:
            return
        yield op, content


def scan_mcap(path):
    """Messages of an mcap file that may have no footer (writer killed)."""
    data = Path(path).read_bytes()
    if not data.startswith(MCAP_MAGIC):
        raise ValueError(f"{path}: not an mcap file (bad magic)")
    schemas, channels = {}, {}

    def handle(op, content):
        b = _Buf(content)
        if op == 0x03:                                  # Schema
            sid, name = b.u16(), b.string()
            schemas[sid] = name
        elif op == 0x04:                                # Channel
            cid, sid, topic = b.u16(), b.u16(), b.string()
            channels[cid] = (topic, schemas.get(sid))
        elif op == 0x05:                                # Message
            cid = b.u16()
            b.u32()                                     # sequence
            log_time = b.u64()
            b.u64()                                     # publish time
            if cid in channels:
                topic, msgtype = channels[cid]
                yield topic, msgtype, log_time, content[b.i:]

    for op, content in _records(data[len(MCAP_MAGIC):]):
        if op == 0x06:                                  # Chunk
            b = _Buf(content)
            b.u64(), b.u64(), b.u64(), b.u32()
            compression = b.string()
            if compression:
                raise ValueError(f"{path}: compressed chunks ({compression}) cannot be "
                                 "recovered")
            try:
                inner = b.take(b.u64())
            except EOFError:
                return
            for iop, icontent in _records(inner):
                yield from handle(iop, icontent)
        else:
            yield from handle(op, content)


#: What sqlite keeps beside a database while a transaction is open: a recorder
#: killed inside one leaves them ("hot"), and they must be rolled back first.
SQLITE_SIDE_FILES = ("-journal", "-wal", "-shm")


def scan_sqlite3(path):
    """Return the committed messages of a rosbag2 sqlite3 file.

    A recorder killed inside a transaction leaves a hot journal beside the
    file (``bag.db3-journal``, or a write-ahead log).  sqlite rolls it back
    before it reads, which needs write access, so a read-only open fails
    ("attempt to write a readonly database").  Then the file and its journal
    are copied into a temporary folder and read there: the committed messages,
    and the bag left as it is.
    """
    path = Path(path)
    side = [f for f in (path.with_name(path.name + s) for s in SQLITE_SIDE_FILES)
            if f.exists()]
    if not side:
        yield from _sqlite_rows(sqlite3.connect(f"file:{path}?mode=ro", uri=True))
        return
    with tempfile.TemporaryDirectory(prefix="twomr-recover-") as tmp:
        for f in (path, *side):
            shutil.copyfile(f, Path(tmp) / f.name)
        yield from _sqlite_rows(sqlite3.connect(Path(tmp) / path.name))


def _sqlite_rows(con):
    """``(topic, msgtype, timestamp_ns, data)`` of a rosbag2 database, then close it."""
    try:
        topics = {tid: (name, typ) for tid, name, typ in
                  con.execute("SELECT id, name, type FROM topics")}
        for tid, ts, data in con.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id"):
            if tid in topics:
                yield topics[tid][0], topics[tid][1], ts, bytes(data)
    finally:
        con.close()


def storage_file(folder):
    """Return the one storage file of an unfinished bag folder, or None."""
    folder = Path(folder)
    files = sorted(folder.glob("*.mcap")) + sorted(folder.glob("*.db3"))
    return files[0] if files else None


def scan(folder):
    """Messages of an unfinished bag folder, in time order."""
    f = storage_file(folder)
    if f is None:
        raise ValueError(f"{folder}: no metadata.yaml and no .mcap or .db3 file: not a bag")
    msgs = list(scan_mcap(f) if f.suffix == ".mcap" else scan_sqlite3(f))
    msgs.sort(key=lambda m: m[2])
    return f, msgs
