"""One function's own code under other globals: how the compiled engines reuse the model.

The compiled engines (:mod:`~twomr_sim.engine.jit`, :mod:`~twomr_sim.engine.batch_kernel`,
:mod:`~twomr_sim.engine.batch_lanes`) compile the single run's functions themselves,
not copies of them. Where such a function calls another by a global name (the
right-hand side handed to RK4, ``math`` in the model, the switching function in the
law), the engine needs the same code with that name bound to a compiled callee:
:func:`with_globals` makes that function object. It is written once, here, for all
three. Pure module (the standard library only): :mod:`~twomr_sim.engine.jit` uses it
before it imports numba.
"""

from __future__ import annotations

import types

__all__ = ["with_globals"]


def with_globals(f, name: str | None = None, qualname: str | None = None, **names):
    """Return a new function running ``f``'s code object, with the globals ``names`` replaced.

    Parameters
    ----------
    f : function
        A module-level function (no closure); its code object is shared, not copied.
    name, qualname : str, optional
        The new function's ``__name__`` (default ``f``'s) and ``__qualname__``
        (default: the name given, else the code's own). Numba names a cached
        function's files by its qualified name, so two compiled variants of one
        code need two of them.
    **names
        The globals to replace (or add), e.g. ``math=vmath_lanes``.

    Returns
    -------
    function
        ``f.__code__`` with ``f``'s globals updated by ``names``, ``f``'s
        defaults and docstring.

    """
    g = types.FunctionType(f.__code__, dict(f.__globals__, **names), name or f.__name__,
                           f.__defaults__)
    if qualname or name:
        g.__qualname__ = qualname or name
    g.__doc__ = f.__doc__
    return g
