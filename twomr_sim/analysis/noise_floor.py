"""The twist-noise floor: how far a perfect tracker of a noisy twist still ends from the goal.

Pure module (numpy).  A law that sees only the measured twist ``z = nu + n``
and tracks it perfectly (``z = z_d`` at every sample) drives the true twist
``nu = z_d - n``: the true pose integrates the noise and random-walks away
from the reference path.  With white noise of standard deviation ``std`` per
sample, held over each control period ``T``, this module integrates that
true twist (exact arcs, :func:`twomr_control.robot.wheel_odometry.arc_step`'s
formula on arrays) for many seeds and gives the distribution of the end's
distance to the noise-free end: a floor no twist-feedback law can beat on
average, and the yardstick ``twomr tune`` and ``twomr commission`` hold
their results to.  (A pose that does not integrate the twist noise, such as
wheel odometry from encoder counts, is not bound by it.)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..engine.simulator import n_steps, reference_sampler

__all__ = ["SEEDS", "NoiseFloor", "noise_floor"]

#: Seeds the floor is estimated over [-].
SEEDS = 400


class NoiseFloor(NamedTuple):
    """End distance of a perfect tracker of the measured twist, over seeds."""

    p50: float          #: median [m]
    p95: float          #: 95th percentile [m]
    seeds: int          #: runs it was estimated from [-]
    noise: tuple        #: the twist noise [m/s, m/s, rad/s]

    def describe(self, result: float | None = None, what: str = "") -> str:
        """One line: the floor, and ``result`` [m] as a multiple of its median."""
        line = (f"twist-noise floor (a perfect tracker of the measured twist, noise "
                f"[{', '.join(f'{s:.3g}' for s in self.noise)}], {self.seeds} seeds): end "
                f"p50 / p95 {100 * self.p50:.2f} / {100 * self.p95:.2f} cm")
        if result is not None and self.p50 > 0.0:
            line += f"; {what or 'the result'} {100 * result:.2f} cm is " \
                f"{result / self.p50:.2f} x its median"
        return line


def _arc(x, y, th, vx, vy, w, dt: float):
    """One exact arc step of the body twists (arrays over seeds) held for ``dt`` [s]."""
    dth = w * dt
    small = np.abs(dth) < 1e-9
    safe = np.where(small, 1.0, w)
    s, c1 = np.sin(dth), np.cos(dth) - 1.0
    dx = np.where(small, (vx - 0.5 * vy * dth) * dt, (vx * s + vy * c1) / safe)
    dy = np.where(small, (vy + 0.5 * vx * dth) * dt, (vy * s - vx * c1) / safe)
    c, s = np.cos(th), np.sin(th)
    return x + c * dx - s * dy, y + s * dx + c * dy, th + dth


def noise_floor(scenario, noise, seeds: int = SEEDS, seed: int = 0) -> NoiseFloor:
    """Estimate the floor for ``scenario``'s reference and plant period, with twist ``noise``.

    ``noise``: standard deviations [m/s, m/s, rad/s] of white noise per sample.
    """
    std = np.asarray(noise, float).reshape(3)
    T = float(scenario.plant["step_period"])
    N = n_steps(scenario.trajectory["duration"], T)
    z_d_at = reference_sampler(scenario)
    rng = np.random.default_rng(seed)
    x0, y0, th0 = (float(v) for v in scenario.plant["initial_pose"])
    x = np.full(seeds + 1, x0)          # run 0 is the noise-free path
    y, th = np.full(seeds + 1, y0), np.full(seeds + 1, th0)
    scale = np.concatenate([[0.0], np.ones(seeds)])
    for k in range(N):
        zd = z_d_at(k * T)
        n = rng.standard_normal((3, seeds + 1)) * std[:, None] * scale
        x, y, th = _arc(x, y, th, zd[0] - n[0], zd[1] - n[1], zd[2] - n[2], T)
    d = np.hypot(x[1:] - x[0], y[1:] - y[0])
    return NoiseFloor(float(np.median(d)), float(np.percentile(d, 95)), int(seeds),
                      tuple(float(s) for s in std))
