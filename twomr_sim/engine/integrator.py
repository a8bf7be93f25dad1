"""Fixed-step RK4 with a zero-order hold on the input.

Pure module (standard library only).  States are tuples of floats, and the
right-hand side is ``f(t, x, u) -> tuple`` (see
:func:`twomr_control.model.make_body_rhs`); tuples keep a 1 kHz loop cheap.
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


def rk4_step6(f, t: float, x: tuple, u, h: float) -> tuple:
    """:func:`rk4_step` unrolled for a 6-entry state (the plant's).

    The same arithmetic without generator overhead: about twice as fast in
    CPython, which is what makes a 1 kHz run 100x faster than real time.
    ``test_integrator`` checks it equals :func:`rk4_step`.
    """
    h2 = 0.5 * h
    x0, x1, x2, x3, x4, x5 = x
    a = f(t, x, u)
    b = f(t + h2, (x0 + h2 * a[0], x1 + h2 * a[1], x2 + h2 * a[2],
                   x3 + h2 * a[3], x4 + h2 * a[4], x5 + h2 * a[5]), u)
    c = f(t + h2, (x0 + h2 * b[0], x1 + h2 * b[1], x2 + h2 * b[2],
                   x3 + h2 * b[3], x4 + h2 * b[4], x5 + h2 * b[5]), u)
    d = f(t + h, (x0 + h * c[0], x1 + h * c[1], x2 + h * c[2],
                  x3 + h * c[3], x4 + h * c[4], x5 + h * c[5]), u)
    h6 = h / 6.0
    return (x0 + h6 * (a[0] + 2.0 * (b[0] + c[0]) + d[0]),
            x1 + h6 * (a[1] + 2.0 * (b[1] + c[1]) + d[1]),
            x2 + h6 * (a[2] + 2.0 * (b[2] + c[2]) + d[2]),
            x3 + h6 * (a[3] + 2.0 * (b[3] + c[3]) + d[3]),
            x4 + h6 * (a[4] + 2.0 * (b[4] + c[4]) + d[4]),
            x5 + h6 * (a[5] + 2.0 * (b[5] + c[5]) + d[5]))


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

    ``n_sub`` equal RK4 sub-steps; returns the new state.
    """
    h = period / n_sub
    step = rk4_step6 if len(x) == 6 else rk4_step
    for i in range(n_sub):
        x = step(f, t + i * h, x, u, h)
    return x
