"""A bag opened for reading: its messages, what it stores about itself, a killed recorder's.

Pure of rclpy (``rosbags``).  :class:`BagSource` reads a rosbag2 bag (mcap or
sqlite3) or, where the recorder was killed before it wrote ``metadata.yaml``
or the storage file is cut short, what the storage file holds up to the
damage (:mod:`twomr_sim.bags.recovery`), and says which; :func:`custom_data`
and :func:`stored_scenario` read what ``twomr bringup --record`` stored in
the bag's metadata.  Every problem is a :class:`BagError` naming the file.
"""

from __future__ import annotations

import sqlite3
from pathlib import Path

from .mcap_blocks import Unsupported, blocks

__all__ = ["BagDamaged", "BagError", "BagSource", "custom_data", "stored_scenario"]


class BagError(ValueError):
    """A bag that cannot be read as asked; ``str()`` names the file and the problem."""


class BagDamaged(BagError):
    """A bag whose storage does not prove itself (a chunk's CRC, sqlite3's check): exit 1."""


def custom_data(path) -> dict:
    """Return the bag's ``custom_data`` from metadata.yaml (twomr stores its params there).

    Empty for a single-file bag or a bag without metadata.
    """
    import yaml
    meta = Path(path) / "metadata.yaml"
    if not meta.is_file():
        return {}
    try:
        info = yaml.safe_load(meta.read_text()) or {}
    except yaml.YAMLError as exc:
        raise BagError(f"{meta}: not valid YAML: {exc}") from None
    data = (info.get("rosbag2_bagfile_information") or {}).get("custom_data") or {}
    return {str(k): str(v) for k, v in data.items()}


def stored_scenario(path, meta: dict | None = None):
    """Return the scenario a twomr bag was recorded with (params file, overrides), or None.

    Raises :class:`twomr_control.parameters.config.ConfigError` if they are stored but not
    valid for this version of the package.
    """
    import json

    from twomr_control.parameters.config import load_scenario
    meta = custom_data(path) if meta is None else meta
    if "twomr.params" not in meta:
        return None
    return load_scenario(f"{path}[metadata twomr.params]", meta["twomr.params"],
                         overrides=json.loads(meta.get("twomr.overrides", "{}")),
                         overrides_source=f"{path}[metadata twomr.overrides]",
                         namespace=meta.get("twomr.namespace", ""))


class BagSource:
    """Messages of a bag, or of what a killed recorder left (no ``metadata.yaml``).

    ``topics``: ``{topic: type}``; ``messages(wanted, start, stop)`` yields
    ``(topic, type, record time ns, cdr)`` in time order; ``decode(raw,
    type)`` is the rosbags deserializer; ``note`` says where the messages
    came from.  Raises :class:`BagError` for anything unreadable.
    """

    def __init__(self, path):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
        self.path = path = Path(path)
        store = get_typestore(Stores.ROS2_JAZZY)
        self.decode = store.deserialize_cdr
        self._reader = None
        if not path.exists():
            raise BagError(f"{path}: no such bag (file or folder)")
        if path.is_dir() and not (path / "metadata.yaml").exists():
            self._recover(path, "no metadata.yaml: the recorder was killed before closing "
                          "the bag")
        else:
            try:
                self._reader = AnyReader([path], default_typestore=store)
                self._reader.open()
            except Exception as exc:  # rosbags raises several kinds for broken bags
                self._reader = None
                why = f"{path}: cannot open as a rosbag2 bag: {exc}"
                from .recovery import storage_file
                if not path.is_dir() or storage_file(path) is None:
                    raise BagError(why) from None
                # a metadata.yaml beside a storage file that does not open (truncated, a
                # copy cut short): what the file holds up to the damage, said so
                self._recover(path, "its metadata.yaml is there, but the storage file "
                              "does not open as a whole (truncated?)", why)
            else:
                self.topics = {c.topic: c.msgtype for c in self._reader.connections}
                self.start_time = self._reader.start_time
                self.end_time = self._reader.end_time
                self.decode = self._reader.deserialize
                self.recovered = False
                self.note = str(path)
        from .integrity import Damaged, verify_bag
        try:          # before any message is used: a damaged chunk still decodes
            #: what the storage's checksums said (:class:`~twomr_sim.bags.integrity.Verified`)
            self.verified = verify_bag(path, unfinished=self.recovered)
        except Damaged as exc:
            self.close()
            raise BagDamaged(f"{exc}; the bag was not used") from None
        except OSError as exc:
            self.close()
            raise BagError(f"{path}: cannot read its storage: {exc.strerror}") from None
        unknown = sorted({t for t in self.topics.values() if t not in store.types and (
            self._reader is None or t not in self._reader.typestore.types)})
        if unknown:
            self.close()
            raise BagError(f"{path}: unknown message type(s) " + ", ".join(unknown))

    def _recover(self, path, how: str, refused: str | None = None) -> None:
        """Take the messages a storage file holds up to where it ends or is damaged."""
        from .recovery import scan
        try:
            f, self._msgs = scan(path)
        except (ValueError, OSError, sqlite3.DatabaseError) as exc:
            why = " ".join(str(exc).split())
            raise BagError(refused or (why if why.startswith(str(path)) else
                                       f"{path}: {why}")) from None
        if not self._msgs:
            raise BagError(refused or f"{path}: no metadata.yaml (the recorder did not close "
                           f"it) and no message recoverable from {f.name}")
        self.topics = {m[0]: m[1] for m in self._msgs}
        self.start_time = self._msgs[0][2]
        self.end_time = max(m[2] for m in self._msgs)
        self.recovered = True
        self.note = f"recovered {len(self._msgs)} messages from {f.name} ({how})"

    def messages(self, wanted, start=None, stop=None):
        if self._reader is None:
            return (m for m in self._msgs if m[0] in wanted
                    and (start is None or m[2] >= start) and (stop is None or m[2] < stop))
        conns = [c for c in self._reader.connections if c.topic in wanted]
        return self._checked(self._reader.messages(connections=conns, start=start, stop=stop))

    def chunk_blocks(self, wanted):
        """Blocks of the uncompressed mcap chunks (:func:`twomr_sim.bags.mcap_blocks.blocks`).

        Raises :class:`~twomr_sim.bags.mcap_blocks.Unsupported` for a bag
        that is not read that way (recovered, sqlite3, compressed files):
        read :meth:`messages` instead.
        """
        from rosbags.rosbag2.storage_mcap import McapReader
        if self._reader is None:
            raise Unsupported("a recovered bag")
        storages = [st for r in self._reader.readers
                    for st in getattr(r.storage, "storages", [r.storage])]
        if not storages or not all(isinstance(st, McapReader) for st in storages):
            raise Unsupported("not mcap storage")
        return blocks([st.path for st in storages], wanted)

    def _checked(self, records):
        """Yield ``(topic, type, t, raw)``; a storage error mid-bag becomes a BagError."""
        n = 0
        try:
            for c, t, raw in records:
                n += 1
                yield c.topic, c.msgtype, t, raw
        except Exception as exc:     # rosbags ReaderError, struct and overflow errors...
            raise BagError(f"{self.path}: unreadable data after {n} messages (truncated or "
                           f"corrupted storage file?): {exc}") from None

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
