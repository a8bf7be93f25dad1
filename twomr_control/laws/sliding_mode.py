"""Integral sliding mode control on the body twist: ISMC (eq. 18) and AISMC (eqs. 19-20).

Pure module.  :class:`SlidingModeController` is the law with a fixed gain
(ISMC) or with :class:`AdaptiveGain` (AISMC); the arithmetic is
:mod:`twomr_control.laws.law`'s, the state and the rules around it
:mod:`.controller_base`'s.
"""

from __future__ import annotations

import functools

from . import law
from .controller_base import BodyTwistController, ControlOutput, check_vec, model_input
from ..robot.model import NominalModel

__all__ = ["AdaptiveGain", "SlidingModeController", "switching_function"]


def switching_function(kind: str):
    """Return ``psi(s)`` for ``kind`` in ``sat``, ``tanh``, ``sign`` (eq. 18).

    ``sat`` and ``tanh`` take ``s = sigma / delta``; ``sign`` ignores delta's
    scale (``sign(sigma / delta) = sign(sigma)``) and chatters in discrete time.
    :func:`twomr_control.laws.law.switching` is the formula.
    """
    if kind not in law.SWITCHING:
        raise ValueError(f"unknown switching function {kind!r}: use sat, tanh or sign")
    return functools.partial(law.switching, law.SWITCHING[kind])


class SlidingModeController(BodyTwistController):
    """Integral sliding mode control on the body twist, fixed or adaptive gain.

    ``sigma = e + rho * integral(e)`` (eq. 15) and

    ``u = B_hat^-1 [z_d_dot - A_hat z - c(z) + rho e] + B_hat^-1 K psi(sigma / delta)``

    with ``K = diag(G)`` for ISMC (eq. 18) or ``K = diag(a_hat)`` for AISMC
    (eqs. 19-20).  Parameters are per-channel 3-sequences.

    Parameters
    ----------
    model : NominalModel
    rho : integral gain [1/s], > 0
    delta : boundary layer [m/s, m/s, rad/s], > 0
    switching : 'sat' | 'tanh' | 'sign'
    gain : G for ISMC, or ``a_hat(0)`` for AISMC [m/s^2, m/s^2, rad/s^2]
    adaptive : None for ISMC, else an :class:`AdaptiveGain`
    voltage_limit : largest |u_i| [V], > 0
    max_reference_accel : clip of the reference derivative [m/s^2, m/s^2, rad/s^2]
    estimator : None (use ``z`` as measured) or a :mod:`twomr_control.laws.estimators` object
    friction : None or a :class:`FrictionCompensation` (eq. 11's ``u_f``)
    integral_error : 'estimate' (the paper's), 'measurement': the integral in sigma
        sums ``z_d - z`` of the measured twist instead of the estimate's, or 'pose':
        the pose error against the reference path takes its place
        (:mod:`twomr_control.laws.pose_integral`; needs friction or disturbance compensation)
    disturbance_compensation : subtract the observer's ``d_hat`` in the equivalent
        control, ``u_eq = B_hat^-1 [... - d_hat]`` (needs the observer)

    """

    def __init__(self, model: NominalModel, rho, delta, gain, switching, adaptive,
                 voltage_limit, max_reference_accel, estimator=None, friction=None,
                 integral_error: str = "estimate", disturbance_compensation: bool = False,
                 limiter=None):
        self.rho = check_vec("rho", rho)
        self.delta = check_vec("delta", delta)
        if min(self.rho) <= 0.0 or min(self.delta) <= 0.0:
            raise ValueError(f"rho and delta must be > 0, got {self.rho}, {self.delta}")
        self.gain0 = check_vec("gain", gain)
        self.switching = switching
        self.psi = switching_function(switching)
        #: the switching function's code in :data:`twomr_control.laws.law.SWITCHING`
        self.psi_kind = law.SWITCHING[switching]
        self.adaptive = adaptive
        if disturbance_compensation and not hasattr(estimator, "d_hat"):
            raise ValueError("disturbance_compensation needs the observer (twist_filter "
                             "observer): d_hat is its estimate")
        #: subtract the observer's d_hat in the equivalent control (disturbance_compensation)
        self.compensate_disturbance = bool(disturbance_compensation)
        if integral_error == "pose" and friction is None and not disturbance_compensation:
            raise ValueError("integral_error pose needs friction_compensation or "
                             "disturbance_compensation observer: inside the boundary layer "
                             "the uncompensated friction holds sigma near delta / 2, which "
                             "the pose integral turns into a pose error (control_design.md "
                             "section 10)")
        super().__init__(model, voltage_limit, max_reference_accel, estimator, friction,
                         integral_error, limiter)

    def _carry_law_state(self, old, keep_gains: bool) -> None:
        if keep_gains and self.adaptive is not None:
            self.a_hat = tuple(self.adaptive.clamp(i, a) for i, a in enumerate(old.a_hat))

    def switching_gain(self, out) -> tuple:
        """Return the switching gain of ``out``: a_hat (AISMC) or the fixed G (ISMC)."""
        return out.a_hat if out.a_hat is not None else self.gain0

    def reset(self) -> None:
        super().reset()
        self.a_hat = self.gain0             # a tuple: replaced, never mutated
        if self.adaptive is not None:
            self.a_hat = tuple(self.adaptive.clamp(i, a) for i, a in enumerate(self.a_hat))

    def update(self, z, z_d, dt, pose=None) -> ControlOutput:
        """One control step; refuses non-finite input without changing state."""
        z, z_d, dt = self._inputs(z, z_d, dt)
        ie, pose = self._integral(pose)
        z_d, ref_state = self._limited_reference(z_d, dt)
        z_measured, z = z, self._estimate(z, dt)
        zdd = self._reference_derivative(z_d, dt)
        rho, d, k = self.rho, self.delta, self.a_hat
        e = law.tracking_error(z_d, z)                                   # eq. 14
        sigma = law.sliding_variable(e, ie, rho)                         # eq. 15
        acc_eq = law.equivalent_acceleration(zdd, self.a_mat, z, e, rho)  # eq. 17
        if self.compensate_disturbance:          # the lumped unknown the observer estimates
            dh = self.estimator.d_hat
            acc_eq = (acc_eq[0] - dh[0], acc_eq[1] - dh[1], acc_eq[2] - dh[2])
        # eqs. 18 / 20: K psi(sigma / delta), K = G (ISMC) or a_hat (AISMC)
        acc_sw = law.switching_acceleration(self.psi_kind, k, sigma, d)
        u_eq, uf = self._to_volts(acc_eq), None
        if self.friction is not None:                    # eq. 11: + u_f, known friction
            uf = self.friction.volts(z, z_d)
            u_eq = self.add_volts(u_eq, uf)
        u_sw = self._to_volts(acc_sw)
        u, saturated, scale = self._limit(self.add_volts(u_eq, u_sw))
        a_used = k if self.adaptive is not None else None
        self._commit_integral(ie, e, z_measured, z_d, dt, saturated, pose)  # anti-windup
        if not saturated and self.adaptive is not None:
            self.a_hat = self.adaptive.step(k, sigma, dt)
        self.z_d_prev, self.u_prev = z_d, model_input(u, uf)
        self._commit_reference(ref_state)
        return ControlOutput(u, e, sigma, a_used, u_eq, u_sw, zdd, saturated, scale, z, z_d)


class AdaptiveGain:
    """Adaptive law for ``a_hat`` (model.md section 4), one Euler step per call.

    * ``abs``: ``a_hat_dot_i = g_i |sigma_i|`` while ``|sigma_i| > eps_i``
      (dead zone), the law the Lyapunov function of eq. 21 needs;
    * ``plestan``: ``a_hat_dot_i = g_i |sigma_i| sign(|sigma_i| - eps_i)``
      (Plestan et al. 2010), which lets the gain come down again.

    Either law can leak: ``- l_i (a_hat_i - a_min_i)`` is added to
    ``a_hat_dot_i`` (sigma-modification, Ioannou and Kokotovic 1983), so a
    gain that noise or a past disturbance raised returns to ``a_min_i`` with
    time constant ``1 / l_i`` once ``|sigma|`` no longer pushes it
    (control_design.md, section 2).  All are clamped to ``[a_min_i, a_max_i]``.
    """

    def __init__(self, rate, dead_zone, a_min, a_max, law, leakage=(0.0, 0.0, 0.0)):
        if law not in ("abs", "plestan"):
            raise ValueError(f"unknown adaptation law {law!r}: use abs or plestan")
        self.rate = check_vec("adaptation_rate", rate)
        self.dead_zone = check_vec("adaptation_dead_zone", dead_zone)
        self.a_min = check_vec("a_min", a_min)
        self.a_max = check_vec("a_max", a_max)
        if any(lo > hi for lo, hi in zip(self.a_min, self.a_max)):
            raise ValueError(f"a_min {self.a_min} must be <= a_max {self.a_max}")
        self.leakage = check_vec("adaptation_leakage", leakage)
        if min(self.leakage) < 0.0:
            raise ValueError(f"adaptation_leakage must be >= 0 1/s, got {self.leakage}")
        self.law = law

    def clamp(self, i: int, a: float) -> float:
        lo, hi = self.a_min[i], self.a_max[i]
        return lo if a < lo else (hi if a > hi else a)

    def step(self, a_hat, sigma, dt: float) -> tuple:
        """``a_hat`` after one Euler step of length ``dt`` [s] at ``sigma``, per channel."""
        return law.adapt(a_hat, sigma, dt, self.rate, self.dead_zone, self.law != "abs",
                         self.leakage, self.a_min, self.a_max)
