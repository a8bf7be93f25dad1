"""What a bag offers to prove itself: each mcap chunk's CRC-32, sqlite3's integrity check.

Pure module (standard library; a chunk opened and checked by
:func:`twomr_sim.bags.mcap_blocks.chunk_records`, as every reader opens it).
A bag damaged on disk (a bad sector, a copy cut short, a partial write) still
decodes where the damage falls inside a message's payload; only a checksum
tells it from a good one.  The recorder
writes every mcap chunk's CRC (:func:`twomr_sim.ros.recorder`); this checks
them, walking the file's records (MCAP spec: opcode, length, content) up to
its DataEnd, before any reader uses a message, and in a finished file the
data section's CRC (every byte before DataEnd: schemas, channels, message
indexes too) and the summary's (indexes and statistics up to the footer),
which the recorder writes when it closes the file (:func:`seal_mcap`; the walk
reads the data section once for both its chunks and its CRC); a
finished file must end in its footer and magic, so a copy cut short is
damage.  Chunks whose CRC is 0 (older bags, other recorders) cannot be
verified and are counted as such; a compressed chunk (zstd, lz4) is
decompressed and its records checked.  A sqlite3 bag is checked with
``PRAGMA integrity_check`` (quick_check's pages and records, and every index
against its table: a reader that orders by time reads the timestamp index) and,
where the recorder stored them (:data:`MESSAGES_CRC`),
every message against its topic's CRC.
"""

from __future__ import annotations

import sqlite3
import struct
import zlib
from pathlib import Path
from typing import NamedTuple

from .mcap_blocks import MCAP_MAGIC, chunk_fields, chunk_records

__all__ = ["Damaged", "MESSAGES_CRC", "TABLES_KEY", "Verified", "message_crc",
           "seal_mcap", "tables_crc", "verify_file", "verify_bag"]

_HEAD = struct.Struct("<BQ")                   # opcode, record length
_CHUNK_OP, _DATA_END, _FOOTER = 0x06, 0x0F, 0x02
#: The footer record (opcode, length 20, summary_start, summary_offset_start,
#: summary_crc) and the magic after it: a finished file's last bytes (MCAP spec).
_FOOTER_REC = struct.Struct("<BQQQI")
_TAIL = _FOOTER_REC.size + len(MCAP_MAGIC)
#: A DataEnd record: opcode, length 4, data_section_crc.
_DATA_END_REC = struct.Struct("<BQI")
#: Bytes read at a time for a section's CRC [bytes].
_BLOCK = 1 << 20


def _crc_of(f, start: int, end: int) -> int:
    """CRC-32 of the file's bytes ``[start, end)``, read a block at a time."""
    f.seek(start)
    crc, left = 0, end - start
    while left > 0:
        block = f.read(min(left, _BLOCK))
        if not block:
            break
        crc = zlib.crc32(block, crc)
        left -= len(block)
    return crc


#: Where the footer's summary_crc lies, counted back from the file's end [bytes]: the
#: field, then the magic.  The summary's CRC covers the bytes from the summary's start
#: up to the field.
_SUMMARY_CRC_BACK = 4 + len(MCAP_MAGIC)


def _sections_at(f, path: Path, size: int) -> tuple:
    """Return ``(data_end_at, data_crc, summary_start, summary_crc)`` of a finished file.

    As its footer and DataEnd record them (a CRC of 0: not written); Damaged
    when the file does not end in a footer and magic, or no DataEnd lies where
    the footer says the data section ends.
    """
    if size < len(MCAP_MAGIC) + _DATA_END_REC.size + _TAIL:
        raise Damaged(f"{path}: {size} bytes, too short for a finished mcap file (cut short?)")
    f.seek(size - _TAIL)
    tail = f.read(_TAIL)
    op, n, summary_start, _, summary_crc = _FOOTER_REC.unpack(tail[:_FOOTER_REC.size])
    if tail[_FOOTER_REC.size:] != MCAP_MAGIC or op != _FOOTER or n != 20:
        raise Damaged(f"{path}: its last {_TAIL} bytes are not an mcap footer and magic (cut "
                      "short, or damaged at its end)")
    if summary_start and not len(MCAP_MAGIC) < summary_start <= size - _TAIL:
        raise Damaged(f"{path}: its footer puts the summary at byte {summary_start}, outside "
                      "the file (damaged footer)")
    data_end_at = (summary_start or size - _TAIL) - _DATA_END_REC.size
    f.seek(data_end_at)
    op, n, data_crc = _DATA_END_REC.unpack(f.read(_DATA_END_REC.size))
    if op != _DATA_END or n != 4:
        raise Damaged(f"{path}: no DataEnd record at byte {data_end_at}, where its footer "
                      "says the data section ends (damaged, or cut and re-joined)")
    return data_end_at, data_crc, summary_start, summary_crc


def seal_mcap(path) -> None:
    """Write a finished mcap file's data-section and summary CRCs where rosbags left 0.

    The data section's CRC (in DataEnd) covers every byte from the file's
    start to the DataEnd record; the summary's (in the footer) every byte from
    the summary's start through the footer's ``summary_offset_start`` (MCAP
    spec).  Each is computed from the file as written and patched in place (4
    bytes each); a file that already carries them is left as it is.
    """
    path = Path(path)
    with open(path, "r+b") as f:
        size = path.stat().st_size
        data_end_at, data_crc, summary_start, summary_crc = _sections_at(f, path, size)
        if data_crc == 0:
            crc = _crc_of(f, 0, data_end_at)
            f.seek(data_end_at + _HEAD.size)
            f.write(struct.pack("<I", crc))
        if summary_start and summary_crc == 0:
            crc = _crc_of(f, summary_start, size - _SUMMARY_CRC_BACK)
            f.seek(size - _SUMMARY_CRC_BACK)
            f.write(struct.pack("<I", crc))
        f.flush()


class Damaged(ValueError):
    """A storage file whose bytes do not prove themselves; ``str()`` says where and what."""


class Verified(NamedTuple):
    """What a bag's check found: chunks whose CRC matched, chunks with none."""

    checked: int          #: chunks (or sqlite3 files) whose check passed
    unverified: int       #: chunks that carry no CRC (0)
    sealed: int = 0       #: mcap files whose data-section and summary CRCs matched too
    #: sqlite3 files checked by sqlite's integrity_check, and of them those whose messages
    #: matched the CRCs the recorder stored (:data:`MESSAGES_CRC`)
    sqlite: int = 0
    sqlite_messages: int = 0

    def describe(self) -> str:
        """One phrase for a report."""
        if self.sqlite:
            return ("verified: sqlite3's integrity check, and every message against the "
                    "CRCs the recorder stored" if self.sqlite_messages == self.sqlite else
                    "sqlite3's integrity check passed (the file's structure; the bytes "
                    "inside a message are not covered: a bag of an older recorder)")
        if not self.unverified:
            return f"verified: all {self.checked} chunks' CRCs match" + (
                ", and the data section's and summary's" if self.sealed else "")
        if self.sealed:
            return (f"verified by the data section's and summary's CRCs ({self.unverified} "
                    "chunks carry none of their own)")
        if not self.checked:
            return (f"not verified: its {self.unverified} chunks carry no CRC (a bag of an "
                    "older recorder)")
        return (f"{self.checked} chunks verified by their CRC, {self.unverified} without "
                "one not verified")


def _mcap(path: Path, unfinished: bool = False) -> Verified:
    """Check every chunk of the mcap file ``path``, one record in memory at a time.

    ``unfinished``: a last record may be partial (a killed recorder's file);
    everything before it is checked.
    """
    checked = unverified = 0
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise Damaged(f"{path}: not an mcap file (no magic bytes at its start)")
        at, index, first = len(MCAP_MAGIC), 0, None
        data_crc = zlib.crc32(MCAP_MAGIC)       # of bytes [0, at), as the walk reads them
        while at < size:
            head = f.read(_HEAD.size)
            if len(head) < _HEAD.size:
                if unfinished:
                    break               # an unfinished file: its last record is partial
                raise Damaged(f"{path}: a record header overruns the file at byte {at} "
                              "(cut short?)")
            op, n = _HEAD.unpack(head)
            if at + _HEAD.size + n > size:
                if unfinished:
                    break
                raise Damaged(f"{path}: the record at byte {at} (opcode 0x{op:02x}, {n} "
                              "bytes) overruns the file (cut short, or a damaged length)")
            if op in (_DATA_END, _FOOTER):
                break
            content = f.read(n)     # every record read once: the data section's CRC too
            data_crc = zlib.crc32(content, zlib.crc32(head, data_crc))
            if op != _CHUNK_OP:
                at += _HEAD.size + n
                continue
            index += 1
            try:
                fields = chunk_fields(content)
            except ValueError as exc:
                raise Damaged(f"{path}: chunk {index} (byte {at}): {exc}") from None
            start, end, crc = fields[0], fields[1], fields[3]
            first = start if first is None else first
            where = (f"{path}: chunk {index} (byte {at}, messages {(start - first) / 1e9:.3f} "
                     f"to {(end - first) / 1e9:.3f} s after the first chunk's)")
            if crc == 0:
                unverified += 1
                at += _HEAD.size + n
                continue
            try:
                chunk_records(fields)
            except ValueError as exc:
                raise Damaged(f"{where}: {exc}") from None
            checked += 1
            at += _HEAD.size + n
        # then what the chunks' own CRCs do not cover (a chunk's damage is said as such)
        sections = None if unfinished else _sections(f, path, size, (at, data_crc))
    return Verified(checked, unverified, int(sections is not None and all(sections)))


def _sections(f, path: Path, size: int, walked: tuple = (0, 0)) -> tuple:
    """Check a finished file's data-section and summary CRCs: ``(data, summary)`` checked.

    Every byte outside the chunks is covered so (a damaged schema, channel,
    index or footer): each CRC that is not 0 must match; Damaged says which.
    ``walked``: ``(end, crc)``, the CRC of the bytes ``[0, end)`` the chunk walk
    read; used when the footer puts the data section's end there, so that the
    file is read once (else those bytes are read again).
    """
    data_end_at, data_crc, summary_start, summary_crc = _sections_at(f, path, size)
    if data_crc and (walked[1] if walked[0] == data_end_at
                     else _crc_of(f, 0, data_end_at)) != data_crc:
        raise Damaged(f"{path}: the data section's CRC (bytes 0 to {data_end_at}) does not "
                      "match (damaged on disk?)")
    if summary_start and summary_crc and \
            _crc_of(f, summary_start, size - _SUMMARY_CRC_BACK) != summary_crc:
        raise Damaged(f"{path}: the summary's CRC (bytes {summary_start} to the footer) does "
                      "not match (a damaged index?)")
    return bool(data_crc), bool(summary_start and summary_crc)


#: The ``custom_data`` key of metadata.yaml where the recorder stores, for an sqlite3
#: bag, each topic's message count and the CRC-32 of its messages (:func:`message_crc`)
#: in the order written: JSON ``{topic: [count, crc]}``.  sqlite's own check covers the
#: file's structure, not the bytes inside a message.
MESSAGES_CRC = "twomr.messages_crc32"


def message_crc(crc: int, timestamp: int, data) -> int:
    """Return the running CRC-32 of a topic's messages after one more (``timestamp`` [ns])."""
    return zlib.crc32(data, zlib.crc32(struct.pack("<q", timestamp), crc))


#: The entry of :data:`MESSAGES_CRC` that covers the tables besides the messages (not a
#: topic name: ROS names cannot start with ``#``).
TABLES_KEY = "#tables"
#: The tables :data:`TABLES_KEY` covers, whole: what names the topics, their types and
#: definitions (``metadata`` holds metadata.yaml itself, written after).
_TABLES = ("schema", "topics", "message_definitions")


def tables_crc(con) -> tuple:
    """Return ``(rows, crc)`` of the :data:`_TABLES` an sqlite3 bag has, row by row.

    ``con``: an open ``sqlite3`` connection to the bag's database.
    """
    import json
    have = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")}
    n = crc = 0
    for table in _TABLES:
        if table not in have:
            continue
        for row in con.execute(f"SELECT * FROM {table} ORDER BY rowid"):
            crc = zlib.crc32(json.dumps([table, *row]).encode(), crc)
            n += 1
    return n, crc


def _sqlite3(path: Path, expected: dict | None = None) -> Verified:
    """Run sqlite3's ``PRAGMA integrity_check`` on ``path``; then its messages' CRCs if stored.

    ``expected``: ``{topic: (count, crc)}`` as the recorder stored them
    (:data:`MESSAGES_CRC`), compared with the messages read in the order written.
    """
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            rows = con.execute("PRAGMA integrity_check").fetchall()
            if [r[0] for r in rows] != ["ok"]:
                raise Damaged(f"{path}: sqlite3's integrity check failed: "
                              + "; ".join(str(r[0]) for r in rows[:3]))
            if expected is None:
                return Verified(1, 0, sqlite=1)
            got = {TABLES_KEY: tables_crc(con)} if TABLES_KEY in expected else {}
            for topic, t, data in con.execute(
                    "SELECT topics.name, messages.timestamp, messages.data FROM messages "
                    "JOIN topics ON messages.topic_id = topics.id ORDER BY messages.id"):
                n, crc = got.get(topic, (0, 0))
                got[topic] = (n + 1, message_crc(crc, int(t), bytes(data)))
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise Damaged(f"{path}: sqlite3 cannot read it: {exc}") from None
    for topic in sorted(set(expected) | set(got)):
        want, have = tuple(expected.get(topic, (0, 0))), got.get(topic, (0, 0))
        if want != have and topic == TABLES_KEY:
            raise Damaged(f"{path}: its topics, types or message definitions do not match "
                          "the CRC the recorder stored (damaged on disk?)")
        if want != have:
            raise Damaged(f"{path}: topic {topic}: {have[0]} messages whose CRC does not "
                          f"match the one the recorder stored for its {want[0]} (damaged "
                          "on disk?)")
    return Verified(1, 0, sqlite=1, sqlite_messages=1)


def verify_file(path, unfinished: bool = False, messages_crc: dict | None = None) -> Verified:
    """Check one storage file (``.mcap`` or ``.db3``); raises :class:`Damaged`.

    ``unfinished``: a file whose recorder was killed: its last record may be
    partial (the recovery reads up to it), every whole chunk before is checked.
    ``messages_crc``: an sqlite3 file's stored message CRCs (:data:`MESSAGES_CRC`).
    """
    path = Path(path)
    if path.suffix == ".db3":
        # a killed recorder's database may hold a hot journal: until it is rolled back the
        # file is not whole, so sqlite's check would blame it; the recovery reads what
        # was committed, and says so (not verified here)
        return Verified(0, 1) if unfinished else _sqlite3(path, messages_crc)
    return _mcap(path, unfinished)


def verify_bag(path, unfinished: bool = False, messages_crc: dict | None = None) -> Verified:
    """Check every storage file of the bag at ``path`` (a folder, or one file).

    ``messages_crc``: what the recorder stored for an sqlite3 bag (one file).
    """
    path = Path(path)
    files = [path] if path.is_file() else sorted(path.glob("*.mcap")) + sorted(
        path.glob("*.db3"))
    total = Verified(0, 0)
    for f in files:
        v = verify_file(f, unfinished, messages_crc if len(files) == 1 else None)
        total = Verified(*(a + b for a, b in zip(total, v)))
    return total
