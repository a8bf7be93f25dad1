"""One function's own code under other globals: how the other engines reuse the model.

The compiled engines (:mod:`~twomr_sim.engine.jit`, :mod:`~twomr_sim.engine.batch_kernel`,
:mod:`~twomr_sim.engine.batch_lanes`) compile the single run's functions themselves,
not copies of them, and the numpy batch (:mod:`~twomr_sim.engine.batch_plants`) runs
the model's right-hand sides themselves on arrays. Where such a function calls another
by a global name (the right-hand side handed to RK4, ``math`` and the disturbance in
the model, the switching function in the law), the engine needs the same code with
that name bound to its own callee: :func:`with_globals` makes that function object,
written once, here, for all four; :func:`sources_digest` names a cached compiled
function after the files compiled into it. Pure module (the standard library only):
:mod:`~twomr_sim.engine.jit` uses it before it imports numba.
"""

from __future__ import annotations

import hashlib
import types
from pathlib import Path

__all__ = ["sources_digest", "with_globals"]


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


def sources_digest(*modules) -> str:
    """Return the first 12 hex digits of the SHA-256 of ``modules``' files.

    numba's cache checks only the file of the function it caches: a compiled
    function whose callees come from other files carries this digest of theirs in
    its name, so that an edited callee is compiled afresh, never run stale.
    """
    return hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules)
                          ).hexdigest()[:12]
