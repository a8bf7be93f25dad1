"""The stamped messages that carry wheel voltages: three wheels or N.

A base of three wheels keeps the interface it always had: its stamped
voltages (``<commands_topic>_stamped``, ``applied_voltages``, the controller's
``~/u``, ``~/u_eq``, ``~/u_sw``) are ``geometry_msgs/Vector3Stamped``, x, y, z
= wheels 1, 2, 3.  A Vector3 holds three numbers, so a base of N != 3 wheels
sends the same topics as ``sensor_msgs/JointState``: ``header`` as before,
``name`` = the wheel joints in the layout's order, ``effort`` = the N
voltages [V] (ros2_control's effort interface of a motor driven in volts),
``position`` and ``velocity`` empty.  Every reader of these topics (plant,
check-driver, bags) goes through :func:`volts_of`.
"""

from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState

from ..contracts.interfaces import voltages_type

__all__ = ["new_voltages", "set_volts", "voltage_type", "volts_of"]

#: The classes of the two types :func:`~twomr_control.contracts.interfaces.voltages_type` names.
_CLASSES = {"geometry_msgs/msg/Vector3Stamped": Vector3Stamped,
            "sensor_msgs/msg/JointState": JointState}


def voltage_type(n_wheels: int):
    """Return the message class of the stamped voltages of ``n_wheels`` wheels."""
    return _CLASSES[voltages_type(n_wheels)]


def new_voltages(n_wheels: int, frame_id: str, joint_names=()):
    """Return a stamped-voltages message to fill with :func:`set_volts`.

    ``joint_names``: the wheels' joints (N != 3: the message's ``name``).
    """
    msg = voltage_type(n_wheels)()
    msg.header.frame_id = frame_id
    if n_wheels != 3:
        msg.name = list(joint_names)
    return msg


def set_volts(msg, u) -> None:
    """Put the voltages ``u`` [V] into ``msg`` (from :func:`new_voltages`)."""
    if isinstance(msg, Vector3Stamped):
        msg.vector.x, msg.vector.y, msg.vector.z = (float(x) for x in u)
    else:
        msg.effort = [float(x) for x in u]


def volts_of(msg) -> tuple:
    """Return the voltages [V] of a stamped-voltages message (Vector3Stamped or JointState)."""
    if isinstance(msg, Vector3Stamped):
        v = msg.vector
        return (v.x, v.y, v.z)
    return tuple(msg.effort)
