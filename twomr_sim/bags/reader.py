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

from pathlib import Path

import numpy as np

from ..engine.timeseries import TRUTH_COLUMNS, columns as columns_of, voltage_columns
from . import columns
from twomr_control.contracts.interfaces import stamped_commands_topic

from .bag_source import BagError, BagSource, custom_data
from .pairing import PairingError, check_pairing, reference_rows, voltage_rows


#: Topic names of a bag written by ``twomr bringup --record``, relative to its namespace.
RELATIVE_TOPICS = {"odom": "odom", "cmd_vel": "cmd_vel", "wheel_voltages": "wheel_voltages",
                   "state": "controller_node", "ground_truth": "ground_truth/odom",
                   "applied": "applied_voltages"}
ODOMETRY = "nav_msgs/msg/Odometry"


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
    names.setdefault("stamped", stamped_commands_topic(names["wheel_voltages"]))
    return names


def pairing_problem(path, odom_stamps, answers, applied, present) -> None:
    """Raise :class:`~twomr_sim.bags.pairing.PairingError` where voltages and steps do not pair.

    The rule is :func:`~twomr_sim.bags.pairing.check_pairing`'s, on a lockstep
    bag (one that holds ``/clock``).
    """
    why = check_pairing(odom_stamps, answers, applied, lockstep="/clock" in present)
    if why is not None:
        raise PairingError(f"{path}: voltages and steps do not pair one-to-one: {why}")


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


#: A cmd_vel start this long before the first odometry is taken to be on another clock.
SAME_CLOCK_NS = 3600 * 1_000_000_000


def _open(path: Path, topics: dict | None):
    """Open the bag and find its run's topics: ``(BagSource, names)``; BagError, closed."""
    bag = BagSource(path)
    try:
        names = topic_names(path, bag.topics, topics)
        if names["odom"] not in bag.topics:
            raise BagError(f"{path}: no odometry topic {names['odom']!r} (topics: "
                           + ", ".join(sorted(bag.topics)) + ")")
    except BagError:
        bag.close()
        raise
    return bag, names


def load_messages(path, topics: dict | None = None) -> dict:
    """Every message of the topics a run needs, deserialized, keyed for joining.

    ``topics``: what :func:`topic_names` takes as ``given``.
    """
    path = Path(path)
    bag, names = _open(path, topics)
    st = names["state"].rstrip("/")
    state_topics = {k: f"{st}/{k}"
                    for k in ("reference", "error", "sigma", "gain", "u", "status")}
    present, decode = set(bag.topics), bag.decode
    try:
        wanted = {names["odom"], names["cmd_vel"], names["wheel_voltages"],
                  names["ground_truth"], names["stamped"], names["applied"],
                  *state_topics.values()} & present
        odom, odom_rec, state, cmd, volts = {}, {}, {k: {} for k in state_topics}, [], []
        truth, odom_all, answered, applied = {}, [], [], {}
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
                    odom_all.append(_stamp(msg))
                elif topic == names["stamped"]:
                    answered.append((_stamp(msg), vector3(msg)))
                elif topic == names["applied"]:
                    applied[_stamp(msg)] = vector3(msg)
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
    answers = answered or [(s, vector3(m)) for s, m in state["u"].items()]
    pairing_problem(path, odom_all, _arrays(answers) if answers else None,
                    _arrays(applied.items()) if applied else None, present)
    return {"names": names, "present": present, "wanted": wanted, "odom": odom,
            "applied": applied,
            "odom_rec": odom_rec, "state": state, "cmd": cmd, "volts": volts, "truth": truth,
            "cmd_start": cmd_start,
            "source": bag.note, "verified": bag.verified.describe()}


def controller_kind(state: dict):
    """Return the controller recorded in the bag's ~/status, or None."""
    if not state["status"]:
        return None
    return status_values(next(iter(state["status"].values()))).get("controller")


def status_values(msg) -> dict:
    """``{key: value}`` of the one DiagnosticStatus in a controller ~/status message."""
    return {kv.key: kv.value for kv in msg.status[0].values}


def _arrays(pairs) -> tuple:
    """``(stamps, values (n, N))`` of ``(stamp, (u1 .. uN))`` pairs."""
    pairs = list(pairs)
    return (np.array([p[0] for p in pairs], np.int64),
            np.array([p[1] for p in pairs], float).reshape(len(pairs), -1))


def load_run_columns(path, topics: dict | None = None) -> dict:
    """Read the numbers a run needs from the bag, topic by topic, as numpy columns.

    What :func:`load_messages` reads, without keeping a message object
    (:mod:`twomr_sim.bags.columns`): memory of about 100 bytes per message
    instead of about 2 KB; ``~/status`` is deserialized once (its first
    message names the controller).
    """
    path = Path(path)
    bag, names = _open(path, topics)
    st = names["state"].rstrip("/")
    state_topics = {k: f"{st}/{k}" for k in ("reference", "error", "sigma", "gain", "u")}
    status_topic = f"{st}/status"
    present = set(bag.topics)
    try:
        wanted = {names["odom"], names["cmd_vel"], names["wheel_voltages"],
                  names["ground_truth"], names["stamped"], names["applied"], status_topic,
                  *state_topics.values()} & present
        try:
            cols, firsts = columns.load_columns(
                bag, {t: bag.topics[t] for t in wanted},
                lambda raw, typ: deserialize(bag.decode, raw, typ), first={status_topic})
            status = None
            if status_topic in firsts:
                status = deserialize(bag.decode, firsts[status_topic][1], bag.topics[status_topic])
        except BagError:
            raise
        except Exception as exc:
            raise BagError(f"{path}: unreadable data (truncated or corrupted storage "
                           f"file?): {exc}") from None
    finally:
        bag.close()
    empty = {"stamp": np.zeros(0, np.int64), "rec": np.zeros(0, np.int64),
             "vals": np.zeros((0, 3))}
    odom = cols.get(names["odom"])
    if odom is None or not len(odom["stamp"]):
        raise BagError(f"{path}: topic {names['odom']!r} holds no messages")
    answers = cols.get(names["stamped"])
    applied = cols.get(names["applied"])
    if answers is None or not len(answers["stamp"]):
        answers = cols.get(state_topics["u"])
    pairing_problem(path, odom["stamp"],
                    None if answers is None else (answers["stamp"], answers["vals"]),
                    None if applied is None else (applied["stamp"], applied["vals"]), present)
    return {"names": names, "present": present, "wanted": wanted, "odom": odom,
            "applied": applied if applied is not None and len(applied["stamp"]) else None,
            "state": {k: cols.get(v, empty) for k, v in state_topics.items()},
            "status": status if status is not None and status.status else None,
            "truth": cols.get(names["ground_truth"]),
            "cmd": cols.get(names["cmd_vel"], empty),
            "volts": cols.get(names["wheel_voltages"], empty), "source": bag.note,
            "verified": bag.verified.describe()}


def read_run(path, topics: dict | None = None):
    """``(run, info)`` from the bag at ``path``.

    ``info`` says which topics were used and found, and the controller kind
    if the bag has the state topics.  Raises :class:`BagError`.

    Time ``t`` is the profile's time: 0 at the first ``cmd_vel`` (its stamp if
    stamped, else its record time), and odometry from before it (nodes
    starting up in real time) is left out; in lockstep that is the simulated
    time itself.  Without ``cmd_vel``, or with one on a clock that does not
    overlap the odometry's, ``t`` starts at the first odometry message.
    The numbers are read column by column (:func:`load_run_columns`), so a long
    bag costs about 100 bytes per message.
    """
    b = load_run_columns(path, topics)
    state, wanted = b["state"], b["wanted"]
    all_stamps, rows = columns.last_per_stamp(b["odom"])
    stamps, odom_rows = all_stamps, rows
    t0 = int(stamps[0])
    start = int(b["cmd"]["stamp"][0]) if len(b["cmd"]["stamp"]) else None
    # the same clock as the odometry's (not, say, sim time against wall time)
    if start is not None and stamps[0] - SAME_CLOCK_NS <= start <= stamps[-1]:
        t0 = start
        keep = stamps >= start
        stamps, odom_rows = stamps[keep], rows[keep]
    info = {"bag": str(path), "topics_found": sorted(wanted), "rows": len(stamps),
            "topics_looked_for": dict(b["names"]), "topics_present": sorted(b["present"]),
            "rows_before_profile": len(all_stamps) - len(stamps),
            "storage": b["source"], "recovered": b["source"].startswith("recovered"),
            "verified": b["verified"]}
    kind = None if b["status"] is None else status_values(b["status"]).get("controller")
    info["controller"] = kind
    n_wheels = _wheels(state["u"] if len(state["u"]["stamp"]) else b["applied"])
    info["wheels"] = n_wheels
    run = {c: np.full(len(stamps), np.nan) for c in columns_of(n_wheels)}
    volts = voltage_columns(n_wheels)
    v = b["odom"]["vals"][odom_rows]
    run["t"] = (stamps - t0) / 1e9
    run["x"], run["y"] = v[:, 0].copy(), v[:, 1].copy()
    qx, qy, qz, qw = v[:, 2], v[:, 3], v[:, 4], v[:, 5]
    run["theta"] = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    run["vx"], run["vy"], run["w"] = v[:, 6].copy(), v[:, 7].copy(), v[:, 8].copy()
    info["t0_ns"] = t0
    truth = b["truth"]
    info["ground_truth"] = truth is not None and len(truth["stamp"]) > 0
    if info["ground_truth"]:        # a simulated base's true pose, joined on the stamps
        for c in TRUTH_COLUMNS:
            run[c] = np.full(len(stamps), np.nan)
        found, tv = columns.join(stamps, truth)
        run["x_true"][found], run["y_true"][found] = tv[:, 0], tv[:, 1]
        run["theta_true"][found] = 2.0 * np.arctan2(tv[:, 4], tv[:, 5])
        run["vx_true"][found], run["vy_true"][found] = tv[:, 6], tv[:, 7]
        run["w_true"][found] = tv[:, 8]
    if len(state["reference"]["stamp"]):
        info["source"] = "controller state topics (joined on odometry stamps)"
        parts = [("reference", ("vx_d", "vy_d", "w_d")), ("error", ("e_vx", "e_vy", "e_w")),
                 ("u", volts)]
        if kind != "pid":
            parts.append(("sigma", ("sigma_vx", "sigma_vy", "sigma_w")))
        if kind == "aismc":
            parts.append(("gain", ("a_hat_vx", "a_hat_vy", "a_hat_w")))
        for topic, cols in parts:
            found, vals = columns.join(stamps, state[topic])
            for j, c in enumerate(cols):
                run[c][found] = vals[:, j]
        if b["applied"] is not None:     # what the plant held over [t_k, t_k+1), exactly
            found, vals = columns.join(stamps, b["applied"])
            for j, c in enumerate(volts):
                run[c][found] = vals[:, j]
            info["source"] += "; voltages as applied (applied_voltages)"
    else:
        info["source"] = "cmd_vel and wheel_voltages, paired by record time"
        rec = b["odom"]["rec"][odom_rows].astype(float)
        _hold(run, rec, b["cmd"], ("vx_d", "vy_d", "w_d"), reference_rows)
        _hold(run, rec, b["volts"], ("u1", "u2", "u3"), lambda o, v: voltage_rows(o, v)[0])
        for ch in ("vx", "vy", "w"):
            run["e_" + ch] = run[ch + "_d"] - run[ch]
    return run, info


def _wheels(col) -> int:
    """Return N, the wheels of a stamped-voltages column (JointState: its finite entries)."""
    if col is None or not len(col["stamp"]) or col["vals"].shape[1] == 3:
        return 3
    return int(np.isfinite(col["vals"][0]).sum())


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
    """Return the voltages of a stamped-voltages message (Vector3Stamped, or JointState effort)."""
    if hasattr(m, "effort"):                 # N != 3 wheels
        return tuple(float(v) for v in m.effort)
    return (m.vector.x, m.vector.y, m.vector.z)


def _hold(run, rec_times, col: dict, cols, rows) -> None:
    """Put a column's numbers onto the odometry rows by ``rows(odom, record times)``."""
    if not len(col["rec"]) or not len(rec_times):
        return
    idx = rows(rec_times, col["rec"])
    ok = idx >= 0
    for j, c in enumerate(cols):
        run[c][ok] = col["vals"][idx[ok], j]
