"""``twomr rerun``: feed a bag's odometry and references through the controller core.

No DDS: the recorded inputs go straight into
:func:`twomr_control.laws.controllers.make_controller`, step by step, with the
node's own timing rule (:func:`twomr_control.laws.controllers.event_dt`), and the
voltages it computes are compared with the recorded ones.

With a bag of this project the controller's state topics say, for every
step, which odometry stamp and which reference it used and whether it was
holding 0 V, so the rerun repeats the node's arithmetic exactly, whatever
order the recorder received the messages in.  A bag without them (recorded
on a robot with ``ros2 bag record /odom /cmd_vel /wheel_voltages``) is
rerun approximately: each odometry message with the latest cmd_vel recorded
before it, compared with the first wheel_voltages recorded after it.
"""

from __future__ import annotations

import math

import numpy as np

from twomr_control.laws.controllers import event_dt, make_controller
from twomr_control.robot.kinematics import quaternion_yaw

from .pairing import reference_rows, voltage_rows
from .reader import load_messages, twist3, vector3, controller_kind, status_values


def _odom_twist(m):
    """Body twist (vx, vy, w) of an Odometry message."""
    return twist3(m.twist)             # Odometry.twist is a TwistWithCovariance


def _odom_pose(m):
    """Pose (x, y, theta) of an Odometry message, read as controller_node reads it."""
    p, q = m.pose.pose.position, m.pose.pose.orientation
    return float(p.x), float(p.y), quaternion_yaw(q.x, q.y, q.z, q.w)


def steps_from_bag(path, topics=None):
    """Read ``(steps, info)``: ``[(stamp_ns, z, z_d or None, u_recorded, pose)]`` in stamp order.

    ``z_d`` None marks a step where the node held 0 V; ``z`` None a hold that
    answered no odometry (the watchdog's), which only matters for the next
    step's ``dt``.  ``pose`` is the odometry's pose (``integral_error: pose``).
    """
    b = load_messages(path, topics)
    odom, state = b["odom"], b["state"]
    steps = []
    if state["reference"]:
        mode = "exact: controller state topics joined on odometry stamps"
        for s in sorted(state["status"]):
            st = status_values(state["status"][s])
            if s not in odom:
                if st.get("holding") == "true":
                    steps.append((s, None, None, None, None))   # a watchdog hold
                continue
            z, pose = _odom_twist(odom[s]), _odom_pose(odom[s])
            if st.get("holding") == "true":
                steps.append((s, z, None, (0.0, 0.0, 0.0), pose))
            elif s in state["reference"] and s in state["u"]:
                steps.append((s, z, twist3(state["reference"][s]), vector3(state["u"][s]),
                              pose))
    else:
        mode = "approximate: cmd_vel and wheel_voltages matched by record time"
        stamps = sorted(odom)
        rec = [b["odom_rec"][s] for s in stamps]
        ref = reference_rows(rec, [t for t, _ in b["cmd"]])
        volt, answers = voltage_rows(rec, [t for t, _ in b["volts"]])
        for k, s in enumerate(stamps):
            if answers[k]:          # an odometry with no answer of its own is skipped
                steps.append((s, _odom_twist(odom[s]), b["cmd"][ref[k]][1] if ref[k] >= 0
                              else None, b["volts"][volt[k]][1], _odom_pose(odom[s])))
    info = {"mode": mode, "controller": controller_kind(state), "steps": len(steps),
            "limited_reference": bool(state["reference"]), "storage": b["source"]}
    return steps, info


#: The reference limits (controller_node), which the recorded ~/reference has been through.
LIMITS = ("max_velocity", "max_acceleration", "max_deceleration", "max_jerk")


def rerun(steps, controller_values: dict, limited: bool = False):
    """Recompute the voltages of ``steps``; returns ``(u_new, u_recorded)`` arrays (n, N).

    ``limited``: the steps' references are the recorded ``~/reference``, the
    reference the law used after any reference limits, so they are taken as
    they are (the limits are not applied twice; to try other limits, replay
    the bag's cmd_vel into a controller instead).  References from cmd_vel
    go through the limits of ``controller_values``.
    """
    if limited:
        controller_values = dict(controller_values, **{k: (0.0, 0.0, 0.0) for k in LIMITS})
    ctrl = make_controller(controller_values)
    period = controller_values["control_period"]
    last, holding = None, True          # the node starts out holding ("no odometry yet")
    new, old = [], []
    for stamp, z, z_d, u_rec, pose in steps:
        if z is None:                   # held without answering: only the state changes
            holding = True
            ctrl.hold()
            continue
        if z_d is None:
            u = (0.0,) * ctrl.n_wheels
            holding = True
            ctrl.hold()
        else:
            u = ctrl.update(z, z_d, event_dt(stamp, last, holding, period), pose).u
            holding = False
        last = stamp
        new.append(u)
        old.append(u_rec)
    n = ctrl.n_wheels
    return np.array(new, dtype=float).reshape(-1, n), np.array(old, dtype=float).reshape(-1, n)


def compare(u_new, u_rec) -> dict:
    """Max and RMS difference per wheel [V]."""
    d = u_new - u_rec
    return {"max_abs_diff": [float(np.max(np.abs(d[:, i]))) if len(d) else math.nan
                             for i in range(u_new.shape[1])],
            "rms_diff": [float(np.sqrt(np.mean(d[:, i] ** 2))) if len(d) else math.nan
                         for i in range(u_new.shape[1])]}


def controller_values(bag, info: dict, params=None, controller=None) -> tuple:
    """``(values, source)``: the controller parameters a rerun of ``bag`` uses.

    In order: ``params`` (a file, to try other gains on recorded data), else
    the params file and overrides bring-up stored in the bag's metadata, with
    the controller kind the bag recorded; ``controller`` overrides the kind.
    Raises :class:`twomr_control.parameters.config.ConfigError` (bad params) or
    :class:`BagError` (nothing stored and no ``params``).
    """
    from twomr_control.parameters.config import load_scenario, params_paths

    from .bag_source import BagError, stored_scenario
    if params:
        values = load_scenario(params).controller
        source = " + ".join(str(p) for p in params_paths(params))
    else:
        scenario = stored_scenario(bag)
        if scenario is None:
            raise BagError(f"{bag}: holds no params (not written by twomr bringup); "
                           "give --params FILE")
        values, source = scenario.controller, "the params stored in the bag"
        if info["controller"]:
            values = dict(values, controller=info["controller"])
    if controller:
        values = dict(values, controller=controller)
    return values, source
