"""Body-twist controllers built from ``controller_node``'s parameters: AISMC, ISMC, PI.

Pure module.  :func:`make_controller` builds the law the parameters ask for:
:class:`~twomr_control.laws.sliding_mode.SlidingModeController` (ISMC, eq. 18; AISMC,
eqs. 19-20, with :class:`~twomr_control.laws.sliding_mode.AdaptiveGain`) or
:class:`~twomr_control.laws.pid.PidController`, on
:class:`~twomr_control.laws.controller_base.BodyTwistController`.  The laws'
arithmetic is :mod:`twomr_control.laws.law` (which the batch engines call too);
those modules hold each law's state and the rules around it.  Every
controller has explicit state that can be inspected and reset
(``integral_e``, ``a_hat``, ``z_d_prev``) and one method,
``update(z, z_d, dt, pose=None) -> ControlOutput``, that computes the wheel
voltages from the measured body twist ``z = [vx, vy, w]`` and the reference
``z_d`` held over the last control period ``dt`` [s] (``pose``, the measured
pose, is read only with ``integral_error: pose``:
:mod:`twomr_control.laws.pose_integral`).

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

* **Twist estimate.**  With an ``estimator`` (:mod:`twomr_control.laws.estimators`)
  the law acts on its estimate ``z_hat`` of the measured twist ``z``
  (low-pass, or an observer on the nominal model fed with the voltages this
  controller applied); ``e`` and ``sigma`` are then computed from ``z_hat``.

State update order: the output at step k uses the state from step k-1;
the state is advanced after the output (unless limited).  So
``integral_e[k] = sum_{j<k} e_j dt_j`` (forward Euler).
"""

from __future__ import annotations

from .controller_base import FrictionCompensation
from .estimators import make_estimator
from ..robot.kinematics import layout_jacobian
from ..robot.model import NominalModel, friction_scale
from .pid import PidController
from .reference_limits import ReferenceLimiter
from .sliding_mode import AdaptiveGain, SlidingModeController
from ..parameters.typed import typed

__all__ = ["event_dt", "make_controller", "make_friction_compensation",
           "make_reference_limiter"]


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
    scale = friction_scale(p.nominal_mass, p.nominal_gravity, p.nominal_mu_max,
                           len(p.nominal_wheel_angles)) / p.nominal_alpha
    return FrictionCompensation(p.friction_compensation, scale, p.nominal_k_friction,
                                layout_jacobian(p, "nominal_"))


def make_reference_limiter(p):
    """Return the reference limits of ``controller_node``'s parameters (None when all are 0)."""
    limiter = ReferenceLimiter(p.max_velocity, p.max_acceleration, p.max_deceleration,
                               p.max_jerk)
    return limiter if limiter.enabled else None


def make_controller(values):
    """Build the controller ``controller_node``'s parameters ask for.

    ``values``: a :class:`~twomr_control.parameters.typed.ControllerParams`, or a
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
