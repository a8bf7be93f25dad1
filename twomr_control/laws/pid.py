"""The PI(D) baseline on the body twist.

Pure module.  Same reference, estimate, friction term, integral and limit as
the sliding mode laws (:mod:`.controller_base`), no switching term.
"""

from __future__ import annotations

from . import law
from .controller_base import BodyTwistController, ControlOutput, check_vec, model_input
from ..robot.model import NominalModel

__all__ = ["PidController"]


class PidController(BodyTwistController):
    """PI(D) baseline: per-channel PI on the body-twist error through ``B_hat^-1``.

    ``u = B_hat^-1 [Kp e + Ki integral(e) - Kd z_dot]``, with no model
    feed-forward: what a practitioner tunes per axis on a kiwi base when no
    model is trusted.  The derivative acts on the measured twist (estimated
    by backward difference) so reference steps cause no derivative kick.
    ``u_eq`` holds the friction feed-forward ``u_f`` (zeros without
    friction_compensation), ``u_sw`` the feedback part.
    """

    def __init__(self, model: NominalModel, kp, ki, kd, voltage_limit, max_reference_accel,
                 estimator=None, friction=None, integral_error: str = "estimate",
                 limiter=None):
        self.kp = check_vec("pid_kp", kp)
        self.ki = check_vec("pid_ki", ki)
        self.kd = check_vec("pid_kd", kd)
        super().__init__(model, voltage_limit, max_reference_accel, estimator, friction,
                         integral_error, limiter)

    def reset(self) -> None:
        super().reset()
        self.z_prev = None

    def _carry_law_state(self, old, keep_gains: bool) -> None:
        self.z_prev = old.z_prev

    def update(self, z, z_d, dt, pose=None) -> ControlOutput:
        """One control step; refuses non-finite input without changing state."""
        z, z_d, dt = self._inputs(z, z_d, dt)
        ie, pose = self._integral(pose)
        z_d, ref_state = self._limited_reference(z_d, dt)
        z_measured, z = z, self._estimate(z, dt)
        z_d_dot = self._reference_derivative(z_d, dt)
        e = law.tracking_error(z_d, z)
        zp = self.z_prev if self.z_prev is not None else z
        acc = law.pid_acceleration(self.kp, self.ki, self.kd, e, ie, z, zp, dt)
        u_fb = self._to_volts(acc)
        uf, u_in = None, u_fb
        if self.friction is not None:
            uf = self.friction.volts(z, z_d)
            u_in = self.add_volts(uf, u_fb)
        u, saturated, scale = self._limit(u_in)
        self._commit_integral(ie, e, z_measured, z_d, dt, saturated, pose)
        self.z_d_prev, self.z_prev, self.u_prev = z_d, z, model_input(u, uf)
        self._commit_reference(ref_state)
        return ControlOutput(u, e, None, None, uf or (0.0,) * self.n_wheels, u_fb, z_d_dot,
                             saturated, scale, z, z_d)
