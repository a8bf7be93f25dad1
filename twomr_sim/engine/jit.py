"""Optional compiled plant stepper (numba): the pure path's arithmetic, about 5x faster.

The plant's RK4 sub-steps are most of an offline run's time in pure Python
(about 5 us per 1-ms step: four right-hand-side calls and the tuples between
them).  When `numba <https://numba.pydata.org>`_ is installed, :func:`stepper`
compiles :func:`twomr_control.model.rhs_paper` / ``rhs_layout`` themselves
(not a copy) into one RK4 loop, about 1 us per step.  The operations and
their order are those of :func:`twomr_sim.engine.integrator.rk4_step6`, and numba
compiles without fast-math, so the results are bit-for-bit those of the pure
path (``test_jit`` holds it on the paper run and a general layout).

``TWOMR_JIT`` chooses: ``0`` (default: pure Python), ``1`` (numba, an error
says how to install it when missing), ``auto`` (numba when importable).  Off
by default because it pays only over many steps in one process: importing
numba and loading the compiled code costs about 1 s per process (the first
compile on a machine about 2 s, cached next to this file in ``__pycache__``),
while it saves about 4 us per 1-ms plant step, 0.2 s on a 1-kHz paper run.
Turn it on for sweeps and benchmarks in one process, or to take CPU off a
``plant_node`` stepping at 1 kHz (``bench/results.md`` has the figures).
"""

from __future__ import annotations

import os

from twomr_control import model

ENV = "TWOMR_JIT"
_compiled = None     # (advance, kinds) once compiled; False if numba is missing


def mode() -> str:
    """Return ``TWOMR_JIT`` as one of ``0`` (default), ``1``, ``auto`` (ValueError otherwise)."""
    value = os.environ.get(ENV, "0").strip().lower() or "0"
    if value not in ("auto", "0", "1"):
        raise ValueError(f"{ENV}={value!r}: use auto, 0 (pure Python) or 1 (numba required)")
    return value


def _compile():
    global _compiled
    if _compiled is not None:
        return _compiled
    try:
        import numba
    except ImportError:
        _compiled = False
        return _compiled
    jit = numba.njit(cache=True)
    paper, layout = jit(model.rhs_paper), jit(model.rhs_layout)

    @jit
    def rhs(kind, c, t, x, u):
        if kind == 0:
            return paper(c, t, x, u)
        return layout(c, t, x, u)

    @jit
    def advance(kind, c, t0, x, u, h, n):
        """``n`` RK4 steps of ``h`` [s] from ``t0``: rk4_step6's operations, in its order."""
        h2 = 0.5 * h
        h6 = h / 6.0
        x0, x1, x2, x3, x4, x5 = x
        for i in range(n):
            t = t0 + i * h
            a = rhs(kind, c, t, (x0, x1, x2, x3, x4, x5), u)
            b = rhs(kind, c, t + h2, (x0 + h2 * a[0], x1 + h2 * a[1], x2 + h2 * a[2],
                                      x3 + h2 * a[3], x4 + h2 * a[4], x5 + h2 * a[5]), u)
            d3 = rhs(kind, c, t + h2, (x0 + h2 * b[0], x1 + h2 * b[1], x2 + h2 * b[2],
                                       x3 + h2 * b[3], x4 + h2 * b[4], x5 + h2 * b[5]), u)
            d = rhs(kind, c, t + h, (x0 + h * d3[0], x1 + h * d3[1], x2 + h * d3[2],
                                     x3 + h * d3[3], x4 + h * d3[4], x5 + h * d3[5]), u)
            x0 = x0 + h6 * (a[0] + 2.0 * (b[0] + d3[0]) + d[0])
            x1 = x1 + h6 * (a[1] + 2.0 * (b[1] + d3[1]) + d[1])
            x2 = x2 + h6 * (a[2] + 2.0 * (b[2] + d3[2]) + d[2])
            x3 = x3 + h6 * (a[3] + 2.0 * (b[3] + d3[3]) + d[3])
            x4 = x4 + h6 * (a[4] + 2.0 * (b[4] + d3[4]) + d[4])
            x5 = x5 + h6 * (a[5] + 2.0 * (b[5] + d3[5]) + d[5])
        return (x0, x1, x2, x3, x4, x5)

    _compiled = (advance, {model.rhs_paper: 0, model.rhs_layout: 1})
    return _compiled


def stepper(rhs, c):
    """Return ``advance(t0, x, u, h, n) -> x`` compiled for ``rhs(c, ...)``, or None.

    None when ``TWOMR_JIT`` is ``0`` (the default) or it is ``auto`` and numba
    is not installed; with ``TWOMR_JIT=1`` a missing numba is a RuntimeError.
    ``x`` is a 6-tuple and ``u`` a 3-tuple of floats.
    """
    want = mode()
    if want == "0":
        return None
    compiled = _compile()
    if not compiled:
        if want == "1":
            raise RuntimeError(f"{ENV}=1 but numba is not installed: pip install numba "
                               f"(or requirements/optional.txt), or unset {ENV}")
        return None
    advance, kinds = compiled
    kind, c = kinds[rhs], tuple(float(v) for v in c)

    def step(t0, x, u, h, n):
        return advance(kind, c, t0, x, u, h, n)

    return step
