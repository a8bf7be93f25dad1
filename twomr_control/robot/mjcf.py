"""The base as a MuJoCo model (MJCF) from its layout parameters: wheels with passive rollers.

Pure module (standard library).  Nothing here imports MuJoCo: this writes the
XML, ``twomr_sim.engine.mujoco_plant`` loads it.

The model (``twomr_msgs_docs/mujoco.md`` gives the reasons):

* a free-floating body ``base_link`` at axle height, whose mass and yaw
  inertia are chosen so that the whole robot (body, hubs and rollers) has the
  plant's ``mass`` and ``inertia``: :func:`body_share` subtracts each wheel's
  parts, parallel-axis terms included;
* one hinge joint per wheel at ``wheel_angles`` / ``wheel_distances`` (or
  ``r_o``), named as on ``joint_states`` (``wheel_joint_names``), its axis the
  URDF's (:mod:`.description`): a positive joint speed drives the base along
  the wheel's drive direction, ``wheel_signs`` included, so ``J_b`` maps the
  body twist to ``r_w`` times the joint speeds as in the paper's model;
* ``mujoco_rollers`` passive rollers per wheel in one plane, each a prolate
  ellipsoid spinning freely about the rim's tangent: the wheel grips along its
  drive direction and rolls freely along its axle.  :func:`roller_shape`
  sizes them so the distance from the axle to the roller surface is the wheel
  radius both under a roller's middle and where two rollers meet;
* a ``<general>`` actuator per wheel with gain ``r_w alpha`` and velocity bias
  ``-r_w^2 beta``: the torque ``r_w (alpha u - beta v)`` of eq. (7) with
  ``v = r_w q_dot`` the rim speed, the control range ``+-voltage_limit``;
* friction from the contacts (``mujoco_floor_friction``, an elliptic cone)
  and from each wheel's hinge (``frictionloss``: a Coulomb torque of
  ``mujoco_rim_friction_fraction`` times the paper's saturated rim friction
  ``m g mu_max / 3`` times ``r_w``), not from the paper's ``atan`` law.
"""

from __future__ import annotations

import functools
import math
from xml.sax.saxutils import quoteattr

from .description import joint_stem, wheel_placements

__all__ = ["ROLLER_MASS_FRACTION", "HUB_WIDTH", "body_share", "mjcf", "roller_shape",
           "rim_friction_torque", "wheel_parts"]

#: The share of ``wheel_mass`` in the rollers [-] (the hub gets the rest).
ROLLER_MASS_FRACTION = 0.3
#: The hub's width along the axle [m] (a visual and inertia shape; it does not touch).
HUB_WIDTH = 0.02
#: Floor contact: time constant [s] and damping ratio [-] of MuJoCo's solref, and solimp.
SOLREF = (0.004, 1.0)
SOLIMP = (0.95, 0.99, 0.001, 0.5, 2.0)
#: The hinge friction's solref and solimp: stiff, so a wheel held by it creeps < 1 mm/s
#: (MuJoCo's defaults let the paper's robot creep 7 cm/s at 6 V against 8 N of friction).
FRICTION_SOLREF = (0.002, 1.0)
FRICTION_SOLIMP = (0.99, 0.999, 0.0001, 0.5, 2.0)
#: Floor friction's torsional and rolling coefficients [m] (small: a hard floor).
TORSIONAL, ROLLING = 0.005, 0.0001
#: Each roller joint's armature [kg m^2] and damping [N m s/rad]: free, but not so light
#: that a roller leaving the floor spins up in one step.
ROLLER_ARMATURE, ROLLER_DAMPING = 1e-6, 1e-6


@functools.lru_cache(maxsize=64)
def roller_shape(wheel_radius: float, n_rollers: int) -> tuple:
    """Return ``(centre radius rho, half length a, radius b)`` [m] of a wheel's rollers.

    Each roller is an ellipsoid with semi-axes ``a`` along its spin axis (the
    rim's tangent) and ``b`` across it, its centre at ``rho`` from the axle;
    ``b`` is a third of ``r_w`` (a roller as thick as a real one).  A roller
    turned ``psi`` from straight down reaches ``rho cos(psi) + sqrt(a^2 sin^2(psi) +
    b^2 cos^2(psi))`` below the axle (its support in the floor's direction), and
    the lowest roller carries the wheel (:func:`rolling_radius`).  ``a`` near
    ``sqrt(b r_w)`` makes that constant to second order in ``psi``; the ``a`` that
    keeps it flattest over the whole spacing ``2 pi / n`` is found by golden-section
    search, and ``rho`` then makes its mean ``r_w``.
    """
    if n_rollers < 4:
        raise ValueError(f"a wheel needs at least 4 rollers, got {n_rollers}")
    b = wheel_radius / 3.0
    rho = wheel_radius - b

    def ripple(a: float) -> float:
        h = _heights(rho, a, b, n_rollers)
        return max(h) - min(h)

    lo, hi = 0.8 * math.sqrt(b * wheel_radius), 1.5 * math.sqrt(b * wheel_radius)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = ripple(x1), ripple(x2)
    for _ in range(50):                         # the bracket shrinks to 1e-10 of itself
        if f1 < f2:
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = ripple(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = ripple(x2)
    a = 0.5 * (lo + hi)
    h = _heights(rho, a, b, n_rollers)
    return rho + wheel_radius - sum(h) / len(h), a, b


def _support(rho: float, a: float, b: float, psi: float) -> float:
    """Return how far below the axle [m] a roller turned ``psi`` [rad] from straight down reaches.

    Its ellipsoid's support along the floor's normal.
    """
    s, c = math.sin(psi), math.cos(psi)
    return rho * c + math.sqrt(a * a * s * s + b * b * c * c)


def _heights(rho: float, a: float, b: float, n: int, samples: int = 200) -> list:
    """Return the axle's height [m] over one roller spacing, ``samples`` points."""
    spacing = 2.0 * math.pi / n
    out = []
    for i in range(samples + 1):
        psi = spacing * (i / samples - 0.5)
        out.append(max(_support(rho, a, b, psi - k * spacing) for k in (-1, 0, 1)))
    return out


def rolling_radius(wheel_radius: float, n_rollers: int, psi: float) -> float:
    """Return the axle's height above the floor [m], the wheel turned ``psi`` [rad].

    ``psi`` counts from a roller's middle straight below the axle; the height is
    the lowest roller's reach (rigid contact: MuJoCo's soft contact sinks it a
    little more, the same at every angle).
    """
    rho, a, b = roller_shape(wheel_radius, n_rollers)
    spacing = 2.0 * math.pi / n_rollers
    psi = math.remainder(psi, spacing)
    return max(_support(rho, a, b, psi - k * spacing) for k in (-1, 0, 1))


def wheel_parts(values) -> dict:
    """Return the masses [kg] and inertias [kg m^2] of one wheel's hub and each roller.

    ``hub_mass``, ``hub_axial``, ``hub_across`` (a solid cylinder of ``wheel_radius``
    less the rollers' ring, ``HUB_WIDTH`` wide), ``roller_mass``, ``roller_spin``
    (about its own axis) and ``roller_across`` (a solid ellipsoid's), with the
    roller shape of :func:`roller_shape`.
    """
    n = values["mujoco_rollers"]
    mw, rw = values["wheel_mass"], values["wheel_radius"]
    rho, a, b = roller_shape(rw, n)
    mr = ROLLER_MASS_FRACTION * mw / n
    mh = mw - n * mr
    return dict(hub_mass=mh, hub_radius=rho, hub_axial=mh * rho ** 2 / 2,
                hub_across=mh * (3 * rho ** 2 + HUB_WIDTH ** 2) / 12,
                roller_mass=mr, roller_spin=mr * 2 * b * b / 5,
                roller_across=mr * (a * a + b * b) / 5, rho=rho, a=a, b=b, n=n)


def _wheel_yaw_inertia(values, d: float) -> float:
    """Return one wheel's yaw inertia about the robot's centre [kg m^2], its axle at ``d`` [m]."""
    p = wheel_parts(values)
    # the hub: a cylinder whose axis is horizontal (radial), centre at d
    out = p["hub_across"] + p["hub_mass"] * d * d
    for k in range(p["n"]):
        phi = 2.0 * math.pi * k / p["n"]
        # roller centre in the wheel frame (axle = x): (0, rho cos phi, rho sin phi);
        # its spin axis (0, -sin phi, cos phi); the yaw axis is the frame's z
        y = p["rho"] * math.cos(phi)
        axis_z = math.cos(phi)                  # the spin axis' component along z
        own = p["roller_across"] + (p["roller_spin"] - p["roller_across"]) * axis_z ** 2
        out += own + p["roller_mass"] * (d * d + y * y)
    return out


def body_share(values) -> tuple:
    """Return ``(mass [kg], yaw inertia [kg m^2])`` of ``base_link`` without the wheels.

    The wheels' hubs and rollers take their share (parallel-axis terms
    included), so the whole model's totals are ``mass`` and ``inertia``.
    """
    dists = [d or values["r_o"] for d in values["wheel_distances"]]
    m_body = values["mass"] - len(dists) * values["wheel_mass"]
    i_body = values["inertia"] - sum(_wheel_yaw_inertia(values, d) for d in dists)
    if m_body <= 0.0 or i_body <= 0.0:
        raise ValueError(
            f"the wheels (wheel_mass {values['wheel_mass']:g} kg each) leave the body "
            f"{m_body:g} kg and {i_body:g} kg m^2 of mass {values['mass']:g} kg and inertia "
            f"{values['inertia']:g} kg m^2: lower wheel_mass")
    return m_body, i_body


def rim_friction_torque(values) -> float:
    """Return the Coulomb friction torque [N m] on each wheel's hinge.

    ``mujoco_rim_friction_fraction`` times the paper's saturated rim friction
    ``m g mu_max / N`` (eq. 10 at large ``|v|``, N wheels: ``/ 3`` for the paper's)
    times ``wheel_radius``.
    """
    rim = values["mass"] * values["gravity"] * values["mu_max"] / len(values["wheel_angles"])
    return values["mujoco_rim_friction_fraction"] * rim * values["wheel_radius"]


def _f(x: float) -> str:
    return repr(round(float(x), 12) + 0.0)


def _v(*xs) -> str:
    return " ".join(_f(x) for x in xs)


def mjcf(values, timestep: float | None = None, model_name: str = "twomr") -> str:
    """Return the MJCF of the base whose ``plant_node`` parameters are ``values`` (a dict).

    ``timestep`` [s]: MuJoCo's step (default ``integration_step``).
    """
    rw, lim = values["wheel_radius"], values["voltage_limit"]
    alpha, beta = values["alpha"], values["beta"]
    m_body, i_body = body_share(values)
    p = wheel_parts(values)
    h = values["integration_step"] if timestep is None else timestep
    mu = values["mujoco_floor_friction"]
    solref, solimp = _v(*SOLREF), _v(*SOLIMP)
    r_o = values["r_o"]
    lines = [
        f"<mujoco model={quoteattr(model_name)}>",
        "  <!-- twomr: kiwi-drive base from its layout parameters (twomr mjcf) -->",
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(h)}" integrator="implicitfast" cone="elliptic" '
        f'impratio="10" gravity="0 0 {_f(-values["gravity"])}"/>',
        "  <worldbody>",
        f'    <geom name="floor" type="plane" size="0 0 1" condim="3" contype="0" conaffinity="1" '
        f'friction="{_v(mu, TORSIONAL, ROLLING)}" solref="{solref}" solimp="{solimp}"/>',
        f'    <body name="base_link" pos="0 0 {_f(rw)}">',
        '      <freejoint name="base"/>',
        # the model knows the yaw inertia only; roll and pitch a little over a disc's half
        # of it (exactly half sits on MuJoCo's A + B >= C, which rounding can break)
        f'      <inertial pos="0 0 0" mass="{_f(m_body)}" '
        f'diaginertia="{_v(0.51 * i_body, 0.51 * i_body, i_body)}"/>',
        f'      <geom name="body" type="cylinder" size="{_v(0.9 * r_o, 0.025)}" '
        f'pos="0 0 0.03" contype="0" conaffinity="0" mass="0" rgba="0.3 0.3 0.35 1"/>',
    ]
    friction = rim_friction_torque(values)
    for i, (name, x, y, yaw, sign) in enumerate(wheel_placements(values)):
        link = joint_stem(name) + "_link"
        lines += [
            f'      <body name={quoteattr(link)} pos="{_v(x, y, 0.0)}" euler="{_v(0, 0, yaw)}">',
            f'        <joint name={quoteattr(name)} type="hinge" axis="{_v(-sign, 0, 0)}" '
            f'frictionloss="{_f(friction)}" solreffriction="{_v(*FRICTION_SOLREF)}" '
            f'solimpfriction="{_v(*FRICTION_SOLIMP)}"/>',
            f'        <inertial pos="0 0 0" mass="{_f(p["hub_mass"])}" '
            f'diaginertia="{_v(p["hub_axial"], p["hub_across"], p["hub_across"])}"/>',
            f'        <geom type="cylinder" size="{_v(p["hub_radius"], HUB_WIDTH / 2)}" '
            f'euler="0 {_f(math.pi / 2)} 0" contype="0" conaffinity="0" mass="0" '
            f'rgba="0.6 0.6 0.6 1"/>',
        ]
        for k in range(p["n"]):
            phi = 2.0 * math.pi * k / p["n"]
            cy, cz = p["rho"] * math.cos(phi), p["rho"] * math.sin(phi)
            # the roller's frame: its z (the ellipsoid's long axis) along the rim's
            # tangent (0, -sin phi, cos phi), i.e. the wheel frame turned by phi about x
            lines += [
                f'        <body pos="{_v(0, cy, cz)}" euler="{_v(phi, 0, 0)}">',
                f'          <joint type="hinge" axis="0 0 1" armature="{_f(ROLLER_ARMATURE)}" '
                f'damping="{_f(ROLLER_DAMPING)}"/>',
                f'          <inertial pos="0 0 0" mass="{_f(p["roller_mass"])}" '
                f'diaginertia="{_v(p["roller_across"], p["roller_across"], p["roller_spin"])}"/>',
                f'          <geom type="ellipsoid" size="{_v(p["b"], p["b"], p["a"])}" '
                f'contype="1" conaffinity="0" condim="3" friction="{_v(mu, TORSIONAL, ROLLING)}" '
                f'solref="{solref}" solimp="{solimp}" mass="0" rgba="0.1 0.1 0.1 1"/>',
                "        </body>",
            ]
        lines.append("      </body>")
    lines += ["    </body>", "  </worldbody>", "  <actuator>"]
    for name, *_ in wheel_placements(values):
        motor = joint_stem(name) + "_motor"
        lines.append(
            f'    <general name={quoteattr(motor)} joint={quoteattr(name)} '
            f'gainprm="{_f(rw * alpha)}" biastype="affine" '
            f'biasprm="0 0 {_f(-rw * rw * beta)}" ctrlrange="{_v(-lim, lim)}"/>')
    lines += ["  </actuator>", "</mujoco>"]
    return "\n".join(lines) + "\n"
