"""What every body-twist law shares: the step's output, the reference, the limit.

Pure module (numpy only through :mod:`twomr_control.robot.model`).  The laws
(:mod:`.sliding_mode`: ISMC and AISMC; :mod:`.pid`: the PI baseline) derive
from :class:`BodyTwistController`, which holds the nominal model, the twist
estimate, the reference derivative and its limits, the friction term, the
integral of the error (twist or pose) and the voltage limit; the shared rules
are in :mod:`.controllers`' docstring.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from . import law
from ..robot.model import NominalModel, friction_volts, friction_volts_wheels
from .pose_integral import PoseIntegral

__all__ = ["BodyTwistController", "ControlOutput", "FrictionCompensation", "check_vec",
           "friction_compensation", "friction_compensation_wheels", "integrated_error",
           "model_input", "reference_derivative"]


class ControlOutput(NamedTuple):
    """Everything one control step computed; ``u`` is what is applied [V].

    ``sigma`` is None for PID; ``a_hat`` is None for ISMC and PID.
    ``u_eq`` and ``u_sw`` are the equivalent (with the friction term ``u_f``
    when it is compensated) and switching (PID: feedback) parts before
    limiting; ``scale`` is the common limiting factor (1 = not limited);
    ``z_hat`` is the twist the law used (the measurement itself without an
    estimator); ``z_d`` the reference it tracked (the request, or with
    reference limits the limited reference).
    """

    u: tuple
    e: tuple
    sigma: tuple | None
    a_hat: tuple | None
    u_eq: tuple
    u_sw: tuple
    z_d_dot: tuple
    saturated: bool
    scale: float
    z_hat: tuple
    z_d: tuple | None = None


_isfinite = math.isfinite


def check_vec(name: str, v) -> tuple:
    """``v`` as a tuple of 3 finite floats, or ValueError naming ``name``."""
    if len(v) != 3:
        raise ValueError(f"{name} must have 3 entries, got {len(v)}")
    a, b, c = float(v[0]), float(v[1]), float(v[2])
    if not (_isfinite(a) and _isfinite(b) and _isfinite(c)):
        raise ValueError(f"{name} must be finite, got {(a, b, c)}")
    return (a, b, c)


def reference_derivative(z_d, prev, dt: float, limit) -> tuple:
    """``z_d_dot`` estimate ``(z_d - prev) / dt``, clipped to ``+-limit`` per channel.

    Zero on the first step (``prev`` None) and for a constant reference.  The
    laws' feed-forward (module docstring, "Reference derivative"); the batch
    engine computes it with this same function.
    """
    if prev is None or prev == z_d:   # first step, or a constant reference
        return (0.0, 0.0, 0.0)
    out = [0.0, 0.0, 0.0]
    for i in (0, 1, 2):
        d = (z_d[i] - prev[i]) / dt
        out[i] = limit[i] if d > limit[i] else (-limit[i] if d < -limit[i] else d)
    return tuple(out)


def model_input(u, u_f) -> tuple:
    """Return the voltage the nominal model sees: ``u`` less the friction term ``u_f``.

    The nominal model (eq. 17) has no friction, and ``u_f`` (eq. 11) is there to
    cancel the friction the plant has, so what accelerates the model is
    ``u - u_f``.  The observer predicts with this; fed the whole ``u`` it would
    predict the acceleration of a frictionless robot pushed by the friction
    term (at a step of the reference several volts per wheel), and the law
    would act on that transient of its estimate instead of on the robot.
    """
    if u_f is None:
        return u
    if len(u) != 3:                     # N wheels
        return tuple(a - b for a, b in zip(u, u_f))
    return (u[0] - u_f[0], u[1] - u_f[1], u[2] - u_f[2])


def integrated_error(measured: bool, e, z_measured, z_d) -> tuple:
    """Return the error the integral sums: ``e`` (the estimate's) or the measurement's.

    ``measured`` is ``integral_error == "measurement"``; floats or (N,) arrays (the
    batch twin calls this same function).
    """
    if not measured:
        return e
    return (z_d[0] - z_measured[0], z_d[1] - z_measured[1], z_d[2] - z_measured[2])


class FrictionCompensation:
    """The nominal friction in volts, added to a law's output (eq. 11's ``u_f``).

    ``u_f = (f_s_hat / alpha_hat) atan(k_hat v)`` per wheel, on the rim speeds
    ``v = J_b z_d`` (``source`` "reference": what the reference asks for, no
    measurement noise) or ``v = J_b z_hat`` ("measured").  ``control_design.md``
    derives it and says why reference is the default choice.
    """

    def __init__(self, source: str, scale: float, k: float, jacobian):
        if source not in ("reference", "measured"):
            raise ValueError(f"friction compensation {source!r}: use reference or measured")
        self.source, self.scale, self.k = source, float(scale), float(k)
        self.J = tuple(tuple(float(x) for x in row) for row in jacobian)
        # three wheels: the unrolled form the compiled batch compiles too; N: its twin
        self._rim_volts = friction_compensation if len(self.J) == 3 else \
            friction_compensation_wheels

    def volts(self, z, z_d) -> tuple:
        """Return ``u_f`` [V] for the estimated twist ``z`` and the reference ``z_d``."""
        return self._rim_volts(self.J, z_d if self.source == "reference" else z,
                               self.scale, self.k)


def friction_compensation(J, v, scale: float, k: float) -> tuple:
    """Return eq. 11's ``u_f`` [V] on the rim speeds ``J v`` of the body twist ``v``.

    ``J``: the nominal ``J_b`` as nested tuples; ``scale`` [V], ``k`` [s/m] as
    :func:`twomr_control.robot.model.friction_volts`.  :class:`FrictionCompensation`
    calls it on floats, the numpy batch on arrays, and the compiled batch has
    numba compile it.
    """
    rim = (J[0][0] * v[0] + J[0][1] * v[1] + J[0][2] * v[2],
           J[1][0] * v[0] + J[1][1] * v[1] + J[1][2] * v[2],
           J[2][0] * v[0] + J[2][1] * v[1] + J[2][2] * v[2])
    return friction_volts(rim, scale, k)


def friction_compensation_wheels(J, v, scale: float, k: float) -> tuple:
    """:func:`friction_compensation` for N wheels (``J`` N x 3), in its order of operations."""
    rim = tuple(r[0] * v[0] + r[1] * v[1] + r[2] * v[2] for r in J)
    return friction_volts_wheels(rim, scale, k)


class BodyTwistController:
    """Nominal model, reference derivative, voltage limit: common to all laws."""

    def __init__(self, model: NominalModel, voltage_limit: float, max_reference_accel,
                 estimator=None, friction=None, integral_error: str = "estimate",
                 limiter=None):
        #: :class:`~twomr_control.laws.reference_limits.ReferenceLimiter`, or None (no limits)
        self.limiter = limiter if limiter is not None and limiter.enabled else None
        if integral_error not in ("estimate", "measurement", "pose"):
            raise ValueError(f"integral_error {integral_error!r}: use estimate, measurement "
                             "or pose")
        #: True: the integral sums the measured twist's error (``integral_error``)
        self.integrate_measured = integral_error == "measurement" and estimator is not None
        #: :class:`~twomr_control.laws.pose_integral.PoseIntegral`
        #: (``integral_error: pose``) or None
        self.pose_integral = PoseIntegral(getattr(estimator, "delay_steps", 0)) \
            if integral_error == "pose" else None
        if not voltage_limit > 0.0:
            raise ValueError(f"voltage_limit must be > 0 V, got {voltage_limit}")
        self.model = model
        self.a_mat = tuple(tuple(float(x) for x in row) for row in model.A_hat)
        self.estimator = estimator
        self.b_inv = tuple(tuple(float(x) for x in row) for row in model.B_hat_inv)
        #: N, the wheels the voltages drive (rows of ``B_hat_inv``)
        self.n_wheels = len(self.b_inv)
        # three wheels: the unrolled forms the compiled batch compiles too; N: their twins
        three = self.n_wheels == 3
        #: ``volts_of(b_inv, acc)``: body acceleration to the N voltages, the form for
        #: this wheel count (the numpy batch takes it from here too)
        self.volts_of = law.body_volts if three else law.wheel_volts
        #: ``add_volts(a, b)``: the sum of two voltage tuples, likewise
        self.add_volts = _add3 if three else law.wheel_sum
        self._clip = law.limit if three else law.limit_wheels
        self.voltage_limit = float(voltage_limit)
        self.max_reference_accel = tuple(float(a) for a in max_reference_accel)
        #: :class:`FrictionCompensation`, or None (the paper's laws)
        self.friction = friction
        self.reset()

    def reset(self) -> None:
        """Forget the integral, the previous reference and the twist estimate."""
        self.integral_e = [0.0, 0.0, 0.0]
        self.z_d_prev = None
        self.u_prev = None
        if self.estimator is not None:
            self.estimator.reset()
        if self.limiter is not None:
            self.limiter.reset()
        if getattr(self, "pose_integral", None) is not None:
            self.pose_integral.reset()

    def hold(self) -> None:
        """Say the robot got 0 V instead of an output (the node held).

        The estimator restarts from the next measurement, since it did not
        see what happened meanwhile; integral and gains are kept.  The limited
        reference goes back to rest, as the commands did.
        """
        self.u_prev = None
        if self.estimator is not None:
            self.estimator.reset()
        if self.limiter is not None:
            self.limiter.reset()
            self.z_d_prev = None
        if self.pose_integral is not None:
            self.pose_integral.hold()

    def _limited_reference(self, z_d, dt):
        """Return ``(z_d, state)``: the reference after the limits, and the limiter's new state.

        Without limits the request itself (and None); the caller commits the
        state with :meth:`_commit_reference` once the step cannot fail.
        """
        if self.limiter is None:
            return z_d, None
        state = self.limiter.next(z_d, dt)
        return state[0], state

    def _commit_reference(self, state) -> None:
        if state is not None:
            self.limiter.z, self.limiter.a = state

    def _estimate(self, z, dt) -> tuple:
        """``z_hat``: the estimator's twist, or ``z`` itself without one."""
        if self.estimator is None:
            return z
        return self.estimator.update(z, self.u_prev, dt)

    def carry_state_from(self, old, keep_gains: bool = True) -> None:
        """Take over ``old``'s state after a gain change (same kind of law).

        The integral of the error and the previous reference always carry
        over; the adaptive gains too (clamped to this law's limits) unless
        ``keep_gains`` is False, when they stay at this law's ``a_hat(0)``.
        """
        self.integral_e = list(old.integral_e)
        self.z_d_prev = old.z_d_prev
        self.u_prev = old.u_prev
        if self.limiter is not None and old.limiter is not None:
            self.limiter.z, self.limiter.a = old.limiter.z, old.limiter.a
        if self.estimator is not None and type(self.estimator) is type(old.estimator):
            self.estimator.copy_state(old.estimator)
        if self.pose_integral is not None and old.pose_integral is not None:
            self.pose_integral.copy_state(old.pose_integral)
        self._carry_law_state(old, keep_gains)

    def _carry_law_state(self, old, keep_gains: bool) -> None:
        """Take over the state only this kind of law has (``old`` is of the same kind)."""

    def switching_gain(self, out) -> tuple:
        """Return the switching gain ``out`` was computed with: a_hat, G, or zeros (PI)."""
        return (0.0, 0.0, 0.0)

    @staticmethod
    def _inputs(z, z_d, dt):
        """Return the inputs as float 3-tuples; ValueError (state untouched) if not finite."""
        if len(z) != 3 or len(z_d) != 3:
            raise ValueError(f"z and z_d must have 3 entries, got {len(z)} and {len(z_d)}")
        z0, z1, z2 = float(z[0]), float(z[1]), float(z[2])
        r0, r1, r2 = float(z_d[0]), float(z_d[1]), float(z_d[2])
        dt = float(dt)
        # x - x is 0.0 for every finite x and NaN for NaN and +-inf: one
        # expression instead of seven isfinite() calls on this hot path.
        if (z0 - z0) + (z1 - z1) + (z2 - z2) + (r0 - r0) + (r1 - r1) + (r2 - r2) != 0.0 \
                or not (dt - dt == 0.0 and dt > 0.0):
            raise ValueError(f"z, z_d must be finite and dt > 0 s, got z = {(z0, z1, z2)}, "
                             f"z_d = {(r0, r1, r2)}, dt = {dt}")
        return (z0, z1, z2), (r0, r1, r2), dt

    def _integrated_error(self, e, z_measured, z_d) -> tuple:
        return integrated_error(self.integrate_measured, e, z_measured, z_d)

    def _integral(self, pose):
        """Return ``(integral, pose)``: the integral term sigma uses, and the checked pose.

        ``integral_e`` (the error's integral) or, with ``integral_error: pose``,
        the pose error ``E`` (``pose`` checked; None otherwise).
        """
        if self.pose_integral is None:
            return self.integral_e, None
        pose = self.pose_integral.check(pose)
        return self.pose_integral.error(pose), pose

    def _commit_integral(self, ie, e, z_measured, z_d, dt, saturated, pose) -> None:
        """Advance the integral after a step: anti-windup, or the pose integral's rules."""
        if self.pose_integral is not None:
            self.pose_integral.advance(pose, ie, z_d, z_measured, dt, saturated)
            self.integral_e = list(ie)
        elif not saturated:
            ei = self._integrated_error(e, z_measured, z_d)
            self.integral_e = list(law.integral_step(ie, ei, dt))

    def _reference_derivative(self, z_d, dt) -> tuple:
        return reference_derivative(z_d, self.z_d_prev, dt, self.max_reference_accel)

    def _to_volts(self, acc) -> tuple:
        """``B_hat^-1 acc``: body acceleration [m/s^2, m/s^2, rad/s^2] to volts (N wheels)."""
        return self.volts_of(self.b_inv, acc)

    def _limit(self, u_raw: tuple) -> tuple:
        """Scale all N voltages by one factor so that max |u_i| <= limit.

        Returns ``(u, saturated, scale)`` (:func:`twomr_control.laws.law.limit`).
        Raises ValueError (before any state changes) if the law gave a
        non-finite voltage: finite but huge inputs (1e308) can overflow on the way.
        """
        if ((u_raw[0] - u_raw[0]) + (u_raw[1] - u_raw[1]) + (u_raw[2] - u_raw[2])
                if self.n_wheels == 3 else sum(x - x for x in u_raw)) != 0.0:
            raise ValueError(f"the control law overflowed to {u_raw} V; input refused")
        return self._clip(u_raw, self.voltage_limit)


def _add3(a, b) -> tuple:
    """Return ``a + b`` of three wheels' voltages [V] (:func:`~.law.wheel_sum` unrolled)."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])
