"""The odometry's twist noise, measured where the base stands still.

Pure module (numpy).  A bag of a moving base holds the motion as well as the
noise: the spread of its whole twist is not the sensor's noise (on an
excitation bag it is about 20 times too large).  The noise is measured on the
*rest segments* only: runs of odometry rows over which the reference is
exactly zero, each without its first ``settle`` seconds (the base coasting to a
stop).  Each segment's own mean is taken out (a constant offset is a bias, not
noise) and the deviations of all segments are pooled.  ``twomr excite`` records
such a segment first (``--rest``, the trajectory's ``excitation_rest``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["MIN_SAMPLES", "SETTLE", "RestNoise", "rest_noise", "rest_segments"]

#: Time dropped at the start of each rest segment (the base coming to a stop) [s].
SETTLE = 0.5
#: Fewest odometry rows, over all rest segments, to measure the noise on [-].
MIN_SAMPLES = 100


class RestNoise(NamedTuple):
    """Twist noise at rest and where it was measured."""

    std: tuple          #: standard deviation of vx, vy, w [m/s, m/s, rad/s]
    windows: list       #: ``[(t_first, t_last, rows), ...]`` [s, s, -] of the segments used
    samples: int        #: rows used, over all windows [-]

    def describe(self) -> str:
        """One line: the windows, the sample count and the noise."""
        where = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b, _ in self.windows)
        return (f"rest {where} ({self.samples} samples): twist noise "
                f"[{', '.join(f'{s:.3g}' for s in self.std)}] (m/s, m/s, rad/s)")


def rest_segments(t, reference, settle: float = SETTLE) -> list:
    """``[(first row, end row), ...]`` of the rest segments (``end`` exclusive).

    ``t`` [s] the rows' times (increasing), ``reference`` an ``(n, 3)`` array of
    the reference twist in force at each row; a segment is a run of rows whose
    reference is exactly zero, from ``settle`` [s] after its first row.
    """
    t = np.asarray(t, float)
    still = np.all(np.asarray(reference, float) == 0.0, axis=1)
    out, i, n = [], 0, len(t)
    while i < n:
        if not still[i]:
            i += 1
            continue
        j = i
        while j < n and still[j]:
            j += 1
        first = i + int(np.searchsorted(t[i:j], t[i] + settle - 1e-9))
        if first < j:
            out.append((first, j))
        i = j
    return out


def rest_noise(t, twist, reference, settle: float = SETTLE,
               min_samples: int = MIN_SAMPLES) -> RestNoise:
    """Measure the twist noise on the rest segments; ValueError when they hold too few rows.

    ``twist`` an ``(n, 3)`` array of the measured twist [m/s, m/s, rad/s];
    ``t`` and ``reference`` as :func:`rest_segments` takes them.
    """
    t, z = np.asarray(t, float), np.asarray(twist, float)
    segs = [(a, b) for a, b in rest_segments(t, reference, settle)
            if np.isfinite(z[a:b]).all()]
    samples = sum(b - a for a, b in segs)
    if samples < min_samples or samples - len(segs) < 2:
        raise ValueError(
            f"{samples} odometry rows at rest (reference zero for more than {settle:g} s), "
            f"at least {min_samples} are needed: record a rest phase (twomr excite --rest S)")
    dev = np.concatenate([z[a:b] - z[a:b].mean(axis=0) for a, b in segs])
    dof = samples - len(segs)
    std = tuple(float(math.sqrt(float(np.sum(dev[:, c] ** 2)) / dof)) for c in range(3))
    return RestNoise(std, [(float(t[a]), float(t[b - 1]), b - a) for a, b in segs], samples)
