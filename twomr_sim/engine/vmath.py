"""atan, sin and cos in plain arithmetic, so that a compiler can vectorize them over runs.

Pure module (the standard library only).  The compiled batch
(:mod:`twomr_sim.engine.batch_kernel`) integrates many runs side by side, one
SIMD lane per run; a call to the C library's ``atan``, ``sin`` or ``cos``
stops the compiler from vectorizing the loop, and these three functions are
most of the plant's cost (three ``atan`` for the wheels' friction, ``sin`` and
``cos`` of the heading and the disturbance per right-hand side).  Written
here as polynomials with selects in place of branches, they compile into
vector code and stay within 2 units in the last place (ulp) of the C
library's results, which is what ``test_vmath`` measures (and
``test_batch_jit`` checks that whole runs stay within 1e-9 m of the numpy
batch and of ``twomr sim``, which use the C library).

Method (textbook): ``atan`` reduces ``|x| > 1`` by ``atan(x) = pi/2 -
atan(1/x)`` and then, about ``c = tan(pi/8)`` or ``1``, by ``atan(t) =
atan(c) + atan((t - c) / (1 + t c))``, so that its Taylor series runs on
``|u| <= tan(pi/16)`` (11 terms).  ``sin`` and ``cos`` reduce ``x`` by the
nearest multiple of ``pi/2`` (``pi/2`` in three parts, Cody and Waite, from 60
digits of pi), then take Taylor series on ``|r| <= pi/4`` (8 terms each) and
pick the quadrant.  Polynomials are evaluated by Estrin's scheme (shorter
dependency chains than Horner's, which is what the vector code waits on).
The arguments here stay small (a heading within a few pi, a disturbance
phase of a few thousand radians at most), well inside the reduction's
accuracy (about ``|x| < 1e6``).
"""

from __future__ import annotations

import math
from fractions import Fraction

__all__ = ["atan", "sin", "cos"]

#: pi to 60 significant digits [rad] (reduction constants are cut from it).
_PI = Fraction("3.14159265358979323846264338327950288419716939937510582097494")


def _head(v: Fraction, bits: int) -> float:
    """``v`` cut to its leading ``bits`` bits (a multiple by an integer below 2**20 is exact)."""
    m, e = math.frexp(float(v))
    return math.ldexp(math.floor(m * 2 ** bits), e - bits)


_P1 = _head(_PI / 2, 33)                              # pi/2 = _P1 + _P2 + _P3 [rad]
_P2 = _head(_PI / 2 - Fraction(_P1), 33)
_P3 = float(_PI / 2 - Fraction(_P1) - Fraction(_P2))
_PIO2_HI = float(_PI / 2)                             # pi/2 = _PIO2_HI + _PIO2_LO [rad]
_PIO2_LO = float(_PI / 2 - Fraction(_PIO2_HI))
_PIO4_HI = float(_PI / 4)
_PIO4_LO = float(_PI / 4 - Fraction(_PIO4_HI))
_TWO_OVER_PI = float(2 / _PI)
#: 1.5 * 2**52: ``(y + _ROUND) - _ROUND`` is ``y`` rounded to the nearest integer
#: (ties to even) for ``|y| < 2**51``, in float arithmetic alone [-].
_ROUND = 6755399441055744.0
_T16 = math.tan(math.pi / 16)                         # reduction thresholds [-]
_T316 = math.tan(3.0 * math.pi / 16)
_C8 = math.tan(math.pi / 8)                           # the middle centre c [-]
_O8 = math.atan(_C8)                                  # atan(c) of that double [rad]
#: atan(u) = u + u y (A0 + A1 y + ...), y = u^2: A_k = (-1)^(k+1) / (2k + 3).
_A = tuple((-1.0) ** (k + 1) / (2 * k + 3) for k in range(11))
#: sin(r) = r + r z (S0 + S1 z + ...), z = r^2: S_k = (-1)^(k+1) / (2k + 3)!.
_S = tuple((-1.0) ** (k + 1) / math.factorial(2 * k + 3) for k in range(8))
#: cos(r) = 1 - z/2 + z^2 (C0 + C1 z + ...): C_k = (-1)^k / (2k + 4)!.
_C = tuple((-1.0) ** k / math.factorial(2 * k + 4) for k in range(8))


def atan(x):
    """Arc tangent [rad] of ``x``, within 2 ulp of ``math.atan``."""
    ax = abs(x)
    big = ax > 1.0
    t = 1.0 / ax if big else ax
    hi = t > _T316
    mid = t > _T16
    c = 1.0 if hi else _C8
    u = (t - c) / (1.0 + t * c) if mid else t
    y = u * u
    y2 = y * y
    y4 = y2 * y2
    p03 = (_A[0] + _A[1] * y) + (_A[2] + _A[3] * y) * y2
    p47 = (_A[4] + _A[5] * y) + (_A[6] + _A[7] * y) * y2
    p8a = (_A[8] + _A[9] * y) + _A[10] * y2
    r = u + u * (y * ((p03 + p47 * y4) + p8a * (y4 * y4)))
    r = (_PIO4_HI + (r + _PIO4_LO)) if hi else ((_O8 + r) if mid else r)
    r = ((_PIO2_HI - r) + _PIO2_LO) if big else r
    return -r if x < 0.0 else r


def _reduced(x):
    """``(s, c, q)``: sin and cos of ``r = x - n pi/2`` (``|r| <= pi/4``) and ``n mod 4``."""
    n = (x * _TWO_OVER_PI + _ROUND) - _ROUND    # the nearest integer, as a float
    r = ((x - n * _P1) - n * _P2) - n * _P3
    z = r * r
    z2 = z * z
    z4 = z2 * z2
    s = ((_S[0] + _S[1] * z) + (_S[2] + _S[3] * z) * z2) \
        + ((_S[4] + _S[5] * z) + (_S[6] + _S[7] * z) * z2) * z4
    c = ((_C[0] + _C[1] * z) + (_C[2] + _C[3] * z) * z2) \
        + ((_C[4] + _C[5] * z) + (_C[6] + _C[7] * z) * z2) * z4
    hz = 0.5 * z
    w = 1.0 - hz
    # floor(n / 4) = round(n / 4 - 3/8): n / 4 lies on a quarter, never on a tie
    return (r + r * z * s, w + (((1.0 - w) - hz) + z2 * c),
            n - 4.0 * (((0.25 * n - 0.375) + _ROUND) - _ROUND))


def sin(x):
    """Sine of a finite ``x`` [rad], within 2 ulp of ``math.sin`` (absolute error < 1e-16)."""
    s, c, q = _reduced(x)
    return s if q == 0.0 else (c if q == 1.0 else (-s if q == 2.0 else -c))


def cos(x):
    """Cosine of a finite ``x`` [rad], within 2 ulp of ``math.cos`` (absolute error < 1e-16)."""
    s, c, q = _reduced(x)
    return c if q == 0.0 else (-s if q == 1.0 else (-c if q == 2.0 else s))
