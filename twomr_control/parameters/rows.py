"""How a row of the parameter table is written: shorthands, and the rows two nodes share.

Pure module (standard library).  :mod:`.table` is the table; these build its
:class:`~twomr_control.parameters.spec.ParamSpec` rows: one per type
(``row_double``, ``row_vec3``, ``row_wheels``, ``row_string``, ``row_bool``), and the groups
the plant (the true robot) and the controller (its nominal model, its wheel
odometry) both have: the wheel layout, the joint names, the frame prefix,
an odometry covariance.
"""

from __future__ import annotations

import math

from ..robot.kinematics import PAPER_WHEEL_ANGLES
from .spec import BOOL, DOUBLE, DOUBLE_ARRAY, FIXED, STRING, STRING_ARRAY, ParamSpec

__all__ = ["MIN_WHEELS", "WHEEL_JOINTS", "WHEEL_ROWS", "covariance_row", "geometry_rows",
           "joint_names_row", "row_bool", "row_double", "row_string", "row_vec3", "row_wheels",
           "tf_prefix_rows"]


#: What the physical constants' rows share: fixed for the node's life.
PHYSICAL = dict(change=FIXED)


def row_double(name, default, unit, desc, low=None, high=None, **kw):
    return ParamSpec(name, DOUBLE, default, unit, desc, low, high, **kw)


def row_vec3(name, default, unit, desc, low=None, high=None, **kw):
    return ParamSpec(name, DOUBLE_ARRAY, tuple(default), unit, desc, low, high,
                     length=3, **kw)


#: Fewest wheels an omni base can have and still produce every body twist [-].
MIN_WHEELS = 3


def row_wheels(name, default, unit, desc, low=None, high=None, **kw):
    """Return a row with one float per wheel: N >= :data:`MIN_WHEELS` entries, N of the layout."""
    return ParamSpec(name, DOUBLE_ARRAY, tuple(default), unit, desc, low, high,
                     min_length=MIN_WHEELS, **kw)


def row_string(name, default, desc, choices=(), **kw):
    return ParamSpec(name, STRING, default, "", desc, choices=tuple(choices), **kw)


def row_bool(name, default, desc, **kw):
    return ParamSpec(name, BOOL, default, "", desc, **kw)


#: ros2_control's usual names of the three wheel joints (wheel 1, 2, 3 of model.md).
WHEEL_JOINTS = ("wheel_1_joint", "wheel_2_joint", "wheel_3_joint")

#: The rows of a node that hold one entry per wheel, by the prefix of its layout:
#: every one must have as many entries as ``wheel_angles`` (:mod:`.rules`).
WHEEL_ROWS = {"": ("wheel_distances", "wheel_signs", "disturbance_direction",
                   "wheel_joint_names"),
              "nominal_": ("nominal_wheel_distances", "nominal_wheel_signs",
                           "wheel_joint_names")}


def joint_names_row(what: str) -> ParamSpec:
    return ParamSpec("wheel_joint_names", STRING_ARRAY, WHEEL_JOINTS, "",
                     f"Names of the joints of wheels 1, 2, 3 (one per wheel of the layout, "
                     f"in its order) on joint_states{what}.",
                     min_length=MIN_WHEELS, change=FIXED)


def tf_prefix_rows() -> tuple:
    """Return the frame-prefix parameters the plant and the controller share."""
    return (
        row_string("tf_frame_prefix", "",
                   "Prefix put before odom_frame and base_frame (with a '/'), as "
                   "ros2_controllers' parameter of this name: empty means the node's "
                   "namespace (robot1/odom under /robot1; none in the root namespace), '/' "
                   "none at all. Two robots in one graph then never share a frame on /tf.",
                   change=FIXED),
        row_bool("tf_frame_prefix_enable", True,
                 "Put tf_frame_prefix before the frame ids (false: the frame ids as they are).",
                 change=FIXED))


def covariance_row(name: str, default, what: str,
                   whose: str = "wheel odometry the controller publishes (measurement "
                   "joint_states)") -> ParamSpec:
    return ParamSpec(name, DOUBLE_ARRAY, tuple(default), "m^2, rad^2 or (m/s)^2, (rad/s)^2",
                     f"Diagonal (x, y, z, roll, pitch, yaw) of the {what} covariance of the "
                     f"{whose}; the axes a planar base does not observe get a large value.",
                     0.0, 1e9, length=6, change=FIXED)


def geometry_rows(prefix: str, what: str) -> tuple:
    """Make the wheel-layout parameters of the plant (the true robot) or nominal model."""
    return (
        row_wheels(prefix + "wheel_angles", PAPER_WHEEL_ANGLES, "rad",
                   f"Angular position of wheels 1, 2, 3 in the body frame{what}, "
                   "counter-clockwise from +x (forward), in radians (REP 103). The paper's "
                   "layout is [0, 2 pi/3, 4 pi/3] = [0.0, 2.0944, 4.1888]; a base whose wheel 1 "
                   "is at the front-left with the others 2 pi/3 on: [1.0472, 3.1416, 5.236] "
                   "(one offset angle phi0: [phi0, phi0 + 2 pi/3, phi0 + 4 pi/3]). Within "
                   "1e-12 rad of a multiple of pi/6 an angle counts as that multiple exactly. "
                   "Any omni base of N >= 3 wheels: N angles (an X-drive [0.7854, 2.3562, "
                   "3.927, 5.4978]), and every per-wheel array of the node N entries too.",
                   -2.0 * math.pi, 2.0 * math.pi, angle=True, change=FIXED),
        row_wheels(prefix + "wheel_distances", (0.0, 0.0, 0.0), "m",
                   f"Centre-to-wheel distance per wheel{what} where they differ; 0 = "
                   f"{prefix}r_o.", 0.0, 10.0, change=FIXED),
        row_wheels(prefix + "wheel_signs", (1.0, 1.0, 1.0), "-",
                   f"Drive direction per wheel{what}: +1 if a positive voltage drives it "
                   "along the counter-clockwise tangent (the paper's), -1 if along the "
                   "clockwise one (a motor mounted the other way round).", -1.0, 1.0,
                   change=FIXED),
    )
