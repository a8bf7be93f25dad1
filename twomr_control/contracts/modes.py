"""The modes of a twomr run: what decides which topics and services each process has.

Pure module (standard library only).  A run's mode is a set of the flags of
:data:`MODE_FLAGS` (:func:`graph_mode` of its parameter values and bring-up's
``--lockstep`` / ``--record``); :data:`ENDPOINT_WHEN` says which endpoint of
:mod:`.interfaces` needs which flags, and
:func:`twomr_control.contracts.interfaces.node_interfaces` keeps those of one mode
(the least-privilege policy of that run, security.md).
"""

from __future__ import annotations

__all__ = ["ENDPOINT_WHEN", "EVERY_MODE", "MODE_FLAGS", "STALL_WATCH", "describe_mode",
           "graph_mode", "holds"]


#: What a run's graph depends on besides its namespace and commands_topic: each flag of
#: a mode (:func:`graph_mode`), and the setting that turns it on.
MODE_FLAGS = {
    "lockstep": "twomr bringup --lockstep (plant_node.lockstep)",
    "real_time": "a run without --lockstep",
    "record": "twomr bringup --record (its recorder, and the nodes it starts paused)",
    "odom_measurement": "controller_node.measurement odom",
    "joint_states": "controller_node.measurement joint_states",
    "plant_odom": "plant_node.publish_odom",
    "plant_joint_states": "plant_node.publish_joint_states",
    "plant_tf": "plant_node.publish_tf",
    "ground_truth": "plant_node.publish_ground_truth",
    "description": "plant_node.publish_robot_description",
    "stamped_answers": "plant_node.lockstep_answers stamped, in lockstep",
    "plain_answers": "the plant reads the plain voltages (real time, or lockstep_answers "
                     "plain)",
    "controller_tf": "controller_node.publish_tf (with measurement joint_states)",
    "publish_state": "controller_node.publish_state",
    "controller_clock": "controller_node.use_sim_time (lockstep sets it)",
    "trajectory_clock": "trajectory_node.publish_on_clock or use_sim_time (lockstep sets "
                        "publish_on_clock)",
}

#: A node's topics and services that exist only in some modes:
#: ``(node, kind, name as the node creates it) -> flags that must all hold``.
#: Everything of :data:`TOPICS` and :data:`SERVICES` not listed here a node has in
#: every mode; ``~/`` topics the controller publishes need ``publish_state``.
ENDPOINT_WHEN = {
    ("plant_node", "publish", "odom"): ("plant_odom",),
    ("plant_node", "publish", "joint_states"): ("plant_joint_states",),
    ("plant_node", "publish", "/tf"): ("plant_tf",),
    ("plant_node", "publish", "ground_truth/odom"): ("ground_truth",),
    ("plant_node", "publish", "robot_description"): ("description",),
    ("plant_node", "publish", "/clock"): ("lockstep",),
    ("plant_node", "subscribe", "wheel_voltages"): ("plain_answers",),
    ("plant_node", "subscribe", "wheel_voltages_stamped"): ("stamped_answers",),
    ("controller_node", "publish", "odom"): ("joint_states",),
    ("controller_node", "publish", "/tf"): ("controller_tf",),
    ("controller_node", "subscribe", "odom"): ("odom_measurement",),
    ("controller_node", "subscribe", "joint_states"): ("joint_states",),
    ("controller_node", "subscribe", "~/set_pose"): ("joint_states",),
    ("controller_node", "subscribe", "/clock"): ("controller_clock",),
    ("controller_node", "reply", "~/reset_odometry"): ("joint_states",),
    ("trajectory_node", "subscribe", "/clock"): ("trajectory_clock",),
}

#: What bring-up's supervisor subscribes to in lockstep only while /clock is quiet (a
#: stall: it then times which input still arrives); allowed in lockstep, seen only then.
STALL_WATCH = ("odom", "wheel_voltages", "cmd_vel")


def graph_mode(plant, controller, trajectory, lockstep: bool = False, record: bool = False,
               controller_sim_time: bool = False, trajectory_sim_time: bool = False
               ) -> frozenset:
    """Return the :data:`MODE_FLAGS` that hold for a run of these parameter values.

    ``plant``, ``controller``, ``trajectory``: each node's values as the run
    gives them (a bring-up's lockstep overrides included); ``lockstep`` and
    ``record``: the bring-up's ``--lockstep`` and ``--record``;
    ``*_sim_time``: a node's rclpy ``use_sim_time`` (not in the table).
    """
    lockstep = bool(lockstep or plant["lockstep"])
    joints = controller["measurement"] == "joint_states"
    on = {"lockstep": lockstep, "real_time": not lockstep, "record": bool(record),
          "odom_measurement": not joints, "joint_states": joints,
          "plant_odom": plant["publish_odom"], "plant_joint_states": plant["publish_joint_states"],
          "plant_tf": plant["publish_tf"], "ground_truth": plant["publish_ground_truth"],
          "description": plant["publish_robot_description"],
          "stamped_answers": lockstep and plant["lockstep_answers"] == "stamped",
          "controller_tf": joints and controller["publish_tf"],
          "publish_state": controller["publish_state"],
          "controller_clock": controller_sim_time or lockstep,
          "trajectory_clock": trajectory["publish_on_clock"] or trajectory_sim_time}
    on["plain_answers"] = not on["stamped_answers"]
    return frozenset(f for f, value in on.items() if value)


#: Every flag: the mode whose interfaces are the union of every run's.
EVERY_MODE = frozenset(MODE_FLAGS)


def describe_mode(mode) -> str:
    """Say a mode in a few words: ``lockstep, recording, measurement odom``."""
    if mode == EVERY_MODE:
        return "every mode (the union)"
    return ", ".join(("lockstep" if "lockstep" in mode else "real time",
                      "recording" if "record" in mode else "not recording",
                      "measurement " + ("joint_states" if "joint_states" in mode else "odom")))


def holds(flags, mode) -> bool:
    """Tell whether every one of ``flags`` holds in ``mode``."""
    return all(f in mode for f in flags)
