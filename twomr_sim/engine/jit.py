"""Optional compiled plant stepper (numba): the pure path's arithmetic, about 5x faster.

The plant's RK4 sub-steps are most of an offline run's time in pure Python
(about 5 us per 1-ms step: four right-hand-side calls and the tuples between
them).  When `numba <https://numba.pydata.org>`_ is installed, :func:`stepper`
compiles :func:`twomr_control.robot.rhs.rhs_paper` / ``rhs_layout`` and
:func:`twomr_sim.engine.integrator.rk4_step6` themselves (not copies) into
one loop, about 1 us per step.  Numba compiles without fast-math, so the
results are bit-for-bit those of the pure path (``test_jit`` holds it on the
paper run and a general layout).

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

from twomr_control.robot import rhs as body_rhs

from . import integrator
from .rebind import sources_digest, with_globals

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
    # RK4 inlined (numba's IR): the right-hand side it is handed is then called
    # directly; passed on at run time it would keep the loop out of numba's cache
    inline = numba.njit(inline="always")
    dist = {"disturbance_forces": inline(body_rhs.disturbance_forces)}
    names = {"_paper": jit(with_globals(body_rhs.rhs_paper, **dist)),
             "_layout": jit(with_globals(body_rhs.rhs_layout, **dist)),
             "_rk4": inline(integrator.rk4_step6)}
    # numba's cache checks this file only: the loop's name carries a digest of the
    # files compiled into it (the model's right-hand sides, RK4)
    advance = jit(with_globals(_advance, qualname="_advance_"
                               + sources_digest(body_rhs, integrator), **names))

    _compiled = (advance, {body_rhs.rhs_paper: 0, body_rhs.rhs_layout: 1})
    return _compiled


def _advance(kind, c, t0, x, u, h, n):
    """``n`` steps of :func:`~.integrator.rk4_step6` of ``h`` [s] from ``t0`` (compiled)."""
    for i in range(n):
        if kind == 0:
            x = _rk4(_paper, c, t0 + i * h, x, u, h)          # noqa: F821 (set by _compile)
        else:
            x = _rk4(_layout, c, t0 + i * h, x, u, h)         # noqa: F821
    return x


def stepper(rhs, c):
    """Return ``advance(t0, x, u, h, n) -> x`` compiled for ``rhs(c, ...)``, or None.

    None when ``TWOMR_JIT`` is ``0`` (the default), it is ``auto`` and numba
    is not installed, or ``rhs`` is not one of the three-wheel forms (a base
    of N != 3 wheels runs :func:`~twomr_control.robot.rhs.rhs_wheels` in
    Python); with ``TWOMR_JIT=1`` a missing numba is a RuntimeError.  ``x`` is
    a 6-tuple and ``u`` a 3-tuple of floats.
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
    if rhs not in kinds:
        return None
    kind, c = kinds[rhs], tuple(float(v) for v in c)

    def step(t0, x, u, h, n):
        return advance(kind, c, t0, x, u, h, n)

    return step
