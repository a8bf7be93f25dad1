"""The plant's RK4 sub-steps of the compiled batch, one SIMD lane per run.

:mod:`twomr_sim.engine.batch_kernel` runs each period's law, sensors and
motor driver run after run, then calls :data:`substeps` for :data:`BLOCK` runs
at a time with the runs innermost, so that the compiler turns them into SIMD
code.  The plant's right-hand side is :func:`twomr_control.robot.rhs.rhs_layout`
itself compiled with the vectorizable ``atan``, ``sin`` and ``cos`` of
:mod:`twomr_sim.engine.vmath` (they differ from the C library's by at most
2 ulp).  Imports numba: imported only when the compiled engine runs.
"""

from __future__ import annotations

import types

import numba

from twomr_control.robot import rhs as body_rhs

from . import integrator, vmath
from .rebind import sources_digest, with_globals

__all__ = ["BLOCK", "LANES_DIGEST", "P_H", "P_NSUB", "P_ROWS", "P_U", "VECTOR", "X_RIM",
           "X_ROWS", "X_TRAVEL", "cached", "lane_of", "substeps",
           "substeps_quiet"]

#: Runs whose plant sub-steps are vectorized together (the driver sorts runs
#: by their number of sub-steps, so a block's runs mostly share it) [-].
BLOCK = 32
#: Lanes of one vector register (AVX2: 4 doubles): a block's lane loop runs a
#: multiple of them [-].
VECTOR = 4
#: What :func:`_lanes` sets, per compiled copy of :func:`_substeps_code` [-].
_QUIET = False

# Lane code is compiled with numpy's error model (a division by zero gives inf, not
# a raised error: a raise is a branch the compiler cannot vectorize).  What the lane
# loop calls must be inlined into it: the right-hand side and sin, cos by numba
# ("always": 11 s of compiling here), atan and the reduction by LLVM on its own
# (inlining them by numba too tripled the compile time for the same code).
_inlined = numba.njit(inline="always", error_model="numpy")
_small = numba.njit(error_model="numpy")


def _compiled_with(f, name: str, **names):
    """``f``'s own code, inlined into the lanes, with its globals ``names`` replaced.

    How ``rhs.rhs_layout`` runs here with ``vmath`` as its ``math``: the
    function object is new, its code is the model's.
    """
    return _inlined(with_globals(f, name, **names))   # its own name in numba's records


_reduced = _small(vmath._reduced)
_vmath = types.ModuleType("vmath_lanes")
_vmath.atan = _small(vmath.atan)
_vmath.sin = _compiled_with(vmath.sin, "sin_lanes", _reduced=_reduced)
_vmath.cos = _compiled_with(vmath.cos, "cos_lanes", _reduced=_reduced)
_rhs = _compiled_with(body_rhs.rhs_layout, "rhs_layout_lanes", math=_vmath,
                      disturbance_forces=_compiled_with(body_rhs.disturbance_forces,
                                                        "disturbance_forces_lanes",
                                                        math=_vmath))
#: the RK4 step of every engine (integrator.rk4_step6), inlined into the lanes
_rk4 = _compiled_with(integrator.rk4_step6, "rk4_step6_lanes")


#: Rows of the kernel's lane arrays, each a block of :data:`BLOCK` runs after
#: another, row by row (flat, so that the compiler sees that rows are BLOCK
#: apart and vectorizes without checks of overlap): ``P`` (read by the
#: sub-steps) holds the right-hand side's constants ``c`` (rows 0-24), the RK4
#: step [s], the number of sub-steps and the held volts [V]; ``X`` (written)
#: holds the state ``x, y, theta, vx, vy, w``, the rims' travel [m] and the
#: rims' speeds [m/s].
P_ROWS, X_ROWS = 30, 12
P_H, P_NSUB, P_U = 25, 26, 27
X_TRAVEL, X_RIM = 6, 9


@numba.njit(cache=True)
def lane_of(r, j, rows):
    """Index in a lane array of ``rows`` rows of run ``r``'s row ``j``."""
    return (r // BLOCK) * rows * BLOCK + j * BLOCK + r % BLOCK


def _substeps_code(i0, i1, blk, m, tk, P, X, J):
    """RK4 sub-steps ``i0 .. i1 - 1`` of the ``m`` runs of block ``blk``, one lane each.

    As :meth:`twomr_sim.engine.batch_plants.BatchPlants.step`, on the lane arrays
    ``P`` and ``X`` (in place): the state, and the rims' travel by the
    trapezoidal rule (kept whether or not encoders are read: a branch would
    stop the vectorizing).  A run past its own sub-steps is left as is.
    Compiled twice: :func:`substeps` as it reads, and :func:`substeps_quiet`
    for a period that no run's disturbance reaches (its amplitude a constant
    0, so the compiler drops the disturbance's cosine; what ``BatchPlants``
    does when ``quiet``).
    """
    J00, J01, J02, J10, J11, J12, J20, J21, J22 = \
        J[0, 0], J[0, 1], J[0, 2], J[1, 0], J[1, 1], J[1, 2], J[2, 0], J[2, 1], J[2, 2]
    L = BLOCK
    # the block's own views: indices from 0 up, which numba need not wrap around
    Pb = P[blk * P_ROWS * L:(blk + 1) * P_ROWS * L]
    Xb = X[blk * X_ROWS * L:(blk + 1) * X_ROWS * L]
    for i in range(i0, i1):
        for r in range(m):
            live = i < Pb[P_NSUB * L + r]
            h = Pb[P_H * L + r]
            t = tk + i * h
            c = (Pb[r], Pb[L + r], Pb[2 * L + r], Pb[3 * L + r],
                 Pb[4 * L + r], Pb[5 * L + r], Pb[6 * L + r], Pb[7 * L + r],
                 0.0 if _QUIET else Pb[8 * L + r], Pb[9 * L + r], Pb[10 * L + r],
                 Pb[11 * L + r],
                 Pb[12 * L + r], Pb[13 * L + r], Pb[14 * L + r],
                 Pb[15 * L + r], Pb[16 * L + r], Pb[17 * L + r],
                 Pb[18 * L + r], Pb[19 * L + r], Pb[20 * L + r],
                 Pb[21 * L + r], Pb[22 * L + r], Pb[23 * L + r],
                 Pb[24 * L + r])
            iu = P_U * L + r
            u = (Pb[iu], Pb[iu + L], Pb[iu + 2 * L])
            x0, x1, x2 = Xb[r], Xb[L + r], Xb[2 * L + r]
            x3, x4, x5 = Xb[3 * L + r], Xb[4 * L + r], Xb[5 * L + r]
            n0, n1, n2, n3, n4, n5 = _rk4(_rhs, c, t, (x0, x1, x2, x3, x4, x5), u, h)
            v0 = J00 * n3 + J01 * n4 + J02 * n5
            v1 = J10 * n3 + J11 * n4 + J12 * n5
            v2 = J20 * n3 + J21 * n4 + J22 * n5
            it, im = X_TRAVEL * L + r, X_RIM * L + r
            t0, t1, t2 = Xb[it], Xb[it + L], Xb[it + 2 * L]
            m0, m1, m2 = Xb[im], Xb[im + L], Xb[im + 2 * L]
            Xb[r] = n0 if live else x0
            Xb[L + r] = n1 if live else x1
            Xb[2 * L + r] = n2 if live else x2
            Xb[3 * L + r] = n3 if live else x3
            Xb[4 * L + r] = n4 if live else x4
            Xb[5 * L + r] = n5 if live else x5
            Xb[it] = t0 + 0.5 * h * (m0 + v0) if live else t0
            Xb[it + L] = t1 + 0.5 * h * (m1 + v1) if live else t1
            Xb[it + 2 * L] = t2 + 0.5 * h * (m2 + v2) if live else t2
            Xb[im] = v0 if live else m0
            Xb[im + L] = v1 if live else m1
            Xb[im + 2 * L] = v2 if live else m2


#: The digest of the files whose functions the lanes compile (numba checks this file
#: only): :mod:`twomr_control.robot.rhs` (the right-hand side), :mod:`.integrator`
#: (RK4) and :mod:`.vmath`.
LANES_DIGEST = sources_digest(body_rhs, integrator, vmath)


def cached(f, name: str, digest: str, **names):
    """``f`` compiled and cached as ``name`` + ``digest``, ``names`` its constants."""
    g = with_globals(f, name, f"{name}_{digest}", **names)   # numba's cache file's name
    return numba.njit(cache=True, nogil=True, error_model="numpy")(g)


def _lanes(quiet: bool):
    """:func:`_substeps_code` compiled with the global ``_QUIET`` a constant."""
    return cached(_substeps_code, "substeps_quiet" if quiet else "substeps", LANES_DIGEST,
                  _QUIET=quiet)


substeps, substeps_quiet = _lanes(False), _lanes(True)
