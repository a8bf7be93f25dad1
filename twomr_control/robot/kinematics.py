"""TWOMR kinematics: the wheel layout's Jacobians and the twist-to-wheel maps.

Pure module: numpy and the standard library only.  Model.md section 1: world
pose ``q = [x, y, theta]`` [m, m, rad], body twist ``nu = [vx, vy, w]``
[m/s, m/s, rad/s] (REP 103), rim speeds ``v = J_b nu`` [m/s].  The wheel
order and drive directions default to the paper's (wheel 1 on the body's +x
axis driving along +y, wheels 2 and 3 at 2 pi/3 and 4 pi/3 rad); any other
layout, of three wheels or more (N), is a :func:`body_jacobian` of each
wheel's angle, distance and drive sign: ``J_b`` is N x 3.
:mod:`twomr_control.robot.model` builds the dynamics on it.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["EXACT_ANGLE_TOL", "PAPER_WHEEL_ANGLES", "SQRT3_2", "body_jacobian", "body_twist",
           "jacobian", "layout_jacobian", "pose_as_published", "quaternion_yaw", "rotation",
           "twist_map", "unit_vector", "wheel_rows", "wheel_speeds", "yaw_quaternion"]

#: sqrt(3) / 2 [-], the sine of the paper's wheel angles.
SQRT3_2 = math.sqrt(3.0) / 2.0


def rotation(theta: float) -> np.ndarray:
    """``R3(theta)``: body twist to world velocity, ``q_dot = R3 nu``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def jacobian(theta: float, r_o: float) -> np.ndarray:
    """World Jacobian ``J(theta)`` of the paper's layout, rim speeds ``v = J q_dot`` (eq. 4).

    The Williams et al. (2002) matrix; the extracted paper text lost its
    first minus sign (model.md section 1).  Other layouts:
    ``body_jacobian(...) @ rotation(theta).T``.
    """
    p3 = math.pi / 3.0
    return np.array([
        [-math.sin(theta), math.cos(theta), r_o],
        [-math.sin(p3 - theta), -math.cos(p3 - theta), r_o],
        [math.sin(p3 + theta), -math.cos(p3 + theta), r_o],
    ])


#: The paper's wheel angles [rad]: wheel 1 on +x, then counter-clockwise, 2 pi/3 apart.
PAPER_WHEEL_ANGLES = (0.0, 2.0 * math.pi / 3.0, 4.0 * math.pi / 3.0)

#: Exact (cos, sin) of the multiples k pi/6 (k = 0..11), so that the paper's layout
#: gives exactly the paper's matrix (math.sin(2 pi/3) is 1 ulp off sqrt(3)/2).
_EXACT_UNIT = ((1.0, 0.0), (SQRT3_2, 0.5), (0.5, SQRT3_2), (0.0, 1.0),
               (-0.5, SQRT3_2), (-SQRT3_2, 0.5), (-1.0, 0.0), (-SQRT3_2, -0.5),
               (-0.5, -SQRT3_2), (0.0, -1.0), (0.5, -SQRT3_2), (SQRT3_2, -0.5))

#: An angle this close to a multiple of pi/6 takes that multiple's exact unit vector [rad].
EXACT_ANGLE_TOL = 1e-12


def unit_vector(angle: float) -> tuple:
    """``(cos, sin)`` of an angle [rad], exact within EXACT_ANGLE_TOL of a multiple of pi/6."""
    a = float(angle)
    k = round(a / (math.pi / 6.0))
    if abs(a - k * (math.pi / 6.0)) <= EXACT_ANGLE_TOL:
        return _EXACT_UNIT[k % 12]
    return (math.cos(a), math.sin(a))


def body_jacobian(r_o: float, angles=PAPER_WHEEL_ANGLES, distances=(0.0, 0.0, 0.0),
                  signs=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Constant body Jacobian ``J_b``, rim speeds ``v = J_b nu`` (``J_b = J(theta) R3(theta)``).

    Wheel ``i`` sits at angle ``phi_i`` [rad] and distance ``r_i`` [m] from
    the centre (``distances[i] = 0`` means ``r_o``) and drives along the
    counter-clockwise tangent ``[-sin phi_i, cos phi_i]`` times ``signs[i]``
    (+1 or -1).  Its contact point moves at ``[vx - w r_i sin phi_i,
    vy + w r_i cos phi_i]``, so row ``i`` is
    ``s_i [-sin phi_i, cos phi_i, r_i]``.  The defaults are the paper's
    layout: ``[[0, 1, r_o], [-sqrt(3)/2, -1/2, r_o], [sqrt(3)/2, -1/2, r_o]]``.
    """
    return np.array(wheel_rows(r_o, angles, distances, signs))


def layout_jacobian(values, prefix: str = "") -> np.ndarray:
    """``J_b`` of the wheel layout in a node's parameter values (a dict or a typed struct).

    ``prefix``: ``""`` for ``plant_node``'s ``r_o``, ``wheel_angles``,
    ``wheel_distances``, ``wheel_signs``; ``"nominal_"`` for
    ``controller_node``'s nominal layout.  The one place parameter values
    become a Jacobian.
    """
    get = values.__getitem__ if isinstance(values, dict) else \
        (lambda name: getattr(values, name))
    return body_jacobian(get(prefix + "r_o"), get(prefix + "wheel_angles"),
                         get(prefix + "wheel_distances"), get(prefix + "wheel_signs"))


def wheel_rows(r_o: float, angles, distances, signs) -> list:
    """Return the rows of :func:`body_jacobian` as plain lists (standard library only)."""
    rows = []
    for phi, r_i, s in zip(angles, distances, signs):
        c, sn = unit_vector(phi)
        r = r_o if r_i == 0.0 else float(r_i)
        s = float(s)
        rows.append([s * -sn if sn else 0.0, s * c if c else 0.0, s * r])
    return rows


def wheel_speeds(nu, r_o: float, **layout) -> np.ndarray:
    """Wheel rim speeds ``v = J_b nu`` [m/s] (``layout`` as :func:`body_jacobian`)."""
    return body_jacobian(r_o, **layout) @ np.asarray(nu, dtype=float)


def twist_map(Jb) -> np.ndarray:
    """Return the 3 x N matrix that takes N rim speeds to the body twist [m/s] (model.md s. 1).

    Three wheels: ``J_b^-1``.  More: the least-squares twist
    ``(J_b^T J_b)^-1 J_b^T`` (the left inverse), the twist whose rim speeds
    are nearest the N measured ones: N > 3 rim speeds of a rigid body agree
    with one twist only up to slip and quantization, and this map spreads
    their disagreement evenly.  ``J_b`` must have rank 3 (the parameter rules
    refuse a layout that has not).
    """
    J = np.asarray(Jb, dtype=float)
    if J.shape[0] == 3:
        return np.linalg.inv(J)
    return np.linalg.solve(J.T @ J, J.T)


def body_twist(v, r_o: float, **layout) -> np.ndarray:
    """Body twist from the N rim speeds [m/s]: ``J_b^-1 v``, least squares for N > 3."""
    J = body_jacobian(r_o, **layout)
    if J.shape[0] == 3:
        return np.linalg.solve(J, np.asarray(v, dtype=float))
    return twist_map(J) @ np.asarray(v, dtype=float)


def yaw_quaternion(theta: float) -> tuple:
    """Return the planar orientation ``theta`` [rad] as a quaternion's ``(z, w)`` (x = y = 0)."""
    return math.sin(0.5 * theta), math.cos(0.5 * theta)


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """Return the yaw [rad] in (-pi, pi] of a quaternion (rotation about z, REP 103).

    The one conversion every reader of an odometry pose uses (controller
    node, rerun, offline runs of the pose integral), so that a pose read from
    a message equals the one an offline run uses bit for bit.
    """
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def pose_as_published(pose) -> tuple:
    """``pose`` (x, y, theta) as a reader of its odometry message gets it back.

    The yaw goes through :func:`yaw_quaternion` and :func:`quaternion_yaw`
    (wrapped to (-pi, pi], rounded as the message rounds it), so an offline
    run that gives its controller this pose equals a lockstep run over DDS.
    """
    z, w = yaw_quaternion(pose[2])
    return float(pose[0]), float(pose[1]), quaternion_yaw(0.0, 0.0, z, w)
