"""A bag opened for reading: its messages, what it stores about itself, a killed recorder's.

Pure of rclpy (``rosbags``).  :class:`BagSource` reads a rosbag2 bag (mcap or
sqlite3) or, where the recorder was killed before it wrote ``metadata.yaml``
or the storage file is cut short, what the storage file holds up to the
damage (:mod:`twomr_sim.bags.recovery`), and says which; :func:`custom_data`
and :func:`stored_scenario` read what ``twomr bringup --record`` stored in
the bag's metadata.  Every problem is a :class:`BagError` naming the file.
"""

from __future__ import annotations

import contextlib
import contextvars
import sqlite3
from pathlib import Path

from .mcap_blocks import Unsupported, blocks

__all__ = ["BagDamaged", "BagError", "BagSource", "SALVAGE_HINT", "custom_data", "salvaging",
           "stored_scenario"]

#: Whether bags opened now are salvaged (``--salvage``): see :func:`salvaging`.
_SALVAGE = contextvars.ContextVar("twomr_salvage", default=False)
#: What a refusal of a damaged bag adds: the way to use what is intact.
SALVAGE_HINT = "(--salvage uses what is intact and says what it left out)"


@contextlib.contextmanager
def salvaging(on: bool = True):
    """Within it, a damaged bag is salvaged instead of refused (a command's ``--salvage``).

    Every :class:`BagSource` opened inside then takes the intact chunks of a
    damaged mcap file (a chunk whose CRC fails is left out, as is a tail cut
    short) and says in its ``note`` what it left out; without it a damaged
    bag is refused (:class:`BagDamaged`).
    """
    token = _SALVAGE.set(bool(on))
    try:
        yield
    finally:
        _SALVAGE.reset(token)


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


def _messages_crc(path) -> dict | None:
    """Return the message CRCs an sqlite3 bag's recorder stored (integrity.MESSAGES_CRC)."""
    import json
    from .integrity import MESSAGES_CRC
    text = custom_data(path).get(MESSAGES_CRC) if Path(path).is_dir() else None
    if text is None:
        return None
    try:
        return {str(k): (int(v[0]), int(v[1])) for k, v in json.loads(text).items()}
    except (ValueError, TypeError, IndexError, AttributeError):
        raise BagDamaged(f"{path}/metadata.yaml: its {MESSAGES_CRC} is not the recorder's "
                         "JSON (damaged?)") from None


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
        salvage = _SALVAGE.get()
        verified = None          # the storage's checks, where they ran already
        if path.is_dir() and not (path / "metadata.yaml").exists():
            self._recover(path, "no metadata.yaml: the recorder was killed before closing "
                          "the bag", salvage=salvage)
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
                # a metadata.yaml says the recorder closed the bag: a storage file that
                # does not open and fails its checks (a copy cut short) is damage, not a
                # killed recorder's bag; one that passes them holds what rosbags cannot
                # read (an unknown type, say), which the scan finds and says
                from .integrity import Damaged, verify_bag
                try:
                    verified = verify_bag(path, messages_crc=_messages_crc(path))
                except Damaged as damage:
                    if not salvage:
                        raise BagDamaged(f"{damage}; its metadata.yaml says the recorder "
                                         f"closed it, so this is damage {SALVAGE_HINT}"
                                         ) from None
                    self._recover(path, f"salvaged: {damage}", why, salvage=True)
                else:
                    self._recover(path, "its storage file passes its checks, but rosbags "
                                  "cannot open it", why)
            else:
                self.topics = {c.topic: c.msgtype for c in self._reader.connections}
                self.start_time = self._reader.start_time
                self.end_time = self._reader.end_time
                self.decode = self._reader.deserialize
                self.recovered = False
                self.note = str(path)
        from .integrity import Damaged, verify_bag
        try:          # before any message is used: a damaged chunk still decodes
            #: what the storage's checksums said (:class:`~twomr_sim.bags.integrity.Verified`,
            #: or for a salvaged bag its :class:`~twomr_sim.bags.recovery.Salvage`)
            if self.salvage is not None:
                verified = self.salvage
            elif verified is None:
                verified = verify_bag(path, unfinished=self.recovered,
                                      messages_crc=_messages_crc(path))
            self.verified = verified
        except Damaged as exc:
            self.close()
            self._reader = None
            from .recovery import storage_file
            if not salvage:
                raise BagDamaged(f"{exc}; the bag was not used {SALVAGE_HINT}") from None
            f = storage_file(path)
            if f is None or f.suffix != ".mcap":
                raise BagDamaged(f"{exc}; the bag was not used (only mcap bags are "
                                 "salvaged)") from None
            self._recover(path, f"salvaged: {exc}", salvage=True)
            self.verified = self.salvage
        except OSError as exc:
            self.close()
            raise BagError(f"{path}: cannot read its storage: {exc.strerror}") from None
        unknown = sorted({t for t in self.topics.values() if t not in store.types and (
            self._reader is None or t not in self._reader.typestore.types)})
        if unknown:
            self.close()
            raise BagError(f"{path}: unknown message type(s) " + ", ".join(unknown))

    #: a salvage's :class:`~twomr_sim.bags.recovery.Salvage`, or None when not salvaged
    salvage = None

    def _recover(self, path, how: str, refused: str | None = None,
                 salvage: bool = False) -> None:
        """Take the messages a storage file holds up to where it ends or is damaged.

        ``salvage``: leave out each chunk whose CRC fails (:func:`recovery.scan_mcap`)
        and say so in ``note``.
        """
        from .recovery import Salvage, scan
        found = Salvage() if salvage else None
        try:
            f, self._msgs = scan(path, found)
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
        if found is not None:
            self.salvage = found
            self.note += ("; left out: " + "; ".join(found.left_out)) if found.left_out \
                else "; nothing left out"

    def messages(self, wanted, start=None, stop=None):
        if self._reader is None:
            return (m for m in self._msgs if m[0] in wanted
                    and (start is None or m[2] >= start) and (stop is None or m[2] < stop))
        conns = [c for c in self._reader.connections if c.topic in wanted]
        return self._checked(self._reader.messages(connections=conns, start=start, stop=stop))

    def chunk_blocks(self, wanted):
        """Blocks of the mcap chunks, decompressed (:func:`twomr_sim.bags.mcap_blocks.blocks`).

        Raises :class:`~twomr_sim.bags.mcap_blocks.Unsupported` for a bag
        that is not read that way (recovered, sqlite3 files):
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
