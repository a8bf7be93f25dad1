"""Body-twist controllers: ISMC (eq. 18), AISMC (eqs. 19-20) and a PI(D) baseline.

Pure module (numpy only through :mod:`twomr_control.model`).  The laws'
arithmetic is :mod:`twomr_control.law` (which the batch engines call too);
this module holds each law's state and rules around it.  Every
controller has explicit state that can be inspected and reset
(``integral_e``, ``a_hat``, ``z_d_prev``) and one method,
``update(z, z_d, dt, pose=None) -> ControlOutput``, that computes the wheel
voltages from the measured body twist ``z = [vx, vy, w]`` and the reference
``z_d`` held over the last control period ``dt`` [s] (``pose``, the measured
pose, is read only with ``integral_error: pose``:
:mod:`twomr_control.pose_integral`).

Shared practical rules (model.md section 4, "what the paper leaves open"):

* **Voltage limit.**  If any ``|u_i|`` exceeds ``voltage_limit`` all three are
  scaled by one common factor, so the direction of the commanded wheel
  force (hence of motion) is kept.
* **Anti-windup.**  While the output is limited, neither the integral of the
  error nor the adaptive gains are updated (conditional integration).
* **Reference derivative.**  ``z_d_dot`` is estimated as
  ``(z_d[k] - z_d[k-1]) / dt`` clipped to ``max_reference_accel``.  On an
  acceleration-limited reference this recovers the ramp slope exactly; at a
  reference *step* the true derivative is an impulse, which no motor can
  follow, so its feed-forward is bounded by the clip (at most
  ``B_hat^-1 max_reference_accel`` for one period) and the rest of the step
  enters through the error ``e`` and the sliding variable, where the
  boundary layer keeps the voltage bounded and smooth.

* **Twist estimate.**  With an ``estimator`` (:mod:`twomr_control.estimators`)
  the law acts on its estimate ``z_hat`` of the measured twist ``z``
  (low-pass, or an observer on the nominal model fed with the voltages this
  controller applied); ``e`` and ``sigma`` are then computed from ``z_hat``.

State update order: the output at step k uses the state from step k-1;
the state is advanced after the output (unless limited).  So
``integral_e[k] = sum_{j<k} e_j dt_j`` (forward Euler).
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

from . import law
from .estimators import make_estimator
from .model import NominalModel, friction_scale, friction_volts
from .kinematics import layout_jacobian
from .pose_integral import PoseIntegral
from .reference_limits import ReferenceLimiter
from .typed_params import typed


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


def _check_vec(name: str, v) -> tuple:
    """``v`` as a tuple of 3 finite floats, or ValueError naming ``name``."""
    if len(v) != 3:
        raise ValueError(f"{name} must have 3 entries, got {len(v)}")
    a, b, c = float(v[0]), float(v[1]), float(v[2])
    if not (_isfinite(a) and _isfinite(b) and _isfinite(c)):
        raise ValueError(f"{name} must be finite, got {(a, b, c)}")
    return (a, b, c)


def switching_function(kind: str):
    """Return ``psi(s)`` for ``kind`` in ``sat``, ``tanh``, ``sign`` (eq. 18).

    ``sat`` and ``tanh`` take ``s = sigma / delta``; ``sign`` ignores delta's
    scale (``sign(sigma / delta) = sign(sigma)``) and chatters in discrete time.
    :func:`twomr_control.law.switching` is the formula.
    """
    if kind not in law.SWITCHING:
        raise ValueError(f"unknown switching function {kind!r}: use sat, tanh or sign")
    return functools.partial(law.switching, law.SWITCHING[kind])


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

    def volts(self, z, z_d) -> tuple:
        """Return ``u_f`` [V] for the estimated twist ``z`` and the reference ``z_d``."""
        v, J = (z_d if self.source == "reference" else z), self.J
        rim = (J[0][0] * v[0] + J[0][1] * v[1] + J[0][2] * v[2],
               J[1][0] * v[0] + J[1][1] * v[1] + J[1][2] * v[2],
               J[2][0] * v[0] + J[2][1] * v[1] + J[2][2] * v[2])
        return friction_volts(rim, self.scale, self.k)


class _BodyTwistController:
    """Nominal model, reference derivative, voltage limit: common to all laws."""

    def __init__(self, model: NominalModel, voltage_limit: float, max_reference_accel,
                 estimator=None, friction=None, integral_error: str = "estimate",
                 limiter=None):
        #: :class:`~twomr_control.reference_limits.ReferenceLimiter`, or None (no limits)
        self.limiter = limiter if limiter is not None and limiter.enabled else None
        if integral_error not in ("estimate", "measurement", "pose"):
            raise ValueError(f"integral_error {integral_error!r}: use estimate, measurement "
                             "or pose")
        #: True: the integral sums the measured twist's error (``integral_error``)
        self.integrate_measured = integral_error == "measurement" and estimator is not None
        #: :class:`~twomr_control.pose_integral.PoseIntegral` (``integral_error: pose``) or None
        self.pose_integral = PoseIntegral(getattr(estimator, "delay_steps", 0)) \
            if integral_error == "pose" else None
        if not voltage_limit > 0.0:
            raise ValueError(f"voltage_limit must be > 0 V, got {voltage_limit}")
        self.model = model
        self.a_mat = tuple(tuple(float(x) for x in row) for row in model.A_hat)
        self.estimator = estimator
        self.b_inv = tuple(tuple(float(x) for x in row) for row in model.B_hat_inv)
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
        """``B_hat^-1 acc``: body acceleration [m/s^2, m/s^2, rad/s^2] to volts."""
        return law.body_volts(self.b_inv, acc)

    def _limit(self, u_raw: tuple) -> tuple:
        """Scale all three voltages by one factor so that max |u_i| <= limit.

        Returns ``(u, saturated, scale)`` (:func:`twomr_control.law.limit`).
        Raises ValueError (before any state changes) if the law gave a
        non-finite voltage: finite but huge inputs (1e308) can overflow on the way.
        """
        if (u_raw[0] - u_raw[0]) + (u_raw[1] - u_raw[1]) + (u_raw[2] - u_raw[2]) != 0.0:
            raise ValueError(f"the control law overflowed to {u_raw} V; input refused")
        return law.limit(u_raw, self.voltage_limit)


class SlidingModeController(_BodyTwistController):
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
    estimator : None (use ``z`` as measured) or a :mod:`twomr_control.estimators` object
    friction : None or a :class:`FrictionCompensation` (eq. 11's ``u_f``)
    integral_error : 'estimate' (the paper's), 'measurement': the integral in sigma
        sums ``z_d - z`` of the measured twist instead of the estimate's, or 'pose':
        the pose error against the reference path takes its place
        (:mod:`twomr_control.pose_integral`; needs friction or disturbance compensation)
    disturbance_compensation : subtract the observer's ``d_hat`` in the equivalent
        control, ``u_eq = B_hat^-1 [... - d_hat]`` (needs the observer)

    """

    def __init__(self, model: NominalModel, rho, delta, gain, switching, adaptive,
                 voltage_limit, max_reference_accel, estimator=None, friction=None,
                 integral_error: str = "estimate", disturbance_compensation: bool = False,
                 limiter=None):
        self.rho = _check_vec("rho", rho)
        self.delta = _check_vec("delta", delta)
        if min(self.rho) <= 0.0 or min(self.delta) <= 0.0:
            raise ValueError(f"rho and delta must be > 0, got {self.rho}, {self.delta}")
        self.gain0 = _check_vec("gain", gain)
        self.switching = switching
        self.psi = switching_function(switching)
        #: the switching function's code in :data:`twomr_control.law.SWITCHING`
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
            u_eq = (u_eq[0] + uf[0], u_eq[1] + uf[1], u_eq[2] + uf[2])
        u_sw = self._to_volts(acc_sw)
        u, saturated, scale = self._limit(
            (u_eq[0] + u_sw[0], u_eq[1] + u_sw[1], u_eq[2] + u_sw[2]))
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
        self.rate = _check_vec("adaptation_rate", rate)
        self.dead_zone = _check_vec("adaptation_dead_zone", dead_zone)
        self.a_min = _check_vec("a_min", a_min)
        self.a_max = _check_vec("a_max", a_max)
        if any(lo > hi for lo, hi in zip(self.a_min, self.a_max)):
            raise ValueError(f"a_min {self.a_min} must be <= a_max {self.a_max}")
        self.leakage = _check_vec("adaptation_leakage", leakage)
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


class PidController(_BodyTwistController):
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
        self.kp = _check_vec("pid_kp", kp)
        self.ki = _check_vec("pid_ki", ki)
        self.kd = _check_vec("pid_kd", kd)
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
            u_in = (uf[0] + u_fb[0], uf[1] + u_fb[1], uf[2] + u_fb[2])
        u, saturated, scale = self._limit(u_in)
        self._commit_integral(ie, e, z_measured, z_d, dt, saturated, pose)
        self.z_d_prev, self.z_prev, self.u_prev = z_d, z, model_input(u, uf)
        self._commit_reference(ref_state)
        return ControlOutput(u, e, None, None, uf or (0.0, 0.0, 0.0), u_fb, z_d_dot,
                             saturated, scale, z, z_d)


def event_dt(t_ns: int, last_t_ns: int | None, resuming: bool, control_period: float) -> float:
    """``dt`` [s] of an event-driven step at odometry stamp ``t_ns`` [ns].

    The difference to the previous step's stamp; ``control_period`` for the
    first step and for the first step after holding 0 V (the time spent
    holding is not integrated).  The controller node and ``twomr rerun``
    both use this, so a rerun of a bag repeats the node's arithmetic.
    """
    if last_t_ns is None or resuming or t_ns <= last_t_ns:
        return control_period
    return (t_ns - last_t_ns) / 1e9


def make_friction_compensation(p):
    """Eq. 11's ``u_f`` from ``controller_node``'s parameters, or None when it is off."""
    if p.friction_compensation == "none":
        return None
    scale = friction_scale(p.nominal_mass, p.nominal_gravity, p.nominal_mu_max) / \
        p.nominal_alpha
    return FrictionCompensation(p.friction_compensation, scale, p.nominal_k_friction,
                                layout_jacobian(p, "nominal_"))


def make_reference_limiter(p):
    """Return the reference limits of ``controller_node``'s parameters (None when all are 0)."""
    limiter = ReferenceLimiter(p.max_velocity, p.max_acceleration, p.max_deceleration,
                               p.max_jerk)
    return limiter if limiter.enabled else None


def make_controller(values):
    """Build the controller ``controller_node``'s parameters ask for.

    ``values``: a :class:`~twomr_control.typed_params.ControllerParams`, or a
    validated parameter dict (turned into one first).
    """
    p = typed("controller_node", values)
    model = NominalModel.from_controller(p)
    estimator = make_estimator(p.twist_filter, model, p.twist_filter_bandwidth,
                               p.twist_delay_steps)
    common = dict(voltage_limit=p.voltage_limit,
                  max_reference_accel=p.max_reference_accel, estimator=estimator,
                  friction=make_friction_compensation(p), integral_error=p.integral_error,
                  limiter=make_reference_limiter(p))
    smc = dict(common, disturbance_compensation=p.disturbance_compensation == "observer")
    kind = p.controller
    if kind == "pid":
        return PidController(model, p.pid_kp, p.pid_ki, p.pid_kd,
                             **common)
    if kind == "ismc":
        return SlidingModeController(model, p.rho, p.delta,
                                     p.ismc_gain, p.switching, None, **smc)
    if kind == "aismc":
        law = AdaptiveGain(p.adaptation_rate, p.adaptation_dead_zone,
                           p.a_min, p.a_max, p.adaptation_law,
                           p.adaptation_leakage)
        return SlidingModeController(model, p.rho, p.delta,
                                     p.a_hat_initial, p.switching, law,
                                     **smc)
    raise ValueError(f"unknown controller {kind!r}: use aismc, ismc or pid")
