"""Read what a killed recorder left: a bag folder without ``metadata.yaml``.

Pure module (standard library; a chunk is opened, and with a salvage checked,
by :func:`twomr_sim.bags.mcap_blocks.chunk_records`, as every reader here opens
it).  An mcap file is scanned record by record (schemas, channels and messages,
inside its chunks) up to the first incomplete record; an sqlite3
file is read with SQL (every committed message, a hot journal rolled back on
a copy).  Each yields ``(topic, msgtype, timestamp_ns, data)``.
"""

from __future__ import annotations

import shutil
import sqlite3
import struct
import tempfile
from pathlib import Path

from .mcap_blocks import MCAP_MAGIC, chunk_fields, chunk_records

#: The chunk compressions a recorder writes (``--compression``; rosbag2's mcap names).
COMPRESSIONS = ("zstd", "lz4")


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


def _records(data: bytes, ends=None):
    """``(opcode, content)`` of each complete record; stops at a truncated one.

    ``ends`` (a list): gets the offset where the last complete record ended.
    """
    b, ok = _Buf(data), 0
    while True:
        try:
            op = b.take(1)[0]
            content = b.take(b.u64())
        except EOFError:
            if ends is not None:
                ends.append(ok)
            return
        ok = b.i
        yield op, content


class Salvage:
    """What a salvaging scan left out and what it used unchecked (:func:`scan_mcap`).

    A salvaged bag's :attr:`~twomr_sim.bags.bag_source.BagSource.verified` is this.
    """

    def __init__(self):
        self.left_out = []      #: one phrase per chunk or tail left out
        self.unchecked = 0      #: chunks used that carry no CRC (older recorders)

    def describe(self) -> str:
        """One phrase for a report."""
        said = ("salvaged: " + (f"{len(self.left_out)} part(s) left out: "
                                + "; ".join(self.left_out) if self.left_out
                                else "nothing left out"))
        if self.unchecked:
            said += (f"; {self.unchecked} chunks used carry no CRC, so where the damage lies "
                     "in them is not known (they were used unverified)")
        else:
            said += "; every chunk used matched its CRC"
        return said


def scan_mcap(path, salvage: Salvage | None = None):
    """Messages of an mcap file that may have no footer (writer killed).

    ``salvage`` (a :class:`Salvage`): a chunk whose CRC does not match its
    records is skipped, and what was skipped (each such chunk, and the bytes
    after the last complete record when the file does not end at its DataEnd)
    is said in its ``left_out``; chunks without a CRC are used and counted.
    Without it, chunks are not checked.
    """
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

    ends, index, first = [], 0, None
    for op, content in _records(data[len(MCAP_MAGIC):], ends):
        if op == 0x0F:                                  # DataEnd: the summary follows
            return
        if op == 0x06:                                  # Chunk
            index += 1
            try:
                fields = chunk_fields(content)
            except ValueError:
                return                  # a chunk cut inside its own fields: the scan ends
            start, end, crc = fields[0], fields[1], fields[3]
            first = start if first is None else first
            try:
                inner = chunk_records(fields, check_crc=salvage is not None)
            except ValueError as exc:
                if salvage is None:
                    raise ValueError(f"{path}: chunk {index}: {exc}") from None
                salvage.left_out.append(
                    f"chunk {index} (messages {(start - first) / 1e9:.3f} to "
                    f"{(end - first) / 1e9:.3f} s after the first chunk's): {exc}")
                continue
            if salvage is not None and not crc:
                salvage.unchecked += 1
            for iop, icontent in _records(inner):
                yield from handle(iop, icontent)
        else:
            yield from handle(op, content)
    at = len(MCAP_MAGIC) + ends[0]
    if salvage is not None and at < len(data):
        salvage.left_out.append(f"bytes {at} to {len(data)}: no complete record there "
                                "(the file is cut short, or a record's length is damaged)")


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


def scan(folder, salvage: Salvage | None = None):
    """Messages of an unfinished bag folder, in time order.

    ``salvage``: (:func:`scan_mcap`): damaged chunks are skipped and said.
    """
    f = storage_file(folder)
    if f is None:
        raise ValueError(f"{folder}: no metadata.yaml and no .mcap or .db3 file: not a bag")
    msgs = list(scan_mcap(f, salvage) if f.suffix == ".mcap" else scan_sqlite3(f))
    msgs.sort(key=lambda m: m[2])
    return f, msgs
