"""Read a rosbag2 bag (mcap or sqlite3) into a run dict, with ``rosbags`` (no rclpy).

A *run* has one row per control step (see :mod:`twomr_sim.engine.timeseries`).
Rows are the odometry messages, keyed by their header stamps; the
controller's state topics (``controller_node/reference``, ``/error`` ...)
carry the stamp of the odometry they answer, so they are joined on it,
whatever order the recorder happened to receive them in.  A bag without the
state topics (``ros2 bag record`` on a robot with another controller) still
gives a run: the reference comes from ``cmd_vel`` and the voltages from
``wheel_voltages``, paired with the odometry by record time as
:mod:`twomr_sim.bags.pairing` states.
"""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path

import numpy as np

from ..engine.timeseries import COLUMNS
from .pairing import reference_rows, voltage_rows


class BagError(ValueError):
    """A bag that cannot be read as asked; ``str()`` names the file and the problem."""


#: Topic names of a bag written by ``twomr bringup --record``, relative to its namespace.
RELATIVE_TOPICS = {"odom": "odom", "cmd_vel": "cmd_vel", "wheel_voltages": "wheel_voltages",
                   "state": "controller_node", "ground_truth": "ground_truth/odom"}
ODOMETRY = "nav_msgs/msg/Odometry"
#: Columns a run from a bag with ``ground_truth/odom`` has beside :data:`COLUMNS`.
TRUTH_COLUMNS = ("x_true", "y_true", "theta_true")


def topic_names(path, present: dict, given: dict | None = None) -> dict:
    """Find the topics of a run in a bag: ``{odom, cmd_vel, wheel_voltages, state}``.

    ``given`` may name any of them (``--odom-topic`` ...) and a ``namespace``;
    the rest come from the namespace: the one given, else the one twomr
    bring-up stored in the bag (``twomr.namespace``), else the namespace of
    the bag's one odometry topic named ``<ns>/odom``.  A bag holding several
    robots' odometry and no namespace chosen raises :class:`BagError`
    listing them.
    """
    given = {k: v for k, v in (given or {}).items() if v is not None}
    ns = given.pop("namespace", None)
    if ns is None:
        ns = custom_data(path).get("twomr.namespace")
    if ns is None and "odom" not in given:
        odoms = sorted(t for t, typ in present.items() if typ == ODOMETRY)
        # (a simulated base's ground_truth/odom is not another robot's odometry)
        ours = [t for t in odoms if t.endswith("/odom") and not t.endswith("ground_truth/odom")]
        if len(ours) > 1:
            raise BagError(f"{path}: holds the odometry of several robots ("
                           + ", ".join(ours) + "); choose one with --namespace "
                           + " or ".join(repr(t[:-len("/odom")] or "/") for t in ours))
        if ours:
            ns = ours[0][:-len("/odom")]
        elif len(odoms) == 1:          # a robot's own name for it, e.g. /odometry/filtered
            given["odom"] = odoms[0]
    ns = (ns or "").rstrip("/")
    names = {k: f"{ns}/{rel}" for k, rel in RELATIVE_TOPICS.items()}
    names.update(given)
    return names


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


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


#: A cmd_vel start this long before the first odometry is taken to be on another clock.
SAME_CLOCK_NS = 3600 * 1_000_000_000


def stored_scenario(path, meta: dict | None = None):
    """Return the scenario a twomr bag was recorded with (params file, overrides), or None.

    Raises :class:`twomr_control.config.ConfigError` if they are stored but not
    valid for this version of the package.
    """
    import json

    from twomr_control.config import load_scenario
    meta = custom_data(path) if meta is None else meta
    if "twomr.params" not in meta:
        return None
    return load_scenario(f"{path}[metadata twomr.params]", meta["twomr.params"],
                         overrides=json.loads(meta.get("twomr.overrides", "{}")),
                         overrides_source=f"{path}[metadata twomr.overrides]")


def load_messages(path, topics: dict | None = None) -> dict:
    """Every message of the topics a run needs, deserialized, keyed for joining.

    ``topics``: what :func:`topic_names` takes as ``given``.
    """
    path = Path(path)
    bag = BagSource(path)
    try:
        names = topic_names(path, bag.topics, topics)
    except BagError:
        bag.close()
        raise
    st = names["state"].rstrip("/")
    state_topics = {k: f"{st}/{k}"
                    for k in ("reference", "error", "sigma", "gain", "u", "status")}
    present, decode = set(bag.topics), bag.decode
    try:
        if names["odom"] not in present:
            raise BagError(f"{path}: no odometry topic {names['odom']!r} (topics: "
                           + ", ".join(sorted(present)) + ")")
        wanted = {names["odom"], names["cmd_vel"], names["wheel_voltages"],
                  names["ground_truth"], *state_topics.values()} & present
        odom, odom_rec, state, cmd, volts = {}, {}, {k: {} for k in state_topics}, [], []
        truth = {}
        cmd_start = None
        by_topic = {v: k for k, v in state_topics.items()}
        try:
            for topic, msgtype, t_rec, raw in bag.messages(wanted):
                msg = deserialize(decode, raw, msgtype)
                if msg is None:
                    continue
                if topic == names["odom"]:
                    odom[_stamp(msg)] = msg
                    odom_rec[_stamp(msg)] = t_rec
                elif topic in by_topic:
                    state[by_topic[topic]][_stamp(msg)] = msg
                elif topic == names["ground_truth"]:
                    truth[_stamp(msg)] = msg
                elif topic == names["cmd_vel"]:
                    stamped = hasattr(msg, "twist")
                    tw = msg.twist if stamped else msg
                    if not cmd:     # the profile's t = 0: its stamp, or its record time
                        cmd_start = _stamp(msg) if stamped else t_rec
                    cmd.append((t_rec, (tw.linear.x, tw.linear.y, tw.angular.z)))
                elif topic == names["wheel_voltages"]:
                    if len(msg.data) == 3:
                        volts.append((t_rec, tuple(float(x) for x in msg.data)))
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"{path}: unreadable data after {len(odom)} odometry messages "
                           f"(truncated or corrupted storage file?): {exc}") from None
    finally:
        bag.close()
    if not odom:
        raise BagError(f"{path}: topic {names['odom']!r} holds no messages")
    return {"names": names, "present": present, "wanted": wanted, "odom": odom,
            "odom_rec": odom_rec, "state": state, "cmd": cmd, "volts": volts, "truth": truth,
            "cmd_start": cmd_start,
            "source": bag.note}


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
            from .recovery import scan
            try:
                f, self._msgs = scan(path)
            except (ValueError, OSError, sqlite3.DatabaseError) as exc:
                raise BagError(f"{path}: {exc}") from None
            if not self._msgs:
                raise BagError(f"{path}: no metadata.yaml (the recorder did not close it) "
                               f"and no message recoverable from {f.name}")
            self.topics = {m[0]: m[1] for m in self._msgs}
            self.start_time = self._msgs[0][2]
            self.recovered = True
            self.note = (f"recovered {len(self._msgs)} messages from {f.name} (no "
                         "metadata.yaml: the recorder was killed before closing the bag)")
        else:
            try:
                self._reader = AnyReader([path], default_typestore=store)
                self._reader.open()
            except Exception as exc:  # rosbags raises several kinds for broken bags
                raise BagError(f"{path}: cannot open as a rosbag2 bag: {exc}") from None
            self.topics = {c.topic: c.msgtype for c in self._reader.connections}
            self.start_time = self._reader.start_time
            self.decode = self._reader.deserialize
            self.recovered = False
            self.note = str(path)
        unknown = sorted({t for t in self.topics.values() if t not in store.types and (
            self._reader is None or t not in self._reader.typestore.types)})
        if unknown:
            self.close()
            raise BagError(f"{path}: unknown message type(s) " + ", ".join(unknown))

    def messages(self, wanted, start=None, stop=None):
        if self._reader is None:
            return (m for m in self._msgs if m[0] in wanted
                    and (start is None or m[2] >= start) and (stop is None or m[2] < stop))
        conns = [c for c in self._reader.connections if c.topic in wanted]
        return self._checked(self._reader.messages(connections=conns, start=start, stop=stop))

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


def controller_kind(state: dict):
    """Return the controller recorded in the bag's ~/status, or None."""
    if not state["status"]:
        return None
    return status_values(next(iter(state["status"].values()))).get("controller")


def status_values(msg) -> dict:
    """``{key: value}`` of the one DiagnosticStatus in a controller ~/status message."""
    return {kv.key: kv.value for kv in msg.status[0].values}


def read_run(path, topics: dict | None = None):
    """``(run, info)`` from the bag at ``path``.

    ``info`` says which topics were used and found, and the controller kind
    if the bag has the state topics.  Raises :class:`BagError`.

    Time ``t`` is the profile's time: 0 at the first ``cmd_vel`` (its stamp if
    stamped, else its record time), and odometry from before it (nodes
    starting up in real time) is left out; in lockstep that is the simulated
    time itself.  Without ``cmd_vel``, or with one on a clock that does not
    overlap the odometry's, ``t`` starts at the first odometry message.
    """
    b = load_messages(path, topics)
    odom, state, cmd, volts, odom_rec = b["odom"], b["state"], b["cmd"], b["volts"], \
        b["odom_rec"]
    wanted = b["wanted"]
    stamps = sorted(odom)
    t0 = stamps[0]
    start = b["cmd_start"]
    # the same clock as the odometry's (not, say, sim time against wall time)
    if start is not None and stamps[0] - SAME_CLOCK_NS <= start <= stamps[-1]:
        t0 = start
        stamps = [s for s in stamps if s >= start]
    info = {"bag": str(path), "topics_found": sorted(wanted), "rows": len(stamps),
            "topics_looked_for": dict(b["names"]), "topics_present": sorted(b["present"]),
            "rows_before_profile": len(odom) - len(stamps),
            "storage": b["source"], "recovered": b["source"].startswith("recovered")}
    kind = controller_kind(state)
    info["controller"] = kind
    run = {c: np.full(len(stamps), np.nan) for c in COLUMNS}
    for i, s in enumerate(stamps):
        m = odom[s]
        run["t"][i] = (s - t0) / 1e9
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        run["x"][i], run["y"][i] = p.x, p.y
        run["theta"][i] = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        run["vx"][i], run["vy"][i], run["w"][i] = tw.linear.x, tw.linear.y, tw.angular.z
    info["t0_ns"] = t0
    info["ground_truth"] = bool(b["truth"])
    if b["truth"]:                  # a simulated base's true pose, joined on the stamps
        for c in TRUTH_COLUMNS:
            run[c] = np.full(len(stamps), np.nan)
        for i, s in enumerate(stamps):
            m = b["truth"].get(s)
            if m is not None:
                p, q = m.pose.pose.position, m.pose.pose.orientation
                run["x_true"][i], run["y_true"][i] = p.x, p.y
                run["theta_true"][i] = 2.0 * math.atan2(q.z, q.w)
    if state["reference"]:
        info["source"] = "controller state topics (joined on odometry stamps)"
        _fill(run, stamps, state["reference"], ("vx_d", "vy_d", "w_d"), twist3)
        _fill(run, stamps, state["error"], ("e_vx", "e_vy", "e_w"), twist3)
        if kind != "pid":
            _fill(run, stamps, state["sigma"], ("sigma_vx", "sigma_vy", "sigma_w"), twist3)
        if kind == "aismc":
            _fill(run, stamps, state["gain"], ("a_hat_vx", "a_hat_vy", "a_hat_w"), accel3)
        _fill(run, stamps, state["u"], ("u1", "u2", "u3"), vector3)
    else:
        info["source"] = "cmd_vel and wheel_voltages, paired by record time"
        rec = np.array([odom_rec.get(s, np.nan) for s in stamps], dtype=float)
        _hold(run, rec, cmd, ("vx_d", "vy_d", "w_d"), reference_rows)
        _hold(run, rec, volts, ("u1", "u2", "u3"), lambda o, v: voltage_rows(o, v)[0])
        for ch in ("vx", "vy", "w"):
            run["e_" + ch] = run[ch + "_d"] - run[ch]
    return run, info


def deserialize(deserialize_cdr, raw, msgtype):
    """CDR bytes to a message, tolerant of trailing bytes after the message.

    rclpy's ``serialize_message`` (Fast-CDR) pads some messages, e.g. one
    that ends in an empty ``float64[]``, to a multiple of 8 bytes; rosbags'
    deserializer insists that the buffer ends with the message.  The bytes
    after the message carry nothing, so up to 7 of them are cut off and the
    message read again.  Returns None if it still cannot be read.
    """
    raw = bytes(raw)
    for cut in range(8):
        try:
            return deserialize_cdr(raw[:len(raw) - cut] if cut else raw, msgtype)
        except Exception:
            continue
    return None


def twist3(m):
    return (m.twist.linear.x, m.twist.linear.y, m.twist.angular.z)


def accel3(m):
    return (m.accel.linear.x, m.accel.linear.y, m.accel.angular.z)


def vector3(m):
    return (m.vector.x, m.vector.y, m.vector.z)


def _fill(run, stamps, msgs: dict, cols, get):
    for i, s in enumerate(stamps):
        m = msgs.get(s)
        if m is not None:
            for c, v in zip(cols, get(m)):
                run[c][i] = v


def _hold(run, rec_times, series, cols, rows) -> None:
    """Put ``[(record time, 3-tuple)]`` onto the odometry rows by ``rows(odom, times)``."""
    if not series or not len(rec_times):
        return
    times = np.array([t for t, _ in series])
    vals = np.array([v for _, v in series], dtype=float)
    idx = rows(rec_times, times)
    ok = idx >= 0
    for j, c in enumerate(cols):
        run[c][ok] = vals[idx[ok], j]
