"""Wheel odometry of a kiwi base: wheel speeds to body twist, twist to pose.

Pure module (numpy and the standard library).

A ros2_control base reports its wheels on ``/joint_states`` (one joint per
wheel: position [rad], velocity [rad/s]).  The body twist follows from the
rim speeds ``v = r_w omega`` by least squares over the layout's ``J_b``
(``nu = argmin |J_b nu - v|``, the exact inverse for three wheels, as
omni_wheel_drive_controller's odometry does for any number), and the pose
from the twist by exact integration of a twist held over each interval
(the robot moves on a circular arc).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["wheel_joint_speeds", "twist_from_joint_speeds", "arc_step", "speeds_from_positions",
           "WheelOdometry"]


def wheel_joint_speeds(nu, jacobian, wheel_radius: float) -> tuple:
    """Return each wheel joint's speed ``J_b nu / r_w`` [rad/s] for the body twist ``nu``.

    Positive in the wheel's drive direction (the one a positive voltage
    turns it in, ``wheel_signs`` included in ``J_b``'s rows).
    """
    a, b, c = nu            # plain floats: the plant node calls this twice a step
    return tuple((float(row[0]) * a + float(row[1]) * b + float(row[2]) * c) / wheel_radius
                 for row in jacobian)


def twist_from_joint_speeds(omega, jacobian, wheel_radius: float) -> tuple:
    """Return the body twist [m/s, m/s, rad/s] that best explains the wheel speeds ``omega``.

    Least squares ``argmin |J_b nu - r_w omega|`` (exact for three wheels in
    a layout that can make every twist).
    """
    v = wheel_radius * np.asarray(omega, dtype=float)
    nu = np.linalg.lstsq(np.asarray(jacobian, dtype=float), v, rcond=None)[0]
    return (float(nu[0]), float(nu[1]), float(nu[2]))


def arc_step(pose, nu, dt: float) -> tuple:
    """Return the pose ``[x, y, theta]`` after the body twist ``nu`` held for ``dt`` [s].

    Exact for a constant body twist: with ``dth = w dt`` the body moves by
    ``[vx sin(dth) + vy (cos(dth) - 1), vy sin(dth) - vx (cos(dth) - 1)] / w``
    in the frame it started in (the straight line ``nu dt`` when ``w = 0``),
    rotated into the world by the starting heading.
    """
    x, y, th = pose
    vx, vy, w = nu
    dth = w * dt
    if abs(dth) < 1e-9:
        # second-order series of the arc: exact to rounding at such small angles
        dx = (vx - 0.5 * vy * dth) * dt
        dy = (vy + 0.5 * vx * dth) * dt
    else:
        s, c1 = math.sin(dth), math.cos(dth) - 1.0
        dx = (vx * s + vy * c1) / w
        dy = (vy * s - vx * c1) / w
    c, s = math.cos(th), math.sin(th)
    return (x + c * dx - s * dy, y + s * dx + c * dy, math.remainder(th + dth, 2.0 * math.pi))


def speeds_from_positions(positions, last_positions, dt: float) -> tuple:
    """Wheel speeds [rad/s] over the ``dt`` [s] between two joint position readings [rad].

    What a base that reports positions only (encoder counts) gives: the mean
    speed over the interval before the later stamp, as a counting driver's.
    """
    if not dt > 0.0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    return tuple((p - q) / dt for p, q in zip(positions, last_positions))


class WheelOdometry:
    """Body twist and pose from wheel joint speeds, one reading at a time.

    Parameters
    ----------
    jacobian : the layout's ``J_b`` (N x 3, N >= 3 wheels: the twist is the least-squares one)
    wheel_radius : ``r_w`` [m]
    initial_pose : ``[x, y, theta]`` [m, m, rad] at the first reading
    max_gap : longest time between two readings the pose is integrated over [s];
        after a longer gap (a driver that stalled, a cable) the speeds say nothing
        of what happened in it: the time base restarts at the new reading, the pose
        is kept, and :attr:`gaps` counts it (None: no limit)

    """

    def __init__(self, jacobian, wheel_radius: float, initial_pose=(0.0, 0.0, 0.0),
                 max_gap: float | None = None):
        if not wheel_radius > 0.0:
            raise ValueError(f"wheel_radius must be > 0 m, got {wheel_radius}")
        self.jacobian = np.asarray(jacobian, dtype=float)
        self.wheel_radius = float(wheel_radius)
        self.initial_pose = tuple(float(v) for v in initial_pose)
        self.max_gap_ns = None if max_gap is None else int(round(max_gap * 1e9))
        self.gaps = 0               #: readings after a gap longer than max_gap
        self.reset()

    def reset(self) -> None:
        """Forget every reading: the pose is the initial one again."""
        self.pose = self.initial_pose
        self.twist = (0.0, 0.0, 0.0)
        self.last_t_ns = None

    def set_pose(self, pose) -> None:
        """Put the robot at ``pose`` ``[x, y, theta]`` [m, m, rad] from now on.

        The time base and the last twist are kept: the next reading integrates
        from the new pose over the interval since the last one.
        """
        x, y, th = (float(v) for v in pose)
        if not all(math.isfinite(v) for v in (x, y, th)):
            raise ValueError(f"non-finite pose {list(pose)}")
        self.pose = (x, y, math.remainder(th, 2.0 * math.pi))

    def update(self, t_ns: int, omega) -> tuple:
        """Take the wheel speeds ``omega`` [rad/s] read at ``t_ns`` [ns]; return the twist.

        The pose moves along the arc of this twist over the time since the
        previous reading: an encoder driver's speeds are the count differences
        over the interval before their stamp, so they describe that interval.

        Raises ValueError, the state unchanged, for a non-finite speed or a
        stamp not after the previous reading's (time never moves back).
        """
        if not all(math.isfinite(float(w)) for w in omega):
            raise ValueError(f"non-finite wheel speed in {list(omega)}")
        self._check_time(t_ns)
        return self.update_twist(t_ns, twist_from_joint_speeds(omega, self.jacobian,
                                                               self.wheel_radius))

    def update_twist(self, t_ns: int, nu) -> tuple:
        """Move the pose along the body twist ``nu`` [m/s, m/s, rad/s] up to ``t_ns`` [ns].

        The same integration as :meth:`update` with the twist given instead of
        the wheel speeds: open-loop odometry integrates the commanded twist,
        the one in force over the interval before ``t_ns``.  The same guards.
        """
        nu = tuple(float(v) for v in nu)
        if not all(math.isfinite(v) for v in nu):
            raise ValueError(f"non-finite twist {list(nu)}")
        self._check_time(t_ns)
        if self.last_t_ns is not None:
            dt_ns = t_ns - self.last_t_ns
            if self.max_gap_ns is not None and dt_ns > self.max_gap_ns:
                self.gaps += 1          # not integrated: the time base restarts here
            else:
                self.pose = arc_step(self.pose, nu, dt_ns / 1e9)
        self.last_t_ns = t_ns
        self.twist = nu
        return nu

    def _check_time(self, t_ns: int) -> None:
        if self.last_t_ns is not None and t_ns <= self.last_t_ns:
            raise ValueError(f"reading stamped {t_ns} ns, not after the last one "
                             f"({self.last_t_ns} ns)")
