"""The odometry's twist noise, measured where the base stands still.

Pure module (numpy).  A bag of a moving base holds the motion as well as the
noise: the spread of its whole twist is not the sensor's noise (on an
excitation bag it is about 20 times too large).  The noise is measured on the
*rest segments* only: runs of odometry rows over which the reference is
exactly zero, each without its first ``settle`` seconds (the base coasting to a
stop).  Each segment's own mean is taken out (a constant offset is a bias, not
noise) and the deviations of all segments are pooled.  ``twomr excite`` records
such a segment first (``--rest``, the trajectory's ``excitation_rest``).

The same segments tell whether the odometry *pose* carries the random walk of
the twist's noise (:func:`pose_at_rest`): it does when the pose moves by
exactly the twist times the period (it integrates the twist) *and* that
noise is white (its sums grow like a random walk).  A pose from encoder
counts integrates a twist whose noise telescopes (count differences); a pose
from another sensor, or the simulator's, does not follow the twist's noise.
``integral_error: pose`` is only worth having on a pose that does not walk
(control_design.md section 10).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["FOLLOWS", "MIN_SAMPLES", "SETTLE", "WALK_LAG", "WHITE", "PoseAtRest", "RestNoise",
           "pose_at_rest", "rest_noise", "rest_segments"]

#: Time dropped at the start of each rest segment (the base coming to a stop) [s].
SETTLE = 0.5
#: Fewest odometry rows, over all rest segments, to measure the noise on [-].
MIN_SAMPLES = 100
#: Rows summed to tell white twist noise (sums grow with the rows) from telescoping [-].
WALK_LAG = 40
#: Below this share of the twist noise's variance, the pose's one-row change minus the
#: twist times the period is "none": the pose integrates the twist [-].
FOLLOWS = 0.25
#: Above this, the twist noise's sums over WALK_LAG rows grow as a random walk's [-].
WHITE = 0.25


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


class PoseAtRest(NamedTuple):
    """What the odometry pose does while the base stands still, against its twist."""

    std: tuple          #: the pose's one-row noise x, y, theta [m, m, rad]
    follows: float      #: (pose change - twist x period)^2 over (twist noise x period)^2 [-]
    white: float        #: var(sum of WALK_LAG twist rows) / (WALK_LAG var(one row)) [-]
    samples: int        #: rows used, over all windows [-]

    @property
    def walks(self) -> bool:
        """Tell whether the pose carries the twist noise's random walk.

        It does when it integrates the twist (``follows`` below
        :data:`FOLLOWS`) and the twist's noise is white (``white`` above
        :data:`WHITE`: about 1 for white noise, ``2 / WALK_LAG`` for count
        differences, 0 for a twist that does not change).
        """
        return self.follows < FOLLOWS and self.white > WHITE

    def describe(self) -> str:
        """One line: whether the pose walks, why, its noise and the samples."""
        return (f"odometry pose at rest ({self.samples} samples): "
                + ("random-walks" if self.walks else "does not random-walk")
                + f" (it moves by the twist x period to {self.follows:.2g} of the twist "
                f"noise's share, and that noise's {WALK_LAG}-row sums grow "
                f"{self.white:.2g} x a random walk's), noise "
                f"[{', '.join(f'{s:.3g}' for s in self.std)}] (m, m, rad)")


def pose_at_rest(t, pose, twist, reference, settle: float = SETTLE,
                 min_samples: int = MIN_SAMPLES) -> PoseAtRest:
    """Measure how the odometry pose moves at rest; ValueError if too few rows.

    ``pose`` an ``(n, 3)`` array ``x, y, theta`` [m, m, rad], ``twist`` the
    measured twist ``(n, 3)`` [m/s, m/s, rad/s] of the same messages; ``t`` and
    ``reference`` as :func:`rest_segments` takes them.  Only segments of more
    than :data:`WALK_LAG` rows count.  ``follows`` compares the pose's
    one-row change in the body frame with the twist times the row's period
    (the twist of the row's start or of its end, whichever fits), relative
    to the twist noise times the period (0 for a pose that integrates its
    twist, about 1 for one that does not follow it); ``white`` is the largest
    channel's ratio (0 when the twist never changes).
    """
    t, p, z = np.asarray(t, float), np.asarray(pose, float), np.asarray(twist, float)
    segs = [(a, b) for a, b in rest_segments(t, reference, settle)
            if b - a > WALK_LAG and np.isfinite(p[a:b]).all() and np.isfinite(z[a:b]).all()]
    samples = sum(b - a for a, b in segs)
    if samples < min_samples:
        raise ValueError(
            f"{samples} odometry rows at rest in segments longer than {WALK_LAG} rows, at "
            f"least {min_samples} are needed: record a rest phase (twomr excite --rest S)")
    dp, z0, z1, dt, dev, sums = [], [], [], [], [], []
    for a, b in segs:
        d = p[a + 1:b] - p[a:b - 1]
        c, s = np.cos(p[a:b - 1, 2]), np.sin(p[a:b - 1, 2])
        dp.append(np.column_stack([c * d[:, 0] + s * d[:, 1], c * d[:, 1] - s * d[:, 0],
                                   (d[:, 2] + math.pi) % (2.0 * math.pi) - math.pi]))
        z0.append(z[a:b - 1])
        z1.append(z[a + 1:b])
        dt.append(np.diff(t[a:b])[:, None])
        m = z[a:b] - z[a:b].mean(axis=0)
        dev.append(m)
        k = (b - a) // WALK_LAG
        sums.append(m[:k * WALK_LAG].reshape(k, WALK_LAG, 3).sum(axis=1))
    dp, z0, z1, dt = (np.concatenate(x) for x in (dp, z0, z1, dt))
    dev, sums = np.concatenate(dev), np.concatenate(sums)
    var = np.mean(dev ** 2, axis=0)
    noise = float(np.sum(var * np.mean(dt ** 2)))
    miss = min(float(np.sum(np.mean((dp - zz * dt) ** 2, axis=0))) for zz in (z0, z1))
    follows = miss / noise if noise > 0.0 else 0.0
    white = max((float(np.mean(sums[:, c] ** 2) / (WALK_LAG * var[c])) for c in range(3)
                 if var[c] > 0.0), default=0.0)
    d1 = np.mean(np.concatenate([p[a + 1:b] - p[a:b - 1] for a, b in segs]) ** 2, axis=0)
    return PoseAtRest(tuple(float(math.sqrt(v / 2.0)) for v in d1), follows, white, samples)
