"""What a bag offers to prove itself: each mcap chunk's CRC-32, sqlite3's integrity check.

Pure module (standard library; the chunk's fields read by
:func:`twomr_sim.bags.mcap_blocks.chunk_fields`).  A bag damaged on disk (a bad sector, a copy
cut short, a partial write) still decodes where the damage falls inside a
message's payload; only a checksum tells it from a good one.  The recorder
writes every mcap chunk's CRC (:func:`twomr_sim.ros.recorder`); this checks
them, walking the file's records (MCAP spec: opcode, length, content) up to
its DataEnd, before any reader uses a message.  Chunks whose CRC is 0 (older
bags, other recorders) cannot be verified and are counted as such; compressed
chunks are verified by rosbags as it decompresses them.  A sqlite3 bag is
checked with ``PRAGMA quick_check``.
"""

from __future__ import annotations

import sqlite3
import struct
import zlib
from pathlib import Path
from typing import NamedTuple

from .mcap_blocks import chunk_fields
from .recovery import MCAP_MAGIC

__all__ = ["Damaged", "Verified", "verify_file", "verify_bag"]

_HEAD = struct.Struct("<BQ")                   # opcode, record length
_CHUNK_OP, _DATA_END, _FOOTER = 0x06, 0x0F, 0x02


class Damaged(ValueError):
    """A storage file whose bytes do not prove themselves; ``str()`` says where and what."""


class Verified(NamedTuple):
    """What a bag's check found: chunks whose CRC matched, chunks with none."""

    checked: int          #: chunks (or sqlite3 files) whose check passed
    unverified: int       #: chunks that carry no CRC (0) or are compressed

    def describe(self) -> str:
        """One phrase for a report."""
        if not self.unverified:
            return f"verified: all {self.checked} chunks' CRCs match"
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
            if op != _CHUNK_OP:
                f.seek(n, 1)
                at += _HEAD.size + n
                continue
            index += 1
            try:
                start, end, length, crc, compression, records = chunk_fields(f.read(n))
            except ValueError as exc:
                raise Damaged(f"{path}: chunk {index} (byte {at}): {exc}") from None
            first = start if first is None else first
            where = (f"{path}: chunk {index} (byte {at}, messages {(start - first) / 1e9:.3f} "
                     f"to {(end - first) / 1e9:.3f} s after the first chunk's)")
            if crc == 0 or compression:
                unverified += 1
            elif len(records) != length:
                raise Damaged(f"{where}: {len(records)} bytes of records, the header says "
                              f"{length}")
            elif zlib.crc32(records) != crc:
                raise Damaged(f"{where}: its CRC does not match its records (damaged on "
                              "disk?)")
            else:
                checked += 1
            at += _HEAD.size + n
    return Verified(checked, unverified)


def _sqlite3(path: Path) -> Verified:
    """Run sqlite3's ``PRAGMA quick_check`` on ``path``."""
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            rows = con.execute("PRAGMA quick_check").fetchall()
        finally:
            con.close()
    except sqlite3.DatabaseError as exc:
        raise Damaged(f"{path}: sqlite3 cannot check it: {exc}") from None
    if [r[0] for r in rows] != ["ok"]:
        raise Damaged(f"{path}: sqlite3's integrity check failed: "
                      + "; ".join(str(r[0]) for r in rows[:3]))
    return Verified(1, 0)


def verify_file(path, unfinished: bool = False) -> Verified:
    """Check one storage file (``.mcap`` or ``.db3``); raises :class:`Damaged`.

    ``unfinished``: a file whose recorder was killed: its last record may be
    partial (the recovery reads up to it), every whole chunk before is checked.
    """
    path = Path(path)
    if path.suffix == ".db3":
        # a killed recorder's database may hold a hot journal: until it is rolled back the
        # file is not whole, so sqlite's check would blame it; the recovery reads what
        # was committed, and says so (not verified here)
        return Verified(0, 1) if unfinished else _sqlite3(path)
    return _mcap(path, unfinished)


def verify_bag(path, unfinished: bool = False) -> Verified:
    """Check every storage file of the bag at ``path`` (a folder, or one file)."""
    path = Path(path)
    files = [path] if path.is_file() else sorted(path.glob("*.mcap")) + sorted(
        path.glob("*.db3"))
    total = Verified(0, 0)
    for f in files:
        v = verify_file(f, unfinished)
        total = Verified(total.checked + v.checked, total.unverified + v.unverified)
    return total
