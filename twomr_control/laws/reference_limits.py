"""Velocity, acceleration, deceleration and jerk limits on the twist reference.

Pure module (standard library only).

A teleop or a planner sends ``cmd_vel`` as steps at 10-20 Hz; the sliding
mode laws then see a reference derivative far beyond what the motors give
(clipped by ``max_reference_accel``) and their integral winds up on every
step.  :class:`ReferenceLimiter` turns the incoming reference into one the
base can follow, as diff_drive_controller's limits do, with one difference:
the velocity and acceleration limits act as **one scale on the whole
twist**, so the limited reference keeps the direction of the requested
motion instead of bending it axis by axis (the jerk limit acts per axis: a
common scale there would keep an axis from following its own shrinking
bound).

Each step, with the previous limited reference ``z`` and acceleration ``a``:

1. the target ``z_t`` is the request scaled into ``|z_t,i| <= max_velocity_i``;
2. the acceleration that would reach it this step, ``(z_t - z) / dt``, is
   scaled into every axis's bound: ``max_acceleration`` while the axis speeds
   up (``|z_i|`` grows), ``max_deceleration`` while it slows down, and, with
   a jerk limit, the largest acceleration from which the jerk limit can still
   bring the acceleration to zero at the target (so the reference does not
   overshoot) or to ``max_acceleration`` at a zero crossing;
3. each axis's change of acceleration from ``a`` is clipped to ``max_jerk dt``,
   and the result to the bounds of 2. (the ramps of 2. make these agree).

A bound of 0 on an axis means no bound there.  The limited reference starts
at rest (zero twist and acceleration) and goes back there on :meth:`reset`
(the controller calls it when it holds 0 V), as a limiter that only knows
the commands it gave must.
"""

from __future__ import annotations

import math

__all__ = ["ReferenceLimiter"]

_INF = math.inf


def _bound(x: float) -> float:
    """Return a limit, with 0 (no limit) as infinity."""
    return float(x) if x > 0.0 else _INF


def _scale_into(values, caps) -> float:
    """Return the largest ``s <= 1`` with ``|s values_i| <= caps_i`` for every axis."""
    s = 1.0
    for x, cap in zip(values, caps):
        ax = abs(x)
        if ax > cap:
            s = min(s, cap / ax)
    return s


def _stopping_accel(distance: float, jerk: float, dt: float, a_end: float = 0.0) -> float:
    """Largest acceleration [unit/s^2] from which ramping at ``jerk`` ends at ``a_end`` in time.

    Ramping the acceleration down from ``a`` to ``a_end`` at ``jerk`` [unit/s^3]
    in steps of ``dt`` covers ``(a^2 - a_end^2) / (2 jerk) + a dt / 2`` of
    velocity; this solves that for ``a`` given the ``distance`` [unit/s] left.
    """
    if jerk == _INF:
        return _INF
    h = 0.5 * dt * jerk
    # (never below 0: rounding can take -h + sqrt(h^2) a hair under it)
    return max(0.0, -h + math.sqrt(h * h + a_end * a_end + 2.0 * jerk * distance))


class ReferenceLimiter:
    """Rate limits on a body-twist reference, as one scale on the whole twist.

    Parameters
    ----------
    max_velocity : per-axis bound on ``|z_d|`` [m/s, m/s, rad/s], 0 = none
    max_acceleration : per-axis bound on ``|dz_d/dt|`` while ``|z_d|`` grows
        [m/s^2, m/s^2, rad/s^2], 0 = none
    max_deceleration : the same while ``|z_d|`` shrinks, 0 = none
    max_jerk : per-axis bound on the change of the acceleration
        [m/s^3, m/s^3, rad/s^3], 0 = none

    """

    def __init__(self, max_velocity, max_acceleration, max_deceleration, max_jerk):
        for name, v in (("max_velocity", max_velocity), ("max_acceleration", max_acceleration),
                        ("max_deceleration", max_deceleration), ("max_jerk", max_jerk)):
            if len(v) != 3 or any(not (x >= 0.0) or math.isinf(x) for x in v):
                raise ValueError(f"{name} must be 3 finite values >= 0, got {list(v)}")
        self.v_max = tuple(_bound(x) for x in max_velocity)
        self.a_max = tuple(_bound(x) for x in max_acceleration)
        self.d_max = tuple(_bound(x) for x in max_deceleration)
        self.j_max = tuple(_bound(x) for x in max_jerk)
        #: False when every bound is 0: :meth:`step` then returns its input
        self.enabled = any(x != _INF for x in (*self.v_max, *self.a_max, *self.d_max,
                                               *self.j_max))
        self.reset()

    def reset(self) -> None:
        """Back to rest: zero twist and acceleration."""
        self.z = (0.0, 0.0, 0.0)
        self.a = (0.0, 0.0, 0.0)

    def step(self, z_d, dt: float) -> tuple:
        """Return the limited reference for the request ``z_d`` after ``dt`` [s] (> 0)."""
        state = self.next(z_d, dt)
        self.z, self.a = state
        return state[0]

    def next(self, z_d, dt: float) -> tuple:
        """Return ``(z, a)``, the limited reference and its acceleration, changing nothing.

        :meth:`step` with the state left as it was, for a caller that may
        still refuse the step (``self.z, self.a = state`` then commits it).
        """
        if not self.enabled:
            return tuple(z_d), (0.0, 0.0, 0.0)
        s = _scale_into(z_d, self.v_max)                               # 1. velocity
        target = (s * z_d[0], s * z_d[1], s * z_d[2])
        z, a_prev = self.z, self.a
        a_want = tuple((t - x) / dt for t, x in zip(target, z))
        up, down, caps = [], [], []                                    # 2. acceleration
        for i in range(3):
            jerk = self.j_max[i]
            # speeding up, and still able to stop accelerating before max_velocity
            up.append(min(self.a_max[i], _stopping_accel(self.v_max[i] - abs(z[i]), jerk, dt)))
            # slowing down, and reaching zero at no more than the speeding-up bound
            down.append(min(self.d_max[i], _stopping_accel(abs(z[i]), jerk, dt, self.a_max[i]))
                        if self.a_max[i] < self.d_max[i] else self.d_max[i])
            speeding_up = z[i] == 0.0 or (z[i] > 0.0) == (a_want[i] > 0.0)
            # without overshooting the target (a wish, not a bound: a new target too
            # near for the jerk limit is overshot)
            caps.append(min(up[i] if speeding_up else down[i],
                            _stopping_accel(abs(target[i] - z[i]), jerk, dt)))
        s = _scale_into(a_want, caps)
        a_new = (s * a_want[0], s * a_want[1], s * a_want[2])
        a = []
        for i in range(3):                                             # 3. jerk
            step = self.j_max[i] * dt
            ai = a_prev[i] + max(-step, min(step, a_new[i] - a_prev[i]))
            c = up[i] if z[i] == 0.0 or (z[i] > 0.0) == (ai > 0.0) else down[i]
            a.append(max(-c, min(c, ai)))
        return (z[0] + a[0] * dt, z[1] + a[1] * dt, z[2] + a[2] * dt), tuple(a)
