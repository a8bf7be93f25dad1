"""Fixed-step RK4 with a zero-order hold on the input, written once for every engine.

Pure module (standard library only).  States are tuples of floats; tuples
keep a 1 kHz loop cheap.  :func:`rk4_step` is the textbook step for any
state; :func:`rk4_step6` is the plant's, unrolled, on a right-hand side
``f(c, t, x, u)`` with its constants ``c`` first (the form of
:func:`twomr_control.robot.rhs.rhs_layout`).  That one function is the RK4 of
the single run (:class:`twomr_sim.engine.plant.Plant`), of the numpy batch
(on ``(N,)`` arrays), of the compiled stepper (:mod:`.jit`) and of the
compiled batch's SIMD lanes (:mod:`.batch_lanes`): numba compiles it as it
is, with the right-hand side passed in, so every engine performs the same
float operations in the same order.
"""

from __future__ import annotations

import math


def rk4_step(f, t: float, x: tuple, u, h: float) -> tuple:
    """One classical Runge-Kutta step of size ``h`` [s] with ``u`` held constant."""
    h2 = 0.5 * h
    k1 = f(t, x, u)
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1)], u)
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2)], u)
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3)], u)
    h6 = h / 6.0
    return tuple([xi + h6 * (a + 2.0 * (b + c) + d)
                  for xi, a, b, c, d in zip(x, k1, k2, k3, k4)])


def rk4_step6(f, c, t: float, x: tuple, u, h: float) -> tuple:
    """:func:`rk4_step` unrolled for a 6-entry state (the plant's), on ``f(c, t, x, u)``.

    The same arithmetic without generator overhead: about twice as fast in
    CPython, which is what makes a 1 kHz run 100x faster than real time.
    ``c``: the right-hand side's constants (:func:`twomr_control.robot.rhs.body_rhs_constants`;
    the numpy batch passes its :class:`~.batch_plants.BatchPlants`).  ``x``
    and ``u``: floats, or ``(N,)`` arrays with ``t`` a float or per run.
    Numba compiles this function itself (plain arithmetic on tuples, ``f`` a
    compiled function); ``test_integrator`` checks it equals :func:`rk4_step`.
    """
    h2 = 0.5 * h
    x0, x1, x2, x3, x4, x5 = x
    a = f(c, t, (x0, x1, x2, x3, x4, x5), u)
    b = f(c, t + h2, (x0 + h2 * a[0], x1 + h2 * a[1], x2 + h2 * a[2],
                      x3 + h2 * a[3], x4 + h2 * a[4], x5 + h2 * a[5]), u)
    k3 = f(c, t + h2, (x0 + h2 * b[0], x1 + h2 * b[1], x2 + h2 * b[2],
                       x3 + h2 * b[3], x4 + h2 * b[4], x5 + h2 * b[5]), u)
    d = f(c, t + h, (x0 + h * k3[0], x1 + h * k3[1], x2 + h * k3[2],
                     x3 + h * k3[3], x4 + h * k3[4], x5 + h * k3[5]), u)
    h6 = h / 6.0
    return (x0 + h6 * (a[0] + 2.0 * (b[0] + k3[0]) + d[0]),
            x1 + h6 * (a[1] + 2.0 * (b[1] + k3[1]) + d[1]),
            x2 + h6 * (a[2] + 2.0 * (b[2] + k3[2]) + d[2]),
            x3 + h6 * (a[3] + 2.0 * (b[3] + k3[3]) + d[3]),
            x4 + h6 * (a[4] + 2.0 * (b[4] + k3[4]) + d[4]),
            x5 + h6 * (a[5] + 2.0 * (b[5] + k3[5]) + d[5]))


def quiet_period(t0: float, T: float, t_on: float, t_off: float) -> bool:
    """Return True when no RK4 stage of the period from ``t0`` [s] can meet the disturbance.

    The stages' times lie in ``[t0, t0 + T]`` up to rounding, and the
    disturbance acts on ``t_on <= t < t_off`` [s]; ``2 T`` keeps the rounding
    of ``t0 + i h + h`` on the safe side.  Plain float arithmetic: the compiled
    batch (:mod:`twomr_sim.engine.batch_kernel`) compiles this very function.
    """
    return t0 + 2.0 * T < t_on or t0 >= t_off


def substeps(period: float, step: float) -> int:
    """Return the number of RK4 sub-steps so that each is at most ``step`` [s] long.

    ``period`` is the zero-order-hold (control) period [s].  A step that
    divides the period up to rounding gives exactly ``period / step``.
    """
    if period <= 0.0 or step <= 0.0:
        raise ValueError(f"period and step must be > 0, got {period}, {step}")
    return max(1, math.ceil(period / step - 1e-9))


def advance(f, t: float, x: tuple, u, period: float, n_sub: int) -> tuple:
    """Integrate ``x`` from ``t`` to ``t + period`` under a held input ``u``.

    ``n_sub`` equal RK4 sub-steps of ``f(t, x, u)``; returns the new state.
    """
    h = period / n_sub
    for i in range(n_sub):
        x = rk4_step(f, t + i * h, x, u, h)
    return x
