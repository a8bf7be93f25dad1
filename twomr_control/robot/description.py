"""The base's robot description (URDF) from its layout parameters.

Pure module (standard library).

The root link is ``base_frame``, massless (KDL and robot_state_publisher ignore
a root's inertia, and warn), the frame the odometry moves (so robot_state_publisher's
tree hangs below the odometry's odom -> base_frame); a fixed joint carries the
body's mass and yaw inertia, less what the wheels hold, on the link
:func:`body_link` names: ``base_link`` under a ``base_frame`` of
``base_footprint`` (REP 120's tree), ``<base_frame>_inertia`` otherwise; each
wheel is a link with the mass ``wheel_mass``, a solid cylinder's inertia and a
collision cylinder of ``wheel_radius``, on one continuous joint named as on
``joint_states`` (``wheel_joint_names``), so a physics simulator (MuJoCo) takes
it.  ``base_frame`` lies on the floor under the geometric centre (REP 105's
base_link of a planar base); wheel ``i``'s joint sits at ``wheel_angles[i]``
and ``wheel_distances[i]`` (or ``r_o``) at axle height ``wheel_radius``, its
frame yawed by the wheel's angle, and turns about the axis along which a
positive joint velocity drives the base along the wheel's drive direction
(``wheel_signs`` included): for a wheel whose rim pushes the base along the
counter-clockwise tangent, the axis points from the wheel to the centre.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

__all__ = ["body_link", "joint_stem", "urdf", "wheel_placements"]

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
        a = float(phi)                                   # [rad]
        out.append((name, r * math.cos(a), r * math.sin(a), a, float(s)))
    return out


def joint_stem(name: str) -> str:
    """Return a wheel joint's name without its ``_joint`` ending.

    Its link is ``<stem>_link`` (URDF and MJCF), its motor ``<stem>_motor`` (MJCF).
    """
    return name[:-len("_joint")] if name.endswith("_joint") else name


def body_link(base_frame: str) -> str:
    """Return the name of the link that carries the body's inertia, under root ``base_frame``.

    ``base_link`` when the root is another frame (``base_footprint``, say), else
    ``base_link_inertia``: the root itself stays massless.
    """
    return "base_link" if base_frame != "base_link" else base_frame + "_inertia"


def _f(x: float) -> str:
    return repr(round(float(x), 12) + 0.0)


def body_inertia(values) -> tuple:
    """``(mass [kg], yaw inertia [kg m^2])`` of the body without its wheels (N of the layout).

    The model's ``mass`` and ``inertia`` are the whole robot's; each wheel
    (``wheel_mass``, a solid cylinder of ``wheel_radius`` at its distance)
    takes its share, parallel-axis term included, so the URDF's totals are the
    model's.
    """
    mw, rw = values["wheel_mass"], values["wheel_radius"]
    wheels = sum(mw * (d or values["r_o"]) ** 2 + mw * (3 * rw ** 2 + WHEEL_WIDTH ** 2) / 12
                 for d in values["wheel_distances"])
    return values["mass"] - len(values["wheel_distances"]) * mw, values["inertia"] - wheels


def _inertial(indent: str, mass: float, ixx: float, iyy: float, izz: float,
              origin: str = "") -> list:
    return [f"{indent}<inertial>", *([f"{indent}  {origin}"] if origin else []),
            f"{indent}  <mass value=\"{_f(mass)}\"/>",
            f"{indent}  <inertia ixx=\"{_f(ixx)}\" ixy=\"0\" ixz=\"0\" iyy=\"{_f(iyy)}\" "
            f"iyz=\"0\" izz=\"{_f(izz)}\"/>", f"{indent}</inertial>"]


def urdf(values, robot_name: str = "twomr") -> str:
    """Return the URDF of the base whose plant_node parameters are ``values`` (a dict)."""
    base = values["base_frame"]
    rw, mw = values["wheel_radius"], values["wheel_mass"]
    r_o = values["r_o"]
    m_body, i_body = body_inertia(values)
    body = body_link(base)
    lines = [
        '<?xml version="1.0"?>',
        "<!-- twomr: omni base from its layout parameters (twomr urdf) -->",
        f"<robot name={quoteattr(robot_name)}>",
        f"  <link name={quoteattr(base)}/>",
        f"  <joint name={quoteattr(body + '_joint')} type=\"fixed\">",
        f"    <parent link={quoteattr(base)}/>",
        f"    <child link={quoteattr(body)}/>",
        f"    <origin xyz=\"0 0 {_f(rw)}\"/>",
        "  </joint>",
        f"  <link name={quoteattr(body)}>",
        # the model knows the yaw inertia only; roll and pitch as a disc's half of it
        *_inertial("    ", m_body, i_body / 2, i_body / 2, i_body),
        "    <visual>",
        f"      <origin xyz=\"0 0 {_f(BODY_HEIGHT / 2)}\"/>",
        f"      <geometry><cylinder radius=\"{_f(0.9 * r_o)}\" "
        f"length=\"{_f(BODY_HEIGHT)}\"/></geometry>",
        "    </visual>",
        "  </link>",
    ]
    for name, x, y, yaw, sign in wheel_placements(values):
        link = joint_stem(name) + "_link"
        # a solid cylinder about its axis (the frame's x) and across it
        axial, across = mw * rw ** 2 / 2, mw * (3 * rw ** 2 + WHEEL_WIDTH ** 2) / 12
        shape = [f"      <origin rpy=\"0 {_f(math.pi / 2)} 0\"/>",
                 f"      <geometry><cylinder radius=\"{_f(rw)}\" "
                 f"length=\"{_f(WHEEL_WIDTH)}\"/></geometry>"]
        lines += [
            f"  <link name={quoteattr(link)}>",
            *_inertial("    ", mw, axial, across, across),
            # the cylinder's axis (its z) along the joint's axis (the frame's x)
            "    <visual>", *shape, "    </visual>",
            "    <collision>", *shape, "    </collision>",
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
