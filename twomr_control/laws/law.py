"""The control laws' arithmetic, written once: eqs. 14-20 and the PI baseline, one step.

Pure module (numpy only for the array twins at the end).  Plain functions of
floats and 3-tuples (a matrix is a 3-tuple of 3-tuples, or a 3x3 array), in
the order of operations every engine keeps:

* :mod:`twomr_control.laws.controllers` (the controller node, ``twomr sim``,
  ``twomr rerun``) calls them on floats;
* the compiled batch (:mod:`twomr_sim.engine.batch_kernel`) has numba
  compile these very functions (not a copy), so a batch run does the single
  run's operations in the single run's order;
* the numpy batch (:mod:`twomr_sim.engine.batch_numpy`) calls the
  branch-free ones on ``(N,)`` arrays, one array per channel.  The three
  rules that branch per element (the switching function, the common voltage
  limit and the adaptive step) have their numpy twin at the end of this
  module, beside the original; ``test_law.py`` holds each twin equal to it.
  The pose integral's functions call ``math.cos``/``sin``; the numpy batch
  calls them per run (numpy's differ by an ulp, which the pose integral
  carries to micrometres over a U-turn).

A new term of the law (the pose integral was one) is added here once, and
every engine has it.  Functions that numba compiles use only
what it compiles in ``nopython`` mode: no keyword arguments, no exceptions.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SWITCHING", "adapt", "adapt_array", "body_volts", "equivalent_acceleration",
           "integral_step", "limit", "limit_array", "limit_wheels", "pid_acceleration",
           "pose_error", "reference_pose_step", "sliding_variable", "switching",
           "switching_acceleration", "switching_array", "tracking_error", "wheel_sum",
           "wheel_volts", "wrap_angle"]

#: One turn [rad].
_TWO_PI = 2.0 * math.pi

#: The switching functions psi by name, as the law's integer code (eq. 18).
SWITCHING = {"sat": 0, "tanh": 1, "sign": 2}


def tracking_error(z_d, z) -> tuple:
    """Return ``e = z_d - z`` [m/s, m/s, rad/s] (eq. 14)."""
    return (z_d[0] - z[0], z_d[1] - z[1], z_d[2] - z[2])


def sliding_variable(e, ie, rho) -> tuple:
    """Return ``sigma = e + rho * integral(e)`` [m/s, m/s, rad/s] (eq. 15).

    ``ie``: the integral of the error so far [m, m, rad]; ``rho`` [1/s].
    """
    return (e[0] + rho[0] * ie[0], e[1] + rho[1] * ie[1], e[2] + rho[2] * ie[2])


def equivalent_acceleration(zdd, A, z, e, rho) -> tuple:
    """Return ``z_d_dot - A_hat z - c(z) + rho e`` [m/s^2, m/s^2, rad/s^2] (eq. 17).

    ``c(z) = w [vy, -vx, 0]`` is the rotating frame's term of the nominal
    model; ``zdd`` the reference derivative, ``A`` the nominal ``A_hat``.
    (``A_hat`` is diagonal for the paper's layout: its zeros change no bit.)
    """
    vx, vy, w = z[0], z[1], z[2]
    return (zdd[0] - (A[0][0] * vx + A[0][1] * vy + A[0][2] * w) - w * vy + rho[0] * e[0],
            zdd[1] - (A[1][1] * vy + A[1][0] * vx + A[1][2] * w) + w * vx + rho[1] * e[1],
            zdd[2] - (A[2][2] * w + A[2][0] * vx + A[2][1] * vy) + rho[2] * e[2])


def body_volts(M, a) -> tuple:
    """Return ``M a``: a body acceleration to volts with ``M = B_hat^-1`` [V].

    Any 3x3 product of this shape (the friction term's ``J_b z`` too).
    """
    return (M[0][0] * a[0] + M[0][1] * a[1] + M[0][2] * a[2],
            M[1][0] * a[0] + M[1][1] * a[1] + M[1][2] * a[2],
            M[2][0] * a[0] + M[2][1] * a[1] + M[2][2] * a[2])


def wheel_volts(M, a) -> tuple:
    """:func:`body_volts` for N wheels: ``M`` (N x 3, ``B_hat``'s right inverse) times ``a``.

    Each row's sum in :func:`body_volts`' order, so three rows give its numbers.
    """
    return tuple(r[0] * a[0] + r[1] * a[1] + r[2] * a[2] for r in M)


def wheel_sum(a, b) -> tuple:
    """Return ``a + b`` per wheel [V] (N wheels; the laws' ``u_eq + u_sw`` and ``u_f``)."""
    return tuple(x + y for x, y in zip(a, b))


def switching(kind: int, s: float) -> float:
    """Return ``psi(s)`` (eq. 18) for ``kind`` 0 sat, 1 tanh, 2 sign (:data:`SWITCHING`).

    ``s = sigma / delta``; ``sign`` ignores delta's scale.
    """
    if kind == 0:
        return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    if kind == 1:
        return math.tanh(s)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


def switching_acceleration(kind: int, k, sigma, delta) -> tuple:
    """Return ``K psi(sigma / delta)`` [m/s^2, m/s^2, rad/s^2] (eqs. 18 and 20).

    ``K = G`` (ISMC) or ``a_hat`` (AISMC); ``delta`` the boundary layer.
    """
    return (k[0] * switching(kind, sigma[0] / delta[0]),
            k[1] * switching(kind, sigma[1] / delta[1]),
            k[2] * switching(kind, sigma[2] / delta[2]))


def pid_acceleration(kp, ki, kd, e, ie, z, z_prev, dt: float) -> tuple:
    """Return the PI(D) baseline's ``Kp e + Ki integral(e) - Kd z_dot`` (body axes).

    ``z_dot`` by backward difference over ``dt`` [s] of the twist the law
    used, so that a reference step gives no derivative kick.
    """
    return (kp[0] * e[0] + ki[0] * ie[0] - kd[0] * (z[0] - z_prev[0]) / dt,
            kp[1] * e[1] + ki[1] * ie[1] - kd[1] * (z[1] - z_prev[1]) / dt,
            kp[2] * e[2] + ki[2] * ie[2] - kd[2] * (z[2] - z_prev[2]) / dt)


def limit(u, lim: float) -> tuple:
    """Return ``(u, saturated, scale)``: ``u`` scaled by one factor so that ``max |u_i| <= lim``.

    The direction of the wheel forces is kept.  ``(u_i / peak) * lim``, not
    ``u_i * (lim / peak)``: ``|u_i / peak| <= 1`` holds exactly in floating
    point, so the result never exceeds the limit, while ``lim / peak`` can
    underflow to a subnormal number and lose all precision.
    """
    peak = max(abs(u[0]), abs(u[1]), abs(u[2]))
    if peak <= lim:
        return (u[0], u[1], u[2]), False, 1.0
    return ((u[0] / peak) * lim, (u[1] / peak) * lim, (u[2] / peak) * lim), True, lim / peak


def limit_wheels(u, lim: float) -> tuple:
    """Return :func:`limit` of N wheels' voltages: one factor for all, as on three.

    The body force ``J_b^T alpha u`` keeps its direction; three voltages give
    :func:`limit`'s numbers.
    """
    peak = max(abs(x) for x in u)
    if peak <= lim:
        return tuple(u), False, 1.0
    return tuple((x / peak) * lim for x in u), True, lim / peak


def integral_step(ie, ei, dt: float) -> tuple:
    """Return the integral of the error after one forward-Euler step of ``dt`` [s]."""
    return (ie[0] + ei[0] * dt, ie[1] + ei[1] * dt, ie[2] + ei[2] * dt)


def wrap_angle(a: float) -> float:
    """Return ``a`` [rad] wrapped to ``[-pi, pi)``: ``a - 2 pi floor(a / 2 pi + 1/2)``."""
    return a - _TWO_PI * math.floor(a / _TWO_PI + 0.5)


def pose_error(pose_d, pose) -> tuple:
    """Return the body-frame pose error ``E`` [m, m, rad] (``integral_error: pose``).

    ``E = [R(theta)^T (p_d - p), wrap(theta_d - theta)]`` for the reference
    pose ``pose_d`` and the measured pose ``pose`` ``(x, y, theta)`` [m, m,
    rad] in the odometry frame.  It takes the place of ``integral(e)`` in eq.
    15: ``dE/dt = e - w S E_xy + (R(E_theta) - I) v_d`` (``S`` the 90-degree
    rotation, ``v_d`` the reference's translation), where the skew term only
    rotates ``E_xy`` and the last couples the heading error into the position
    error (``|E_theta| |v_d|``); the heading's own error obeys
    ``dE_theta/dt = e_w`` exactly (control_design.md section 10).
    """
    dx, dy = pose_d[0] - pose[0], pose_d[1] - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return (c * dx + s * dy, c * dy - s * dx, wrap_angle(pose_d[2] - pose[2]))


def reference_pose_step(pose_d, z, dt: float) -> tuple:
    """Return the reference pose after the body twist ``z`` held for ``dt`` [s].

    ``(x, y, theta)`` [m, m, rad] moved along the heading at mid-step (second
    order: its chord differs from the exact arc's by ``(w dt)^2 / 24`` of
    the step, 4e-8 at 0.2 rad/s and 5 ms); ``theta`` is not wrapped.
    """
    h = pose_d[2] + 0.5 * z[2] * dt
    c, s = math.cos(h), math.sin(h)
    return (pose_d[0] + (c * z[0] - s * z[1]) * dt, pose_d[1] + (s * z[0] + c * z[1]) * dt,
            pose_d[2] + z[2] * dt)


def _adapt1(a, sigma, dt, rate, eps, decay, leak, a_min, a_max):
    s = sigma if sigma >= 0.0 else -sigma
    if s > eps:
        an = a + rate * s * dt
    elif decay:
        an = a - rate * s * dt
    else:
        an = a
    if leak != 0.0:
        an = an - leak * (a - a_min) * dt
    return a_min if an < a_min else (a_max if an > a_max else an)


def adapt(a_hat, sigma, dt: float, rate, eps, decay: bool, leak, a_min, a_max) -> tuple:
    """Return ``a_hat`` after one Euler step of ``dt`` [s] of the adaptive law (eqs. 19-20).

    Per channel: ``a_hat_dot = g |sigma|`` outside the dead zone ``eps``
    (inside it 0, or with ``decay`` (Plestan's law) ``-g |sigma|``), less the
    leak ``l (a_hat - a_min)``; the result clamped to ``[a_min, a_max]``.
    """
    return (_adapt1(a_hat[0], sigma[0], dt, rate[0], eps[0], decay, leak[0], a_min[0], a_max[0]),
            _adapt1(a_hat[1], sigma[1], dt, rate[1], eps[1], decay, leak[1], a_min[1], a_max[1]),
            _adapt1(a_hat[2], sigma[2], dt, rate[2], eps[2], decay, leak[2], a_min[2], a_max[2]))


# ---- numpy twins of the three rules that branch per element (the numpy batch's)

def switching_array(kind: int, s):
    """:func:`switching` on an array (tanh: numpy's, at most 2 ulp from ``math.tanh``)."""
    if kind == 0:
        return np.clip(s, -1.0, 1.0)
    if kind == 1:
        return np.tanh(s)
    return np.sign(s)


def limit_array(u, lim: float) -> tuple:
    """:func:`limit` on the wheels' ``(N,)`` arrays: ``(u, saturated)``, ``saturated`` per run.

    Three wheels or more (:func:`limit_wheels`'s rule on arrays).
    """
    peak = np.maximum(np.maximum(np.abs(u[0]), np.abs(u[1])), np.abs(u[2]))
    for uj in u[3:]:
        peak = np.maximum(peak, np.abs(uj))
    sat = peak > lim
    if not sat.any():
        return u, sat
    return tuple(np.where(sat, (uj / np.where(sat, peak, 1.0)) * lim, uj) for uj in u), sat


def adapt_array(a_hat, sigma, dt: float, rate, eps, decay: bool, leak, a_min, a_max) -> list:
    """:func:`adapt` on ``(N,)`` arrays per channel."""
    out = []
    for i in (0, 1, 2):
        s = np.abs(sigma[i])
        grow = a_hat[i] + rate[i] * s * dt
        a = np.where(s > eps[i], grow, a_hat[i] - rate[i] * s * dt if decay else a_hat[i])
        if leak[i]:
            a = a - leak[i] * (a_hat[i] - a_min[i]) * dt
        out.append(np.minimum(np.maximum(a, a_min[i]), a_max[i]))
    return out
