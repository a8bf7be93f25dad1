"""The base's robot description (URDF) from its layout parameters.

Pure module (standard library).

One link for the body (``base_frame``) and one continuous joint per wheel,
named as on ``joint_states`` (``wheel_joint_names``).  ``base_frame`` lies on
the floor under the geometric centre (REP 105's base_link of a planar base);
wheel ``i``'s joint sits at ``wheel_angles[i]`` and ``wheel_distances[i]``
(or ``r_o``) at axle height ``wheel_radius``, its frame yawed by the wheel's
angle, and turns about the axis along which a positive joint velocity drives
the base along the wheel's drive direction (``wheel_signs`` included): for a
wheel whose rim pushes the base along the counter-clockwise tangent, the
axis points from the wheel to the centre.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

__all__ = ["urdf", "wheel_placements"]

#: Body thickness [m] and wheel width [m] of the drawn shapes (visual only).
BODY_HEIGHT = 0.05
WHEEL_WIDTH = 0.03


def wheel_placements(values) -> list:
    """Return ``[(joint name, x, y, yaw, axis sign), ...]`` [m, m, rad, -] per wheel.

    ``values``: plant_node's parameters (a dict).
    """
    out = []
    for name, phi, r_i, s in zip(values["wheel_joint_names"], values["wheel_angles"],
                                 values["wheel_distances"], values["wheel_signs"]):
        r = values["r_o"] if r_i == 0.0 else r_i
        a = math.radians(phi)
        out.append((name, r * math.cos(a), r * math.sin(a), a, float(s)))
    return out


def _f(x: float) -> str:
    return repr(round(float(x), 12) + 0.0)


def urdf(values, robot_name: str = "twomr") -> str:
    """Return the URDF of the base whose plant_node parameters are ``values`` (a dict)."""
    base = values["base_frame"]
    rw = values["wheel_radius"]
    m, inertia, r_o = values["mass"], values["inertia"], values["r_o"]
    lines = [
        '<?xml version="1.0"?>',
        "<!-- twomr: kiwi-drive base from its layout parameters (twomr urdf) -->",
        f"<robot name={quoteattr(robot_name)}>",
        f"  <link name={quoteattr(base)}>",
        "    <inertial>",
        f"      <origin xyz=\"0 0 {_f(rw)}\"/>",
        f"      <mass value=\"{_f(m)}\"/>",
        # the model knows the yaw inertia only; roll and pitch as a disc's half of it
        f"      <inertia ixx=\"{_f(inertia / 2)}\" ixy=\"0\" ixz=\"0\" "
        f"iyy=\"{_f(inertia / 2)}\" iyz=\"0\" izz=\"{_f(inertia)}\"/>",
        "    </inertial>",
        "    <visual>",
        f"      <origin xyz=\"0 0 {_f(rw + BODY_HEIGHT / 2)}\"/>",
        f"      <geometry><cylinder radius=\"{_f(0.9 * r_o)}\" "
        f"length=\"{_f(BODY_HEIGHT)}\"/></geometry>",
        "    </visual>",
        "  </link>",
    ]
    for name, x, y, yaw, sign in wheel_placements(values):
        link = name[:-len("_joint")] + "_link" if name.endswith("_joint") else name + "_link"
        lines += [
            f"  <link name={quoteattr(link)}>",
            "    <visual>",
            # the cylinder's axis (its z) along the joint's axis (the frame's x)
            f"      <origin rpy=\"0 {_f(math.pi / 2)} 0\"/>",
            f"      <geometry><cylinder radius=\"{_f(rw)}\" "
            f"length=\"{_f(WHEEL_WIDTH)}\"/></geometry>",
            "    </visual>",
            "  </link>",
            f"  <joint name={quoteattr(name)} type=\"continuous\">",
            f"    <parent link={quoteattr(base)}/>",
            f"    <child link={quoteattr(link)}/>",
            f"    <origin xyz=\"{_f(x)} {_f(y)} {_f(rw)}\" rpy=\"0 0 {_f(yaw)}\"/>",
            f"    <axis xyz=\"{_f(-sign)} 0 0\"/>",
            "  </joint>",
        ]
    lines.append("</robot>")
    return "\n".join(lines) + "\n"
