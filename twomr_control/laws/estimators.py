"""Twist estimators between the odometry and the control law: low-pass and observer.

Pure module (standard library; the model's matrices come in as numbers).
The control laws of :mod:`twomr_control.laws.controllers` see the measured body
twist ``z``; on a real base ``z`` comes from wheel encoders, quantized,
noisy and late (model.md section 7).  The laws feed ``z`` back through the
gain ``a_hat / delta`` (inside the boundary layer) or ``Kp``, so its noise
reaches the voltages, and ``|sigma|`` crosses a small dead zone on noise alone.
An estimator here gives the law ``z_hat`` instead; its derivation, and what
its lag costs, are in ``twomr_msgs_docs/control_design.md``.

Both estimators are per channel, discretised exactly for the period ``dt``
each update is given, and have explicit state (``reset()``).  Their
arithmetic is in plain functions of floats and 3-tuples at the top
(:func:`low_pass_step`, :func:`observer_predict`, :func:`observer_correct`):
the classes call them on floats, the numpy batch on ``(N,)`` arrays, and
the compiled batch (:mod:`twomr_sim.engine.batch_kernel`) has numba compile
these very functions, so every engine estimates with the same operations.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["LowPass", "TwistObserver", "low_pass_gains", "low_pass_step", "make_estimator",
           "observer_correct", "observer_gains", "observer_predict"]


def low_pass_gains(bandwidth, dt: float) -> tuple:
    """Return each channel's ``1 - exp(-omega dt)`` [-] for corners ``bandwidth`` [rad/s]."""
    return (1.0 - math.exp(-bandwidth[0] * dt), 1.0 - math.exp(-bandwidth[1] * dt),
            1.0 - math.exp(-bandwidth[2] * dt))


def low_pass_step(z_hat, z, g) -> tuple:
    """Return ``z_hat + g (z - z_hat)`` per channel: one exact step of :class:`LowPass`."""
    return (z_hat[0] + g[0] * (z[0] - z_hat[0]), z_hat[1] + g[1] * (z[1] - z_hat[1]),
            z_hat[2] + g[2] * (z[2] - z_hat[2]))


def observer_gains(A, bandwidth, dt: float) -> tuple:
    """Return ``(l1, l2)`` of :class:`TwistObserver` for period ``dt`` [s].

    ``l1_i = 1 - lambda_i^2 / (1 + A_ii dt)``, ``l2_i = (1 - lambda_i)^2 / dt``
    with ``lambda_i = exp(-omega_i dt)``: a double pole at ``-omega_i``.
    """
    l1, l2 = [], []
    for i in (0, 1, 2):
        lam = math.exp(-bandwidth[i] * dt)
        f = 1.0 + A[i][i] * dt
        l1.append(1.0 - lam * lam / f)
        l2.append((1.0 - lam) ** 2 / dt)
    return tuple(l1), tuple(l2)


#: The 3 x 3 identity, as nested tuples.
_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def observer_predict(A, B, d, nu, u, dt: float) -> tuple:
    """One Euler step of the nominal model with ``d_hat``: ``nu + dt (A nu + c(nu) + B u + d)``.

    ``c(nu) = (w vy, -w vx, 0)`` (model.md section 3); ``A``, ``B``: 3x3
    nested tuples [1/s], [(m/s^2)/V]; ``d`` [m/s^2, m/s^2, rad/s^2]; ``u`` [V].
    """
    vx, vy, w = nu[0], nu[1], nu[2]
    return (vx + dt * (A[0][0] * vx + A[0][1] * vy + A[0][2] * w + w * vy
                       + B[0][0] * u[0] + B[0][1] * u[1] + B[0][2] * u[2] + d[0]),
            vy + dt * (A[1][0] * vx + A[1][1] * vy + A[1][2] * w + -w * vx
                       + B[1][0] * u[0] + B[1][1] * u[1] + B[1][2] * u[2] + d[1]),
            w + dt * (A[2][0] * vx + A[2][1] * vy + A[2][2] * w + 0.0
                      + B[2][0] * u[0] + B[2][1] * u[1] + B[2][2] * u[2] + d[2]))


def observer_correct(nu_p, d, z, l1, l2) -> tuple:
    """Return ``(nu_hat, d_hat)`` corrected by the innovation ``z - nu_p``."""
    y0, y1, y2 = z[0] - nu_p[0], z[1] - nu_p[1], z[2] - nu_p[2]
    return ((nu_p[0] + l1[0] * y0, nu_p[1] + l1[1] * y1, nu_p[2] + l1[2] * y2),
            (d[0] + l2[0] * y0, d[1] + l2[1] * y1, d[2] + l2[2] * y2))


class LowPass:
    """First-order low-pass ``z_hat_dot = omega (z - z_hat)`` per channel.

    Exact discretisation over ``dt``: ``z_hat += (1 - exp(-omega dt)) (z - z_hat)``.
    Its lag is about ``1 / omega`` [s] at low frequency; the noise variance
    of white measurement noise drops by about ``omega dt / 2``.

    Parameters
    ----------
    bandwidth : 3 corner frequencies ``omega`` [rad/s], > 0

    """

    def __init__(self, bandwidth):
        self.bandwidth = tuple(float(b) for b in bandwidth)
        if len(self.bandwidth) != 3 or min(self.bandwidth) <= 0.0:
            raise ValueError(f"bandwidth must be 3 values > 0 rad/s, got {bandwidth}")
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next measurement is taken as it is."""
        self.z_hat = None

    def copy_state(self, other: "LowPass") -> None:
        """Take ``other``'s estimate (after a gain change rebuilt the law)."""
        self.z_hat = other.z_hat

    def update(self, z, u_prev, dt: float) -> tuple:
        """Return ``z_hat`` after the measurement ``z`` (``u_prev`` unused)."""
        if self.z_hat is None:
            self.z_hat = tuple(z)
            return self.z_hat
        self.z_hat = low_pass_step(self.z_hat, z, low_pass_gains(self.bandwidth, dt))
        return self.z_hat


class TwistObserver:
    """Extended-state observer of the body twist on the nominal model.

    The nominal model (model.md section 3) with everything it does not
    know (friction, the disturbance, wrong constants) lumped into ``d``:

    ``nu_dot = A_hat nu + c(nu) + B_hat u + d``,  ``d_dot = 0``.

    One step of length ``dt`` predicts with the model and the voltages
    applied during it, then corrects with the measurement::

        nu_p  = nu_hat + dt (A_hat nu_hat + c(nu_hat) + B_hat u_prev + d_hat)
        nu_hat = nu_p + l1 (z - nu_p),   d_hat = d_hat + l2 (z - nu_p)

    With ``f_i = 1 + A_hat_ii dt`` the gains ``l1_i = 1 - lambda_i^2 / f_i``,
    ``l2_i = (1 - lambda_i)^2 / dt`` put both eigenvalues of the channel's
    error dynamics at ``lambda_i = exp(-omega_i dt)``: a double pole at
    ``-omega_i`` [rad/s] in continuous terms (control_design.md, section 3).
    A constant ``d`` (friction while moving, a model error) is estimated
    without bias, so unlike :class:`LowPass` the estimate does not trail the
    twist while the robot accelerates under a known voltage.

    ``delay_steps``: the odometry is that many control periods old; the
    observer then corrects the estimate of that past instant with it and
    predicts forward through the voltages applied since (a Smith predictor
    on the model), so the law acts on the present twist.

    Parameters
    ----------
    A_hat, B_hat : 3 x 3 and 3 x N nested sequences of the nominal model [1/s], [(m/s^2)/V]
    bandwidth : 3 observer bandwidths ``omega`` [rad/s], > 0
    delay_steps : int >= 0

    """

    def __init__(self, A_hat, B_hat, bandwidth, delay_steps: int = 0):
        self.A = tuple(tuple(float(v) for v in row) for row in A_hat)
        self.B = tuple(tuple(float(v) for v in row) for row in B_hat)
        #: N, the wheels (columns of B_hat); for N != 3 a prediction sums B u first
        self.n_wheels = len(self.B[0])
        self.bandwidth = tuple(float(b) for b in bandwidth)
        if len(self.bandwidth) != 3 or min(self.bandwidth) <= 0.0:
            raise ValueError(f"bandwidth must be 3 values > 0 rad/s, got {bandwidth}")
        if int(delay_steps) != delay_steps or delay_steps < 0:
            raise ValueError(f"delay_steps must be an integer >= 0, got {delay_steps}")
        self.delay_steps = int(delay_steps)
        self._gains_dt = None
        self.reset()

    def reset(self) -> None:
        """Forget the estimates; the next measurement starts them (``d_hat = 0``)."""
        self.nu_hat = None                 # estimate at the measurement's instant
        self.d_hat = (0.0, 0.0, 0.0)       # lumped unknown acceleration [m/s^2, m/s^2, rad/s^2]
        self.u_hist = deque(maxlen=self.delay_steps + 1)   # voltages since then, oldest first

    def copy_state(self, other: "TwistObserver") -> None:
        """Take ``other``'s estimates and voltage history."""
        self.nu_hat, self.d_hat = other.nu_hat, other.d_hat
        self.u_hist = deque(other.u_hist, maxlen=self.delay_steps + 1)

    def gains(self, dt: float) -> tuple:
        """Return ``(l1, l2)``, the correction gains for period ``dt`` [s] (cached)."""
        if self._gains_dt != dt:
            self._gains_dt, self._l = dt, observer_gains(self.A, self.bandwidth, dt)
        return self._l

    def _predict(self, nu, u, dt: float) -> tuple:
        """One Euler step of the nominal model with ``d_hat`` (:func:`observer_predict`).

        N != 3 wheels: ``B u`` (3 x N times N) is the body acceleration the
        voltages give, handed on with ``B = I`` (``1.0 x + 0.0 y + 0.0 z`` is
        ``x`` exactly).
        """
        if self.n_wheels != 3:
            B = self.B
            u = tuple(sum(b * ui for b, ui in zip(row, u)) for row in B)
            return observer_predict(self.A, _IDENTITY, self.d_hat, nu, u, dt)
        return observer_predict(self.A, self.B, self.d_hat, nu, u, dt)

    def update(self, z, u_prev, dt: float) -> tuple:
        """Return the twist estimate for now after measurement ``z``.

        ``u_prev`` [V] is what was applied over the period that just ended
        (None before the first output).
        """
        hist = self.u_hist
        if u_prev is not None:
            hist.append(tuple(u_prev))
        if self.nu_hat is None:
            self.nu_hat = tuple(z)
        else:
            # the measurement is delay_steps old: the voltage that moved the
            # estimate to its instant is the oldest of the history
            u_then = hist[0] if len(hist) > self.delay_steps else (0.0,) * self.n_wheels
            l1, l2 = self.gains(dt)
            nu_p = self._predict(self.nu_hat, u_then, dt)
            self.nu_hat, self.d_hat = observer_correct(nu_p, self.d_hat, z, l1, l2)
        if not self.delay_steps:
            return self.nu_hat
        # forward through the voltages applied after the measured instant
        nu = self.nu_hat
        for u in list(hist)[1:] if len(hist) > self.delay_steps else list(hist):
            nu = self._predict(nu, u, dt)
        return nu


def make_estimator(kind: str, model, bandwidth, delay_steps: int = 0):
    """Estimator named by ``twist_filter``: None for ``none``."""
    if kind == "none":
        return None
    if kind == "lowpass":
        return LowPass(bandwidth)
    if kind == "observer":
        return TwistObserver(model.A_hat.tolist(), model.B_hat.tolist(), bandwidth,
                             delay_steps)
    raise ValueError(f"unknown twist_filter {kind!r}: use none, lowpass or observer")
