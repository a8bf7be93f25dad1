"""The messages of an mcap file as blocks: one chunk (decompressed), its offsets per topic.

Pure module (numpy, the standard library).  rosbags reads an mcap file
message by message, in Python, at about 10 us a message, so an hour of a
robot at 200 Hz on 16 topics (10.8 million messages) costs two minutes before
any number is read.  A run's numbers need no message objects
(:mod:`twomr_sim.bags.columns`): here each chunk is read as it lies on disk
(a zstd or lz4 chunk decompressed first,
:func:`uncompressed`),
and the positions of its message records come from the chunk's message
indexes (MCAP spec: one ``MessageIndex`` record per channel after each
chunk, ``(log_time, offset)`` pairs), gathered with numpy.  Every byte of the
chunk is accounted for: the records between indexed messages (schemas,
channels, and any message an index left out) are walked one by one, so a
chunk without indexes is read whole that way, and a chunk whose records do
not tile it is refused.  The chunk's CRC is checked when it has one.

:func:`blocks` yields ``(topic, msgtype, buf, log_time, start, end)``:
``buf`` the chunk's records as uint8, the CDR bytes of each message at
``buf[start[i]:end[i]]``.  Raises :class:`Unsupported` for what this reader
does not read (messages outside chunks, a file that is not mcap): the caller reads
the bag through rosbags instead.  Within a topic, messages come in file order;
sorted stably by ``log_time`` they are in rosbags' order.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["MCAP_MAGIC", "Unsupported", "blocks", "chunk_fields", "chunk_records", "gather",
           "uncompressed"]

#: The first bytes of every mcap file (MCAP spec).
MCAP_MAGIC = b"\x89MCAP0\r\n"

_HEAD = struct.Struct("<BQ")                  # opcode, record length
_CHUNK = struct.Struct("<QQQI")               # start, end, uncompressed size, crc
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_MSG_HEAD = 1 + 8 + 2 + 4 + 8 + 8             # opcode, length, channel, sequence, 2 times
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK_OP, _INDEX, _DATA_END = 0x03, 0x04, 0x05, 0x06, 0x07, 0x0F


def gather(buf: np.ndarray, at: np.ndarray, dtype: str, count: int = 1) -> np.ndarray:
    """``count`` little-endian ``dtype`` numbers at byte offsets ``at`` of ``buf``: (n, count)."""
    size = np.dtype(dtype).itemsize * count
    return buf[np.asarray(at)[:, None] + np.arange(size)].view(dtype)


class Unsupported(Exception):
    """The file holds what this reader does not read; read it through rosbags."""


def _string(b: bytes, off: int) -> tuple:
    (n,) = _U32.unpack_from(b, off)
    return b[off + 4:off + 4 + n].decode(), off + 4 + n


class _Names:
    """Schema names and channels (topic, type) as the records define them."""

    def __init__(self):
        self.schemas, self.channels = {}, {}

    def record(self, op: int, b: bytes, off: int) -> None:
        """Take a Schema or Channel record whose content starts at ``b[off]``."""
        if op == _SCHEMA:
            (sid,) = _U16.unpack_from(b, off)
            self.schemas[sid] = _string(b, off + 2)[0]
        elif op == _CHANNEL:
            cid, sid = struct.unpack_from("<HH", b, off)
            self.channels[cid] = (_string(b, off + 4)[0], self.schemas.get(sid))


def _walk(b: bytes, lo: int, hi: int, names: _Names, extra: list) -> None:
    """Walk the records of ``b[lo:hi]``: names taken, messages into ``extra``."""
    while lo < hi:
        if lo + 9 > hi:
            raise ValueError(f"a record header overruns its chunk at byte {lo}")
        op, n = _HEAD.unpack_from(b, lo)
        if lo + 9 + n > hi:
            raise ValueError(f"a record overruns its chunk at byte {lo}")
        if op == _MESSAGE:
            (cid,) = _U16.unpack_from(b, lo + 9)
            (t,) = _U64.unpack_from(b, lo + 15)
            extra.append((cid, t, lo, lo + 9 + n))
        else:
            names.record(op, b, lo + 9)
        lo += 9 + n


def chunk_fields(content: bytes) -> tuple:
    """Return a Chunk record's ``(start, end, uncompressed size, crc, compression, records)``.

    ``content``: the record after its opcode and length (MCAP spec); the times
    [ns], the records' bytes as they lie (compressed when ``compression`` is not
    empty).  Raises ValueError when the record is shorter than its own fields.
    """
    try:
        start, end, size, crc = _CHUNK.unpack_from(content, 0)
        compression, off = _string(content, _CHUNK.size)
        (n,) = _U64.unpack_from(content, off)
    except (struct.error, UnicodeDecodeError):
        raise ValueError("a chunk record shorter than its own fields") from None
    records = content[off + 8:off + 8 + n]
    if len(records) != n:
        raise ValueError("a chunk's records overrun the chunk (a damaged length)")
    return start, end, size, crc, compression, records


def uncompressed(compression: str, records, size: int) -> bytes:
    """Return a chunk's records as they were before ``compression`` ("" for none).

    zstd and lz4 go through rosbags' own decompressors (the library that reads the
    bag); ValueError for another compression, data that does not decompress, or a
    result whose length is not ``size`` [bytes], the chunk header's.
    """
    if not compression:
        return records
    from rosbags.rosbag2.storage_mcap import DECOMPRESSORS
    if compression not in DECOMPRESSORS:
        raise ValueError(f"a chunk compressed with {compression!r}, which rosbags does not "
                         "read")
    try:
        raw = DECOMPRESSORS[compression](bytes(records), size)
    except Exception as exc:      # each decompressor raises its own kind
        raise ValueError(f"its {compression} data does not decompress ({exc})") from None
    if len(raw) != size:
        raise ValueError(f"{len(raw)} bytes decompressed, the chunk's header says {size}")
    return raw


def chunk_records(fields: tuple, check_crc: bool = True) -> bytes:
    """Return a chunk's records, decompressed and, when it carries a CRC, checked.

    ``fields``: :func:`chunk_fields` of the Chunk record.  Every reader opens a
    chunk here, so that all judge it alike: the bag readers (:func:`blocks`), the
    integrity check (:mod:`twomr_sim.bags.integrity`) and the salvaging scan
    (:mod:`twomr_sim.bags.recovery`).  ``check_crc`` False: decompressed only (a
    scan that salvages nothing).  Raises ValueError, in words a caller puts
    after the chunk's place: data that does not decompress, records of another
    length than the header's, a CRC that does not match (a CRC of 0: none
    written, nothing to check).
    """
    _start, _end, size, crc, compression, records = fields
    records = uncompressed(compression, records, size)
    if not check_crc:
        return records
    if len(records) != size:
        raise ValueError(f"{len(records)} bytes of records, the header says {size}")
    if crc and zlib.crc32(records) != crc:
        raise ValueError("its CRC does not match its records (damaged on disk?)")
    return records


def _chunk(content: bytes, indexes: list, names: _Names) -> tuple:
    """``(buf, channel, log_time, record start, record end)`` of each message of a chunk."""
    b = chunk_records(chunk_fields(content))
    n = len(b)
    buf = np.frombuffer(b, np.uint8)
    pos = np.concatenate([np.frombuffer(ix, "<u8").reshape(-1, 2)[:, 1] for ix in indexes]
                         ) if indexes else np.zeros(0, np.uint64)
    pos = np.sort(pos.astype(np.int64))
    if len(pos) and (pos[0] < 0 or pos[-1] + _MSG_HEAD > n):
        raise ValueError("a message index points outside its chunk")
    ops = buf[pos]
    length = gather(buf, pos + 1, "<u8")[:, 0].astype(np.int64)
    ends = pos + 9 + length
    if (ops != _MESSAGE).any() or (length < _MSG_HEAD - 9).any() or (ends > n).any() \
            or (ends[:-1] > pos[1:]).any():       # (a repeated offset overlaps itself)
        raise ValueError("a message index does not point at message records")
    cid = gather(buf, pos + 9, "<u2")[:, 0].astype(np.int64)
    t = gather(buf, pos + 15, "<u8")[:, 0].astype(np.int64)
    extra = []
    gap_lo = np.concatenate([[0], ends])
    gap_hi = np.concatenate([pos, [n]])
    for lo in np.flatnonzero(gap_lo < gap_hi):          # what lies between the messages
        _walk(b, int(gap_lo[lo]), int(gap_hi[lo]), names, extra)
    if extra:
        e = np.array(extra, np.int64).reshape(-1, 4)
        order = np.argsort(np.concatenate([pos, e[:, 2]]), kind="stable")
        cid, t, pos, ends = (np.concatenate([a, e[:, k]])[order]
                             for k, a in enumerate((cid, t, pos, ends)))
    return buf, cid, t, pos, ends


def _records(f):
    """``(opcode, content)`` of the file's top-level records, up to DataEnd."""
    while True:
        head = f.read(9)
        if not head:
            return
        if len(head) < 9:
            raise ValueError("the file ends inside a record header")
        op, n = _HEAD.unpack(head)
        content = f.read(n)
        if len(content) < n:
            raise ValueError("the file ends inside a record")
        yield op, content
        if op == _DATA_END:
            return


def _chunks(f):
    """``(opcode, content, indexes)`` of each top-level record, a chunk with its indexes.

    ``indexes``: the entries of the MessageIndex records that follow a chunk
    (None for records that are not chunks).
    """
    pending = None
    for op, content in _records(f):
        if op == _INDEX and pending is not None:
            (n,) = _U32.unpack_from(content, 2)           # after the channel id
            pending[2].append(content[6:6 + n])
            continue
        if pending is not None:
            yield pending
            pending = None
        if op == _CHUNK_OP:
            pending = (op, content, [])
        else:
            yield op, content, None
    if pending is not None:
        yield pending


def blocks(paths, topics):
    """Yield ``(topic, msgtype, buf, log_time, start, end)`` for ``topics`` in ``paths``.

    ``paths``: the bag's mcap files in order; ``topics``: the wanted topic
    names.  One yield per chunk and wanted topic that it holds.  Raises
    :class:`Unsupported` (read through rosbags instead) or ValueError (a
    damaged file).
    """
    for path in paths:
        with open(path, "rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise Unsupported(f"{path}: not an mcap file")
            names = _Names()
            for op, content, indexes in _chunks(f):
                if op == _MESSAGE:
                    raise Unsupported("messages outside chunks")
                if op != _CHUNK_OP:
                    names.record(op, content, 0)
                    continue
                buf, cid, t, pos, ends = _chunk(content, indexes, names)
                for c in np.unique(cid):
                    topic, msgtype = names.channels.get(int(c), (None, None))
                    if topic in topics:
                        sel = cid == c
                        yield topic, msgtype, buf, t[sel], pos[sel] + _MSG_HEAD, ends[sel]
