"""Scalar right-hand sides of the body dynamics, for the integrator, and their twins on arrays.

Pure module: numpy and the standard library only.  :func:`body_rhs_constants`
picks the function for a robot's layout (:func:`rhs_paper`, :func:`rhs_layout`
or :func:`rhs_wheels` for N != 3 wheels) and flattens its constants;
:func:`make_body_rhs` binds them.  They are :func:`~twomr_control.robot.model.body_dynamics`
(model.md sections 2 and 8) on plain floats, because a 3-vector through numpy
costs microseconds per operation.  The compiled engines (``twomr_sim.engine.jit``,
``batch_lanes``, ``batch_kernel``) and the numpy batch (``batch_plants``) run these
very functions with other ``math`` and disturbance globals, never a copy; the
``*_arrays`` twins of the disturbance sit beside their originals and
``test_model`` checks them equal.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from .kinematics import SQRT3_2
from .model import Disturbance, RobotParams

__all__ = ["body_rhs_constants", "disturbance_forces", "disturbance_forces_arrays",
           "disturbance_push", "disturbance_push_arrays", "make_body_rhs", "no_disturbance",
           "rhs_layout", "rhs_paper", "rhs_wheels"]


def body_rhs_constants(p: RobotParams, disturbance: Disturbance | None = None):
    """Return ``(rhs, c)``: the scalar right-hand side for ``p``'s layout and its constants.

    ``rhs(c, t, x, u) -> tuple`` is :func:`rhs_paper` for the paper's layout,
    :func:`rhs_layout` for another of three wheels and :func:`rhs_wheels` for
    N != 3 wheels; ``c`` is the flat tuple of floats they read (masses, motor,
    friction, disturbance with one direction per wheel, then the 3 N entries
    of ``J_b``, which only :func:`rhs_layout` and :func:`rhs_wheels` read).
    Plain functions of plain floats, so that the optional compiled stepper
    (:mod:`twomr_sim.engine.jit`) compiles these very functions instead of a
    copy.  The constants come first (not python-control's last ``params``) so that
    ``functools.partial`` binds them at C speed.
    """
    Jb = p.body_jacobian()
    n_wheels = len(Jb)
    if disturbance is None:                 # no disturbance: n = 0
        dist = (0.0, 0.0, 0.0, 0.0, 0.0) + (0.0,) * n_wheels
    else:
        d = disturbance
        dist = (float(d.amplitude), float(d.omega), float(d.phase), float(d.t_start),
                float(d.t_end), *(float(v) for v in d.direction))
    base = (1.0 / p.mass, 1.0 / p.inertia, float(p.alpha), float(p.beta),
            float(p.k_friction), float(p.friction_scale), float(p.r_o),
            p.r_o / p.inertia, *dist)
    c = base + tuple(float(v) for row in Jb for v in row)
    if n_wheels != 3:
        if disturbance is not None and len(disturbance.direction) != n_wheels:
            raise ValueError(f"the disturbance has {len(disturbance.direction)} directions "
                             f"for {n_wheels} wheels")
        return rhs_wheels, c
    return (rhs_paper if p.has_paper_layout() else rhs_layout), c


def make_body_rhs(p: RobotParams, disturbance: Disturbance | None = None):
    """Fast scalar version of :func:`body_dynamics` for the integrator.

    Returns ``f(t, x, u) -> tuple`` on plain float sequences: the function of
    :func:`body_rhs_constants` with its constants bound, because a 3-vector
    through numpy costs microseconds per operation, which would dominate a
    1 kHz simulation.  ``test_model`` checks both layouts' forms against
    :func:`body_dynamics` and :func:`world_dynamics`.
    """
    rhs, c = body_rhs_constants(p, disturbance)
    return functools.partial(rhs, c)


def disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """Return the wheel forces ``F - f`` [N] plus the disturbance ``n(t) d`` while it acts.

    ``n(t) = amp cos(om t + ph)`` [N] on ``t_on <= t < t_off`` [s] along the
    direction ``d = (d1, d2, d3)`` [-] (model.md section 2); 0 elsewhere.  On
    floats, for :func:`rhs_paper` and :func:`rhs_layout`; the numpy batch runs
    those with :func:`disturbance_forces_arrays`, its twin on per-run arrays.
    """
    if amp != 0.0 and t_on <= t < t_off:
        n = amp * math.cos(om * t + ph)
        return f1 + n * d1, f2 + n * d2, f3 + n * d3
    return f1, f2, f3


def disturbance_forces_arrays(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """:func:`disturbance_forces` over arrays of runs: each run's own window and amplitude.

    ``t`` [s] and the constants may be floats or (N,) arrays; where a run's
    disturbance does not act its forces are returned as they came.
    """
    on = (t_on <= t) & (t < t_off) & (amp != 0.0)
    if not np.any(on):
        return f1, f2, f3
    n = amp * np.cos(om * t + ph)
    return (np.where(on, f1 + n * d1, f1), np.where(on, f2 + n * d2, f2),
            np.where(on, f3 + n * d3, f3))


def no_disturbance(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """:func:`disturbance_forces` for a period no run's disturbance reaches: the forces."""
    return f1, f2, f3


def rhs_paper(c, t, x, u):
    """Body-form right-hand side for the paper's layout, on floats (model.md section 2).

    ``c`` from :func:`body_rhs_constants`.  The paper's ``J_b`` unrolled with
    its zeros left out: a quarter fewer operations than :func:`rhs_layout`.
    """
    inv_m, _inv_i, alpha, beta, k, fs, r_o, r_i, amp, om, ph, t_on, t_off, d1, d2, d3 = c[:16]
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    s3 = SQRT3_2
    rw = r_o * w
    v1 = vy + rw                          # v = J_b nu
    v2 = -s3 * vx - 0.5 * vy + rw
    v3 = s3 * vx - 0.5 * vy + rw
    f1 = alpha * u[0] - beta * v1 - fs * math.atan(k * v1)   # F - f
    f2 = alpha * u[1] - beta * v2 - fs * math.atan(k * v2)
    f3 = alpha * u[2] - beta * v3 - fs * math.atan(k * v3)
    f1, f2, f3 = disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3)
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy,            # q_dot = R3 nu
            si * vx + co * vy,
            w,
            s3 * (f3 - f2) * inv_m + w * vy,  # M^-1 J_b^T (...) + c(nu)
            (f1 - 0.5 * (f2 + f3)) * inv_m - w * vx,
            r_i * (f1 + f2 + f3))


def rhs_layout(c, t, x, u):
    """Body-form right-hand side for any wheel layout, on floats (model.md section 2).

    ``c`` from :func:`body_rhs_constants`, ending with ``J_b`` row by row.
    """
    (inv_m, inv_i, alpha, beta, k, fs, _r_o, _r_i, amp, om, ph, t_on, t_off, d1, d2, d3,
     a1, b1, c1, a2, b2, c2, a3, b3, c3) = c
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    v1 = a1 * vx + b1 * vy + c1 * w           # v = J_b nu
    v2 = a2 * vx + b2 * vy + c2 * w
    v3 = a3 * vx + b3 * vy + c3 * w
    f1 = alpha * u[0] - beta * v1 - fs * math.atan(k * v1)   # F - f
    f2 = alpha * u[1] - beta * v2 - fs * math.atan(k * v2)
    f3 = alpha * u[2] - beta * v3 - fs * math.atan(k * v3)
    f1, f2, f3 = disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3)
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy,                # q_dot = R3 nu
            si * vx + co * vy,
            w,
            (a1 * f1 + a2 * f2 + a3 * f3) * inv_m + w * vy,   # M^-1 J_b^T (...) + c(nu)
            (b1 * f1 + b2 * f2 + b3 * f3) * inv_m - w * vx,
            (c1 * f1 + c2 * f2 + c3 * f3) * inv_i)


def disturbance_push(t, amp, om, ph, t_on, t_off):
    """Return ``n(t) = amp cos(om t + ph)`` [N] on ``t_on <= t < t_off`` [s], else 0.

    The scalar of :func:`disturbance_forces` without the forces: :func:`rhs_wheels`
    multiplies it by each wheel's direction.  Floats; the numpy batch runs
    :func:`rhs_wheels` with :func:`disturbance_push_arrays`, its twin on arrays.
    """
    if amp != 0.0 and t_on <= t < t_off:
        return amp * math.cos(om * t + ph)
    return 0.0


def disturbance_push_arrays(t, amp, om, ph, t_on, t_off):
    """:func:`disturbance_push` over arrays of runs: each run's own window and amplitude."""
    on = (t_on <= t) & (t < t_off) & (amp != 0.0)
    return np.where(on, amp * np.cos(om * t + ph), 0.0)


def rhs_wheels(c, t, x, u):
    """Body-form right-hand side for any number N of wheels (model.md sections 2 and 8).

    ``c`` from :func:`body_rhs_constants`: 8 constants, the disturbance's 5
    and its N directions, then ``J_b`` row by row (3 N).  The same sums as
    :func:`rhs_layout`, over N wheels: ``M nu_dot = J_b^T (F - f + n) + m c(nu)``.
    Floats, or (N,) arrays of runs in the numpy batch (with numpy's atan, cos,
    sin and :func:`disturbance_push_arrays`).
    """
    inv_m, inv_i, alpha, beta, k, fs = c[0], c[1], c[2], c[3], c[4], c[5]
    n = (len(c) - 13) // 4
    d, jb = c[13:13 + n], c[13 + n:]
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    push = disturbance_push(t, c[8], c[9], c[10], c[11], c[12])
    fx = fy = fw = 0.0
    for i in range(n):
        a, b, r = jb[3 * i], jb[3 * i + 1], jb[3 * i + 2]
        v = a * vx + b * vy + r * w                              # v = J_b nu
        f = alpha * u[i] - beta * v - fs * math.atan(k * v) + push * d[i]   # F - f + n
        fx, fy, fw = fx + a * f, fy + b * f, fw + r * f
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy, si * vx + co * vy, w,
            fx * inv_m + w * vy, fy * inv_m - w * vx, fw * inv_i)
