"""TWOMR kinematics, dynamics and the controller's nominal model.

Pure module: numpy and the standard library only.  It states the model of
``shared/design/model.md`` (sections 1-3), which is the paper's model
(Alakshendra et al. 2016, eqs. 1-13) written consistently.

Conventions
-----------
- World pose ``q = [x, y, theta]`` [m, m, rad]; body twist
  ``nu = [vx, vy, w]`` [m/s, m/s, rad/s] (forward, left, yaw rate; REP 103).
- Wheel order and drive directions are the paper's: wheel 1 at the body's +x
  axis driving along +y, wheels 2 and 3 at +120 deg and +240 deg.
- Plant state for simulation ``x = [x, y, theta, vx, vy, w]`` (body form) or
  ``[x, y, theta, x_dot, y_dot, theta_dot]`` (world form).
- Right-hand sides follow python-control's ``f(t, x, u, params)`` order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SQRT3_2 = math.sqrt(3.0) / 2.0


@dataclass(frozen=True)
class RobotParams:
    """Physical constants of the robot and its motors.

    No defaults here: the values (the paper's Sect. 4, and the published
    alpha, beta, k of ``model.md`` section 5) live in the parameter table,
    :data:`twomr_control.params.PLANT`; build one with
    :func:`twomr_sim.plant.robot_params` from validated ``plant_node`` values.
    """

    mass: float            #: m [kg]
    inertia: float         #: I, yaw moment of inertia [kg m^2]
    r_o: float             #: centre-to-wheel distance [m]
    mu_max: float          #: peak friction coefficient [-]
    gravity: float         #: g [m/s^2]
    alpha: float           #: motor force per volt [N/V] (eq. 7)
    beta: float            #: motor back-EMF damping [kg/s] (eq. 7)
    k_friction: float      #: atan sharpness k [s/m] (eq. 10)

    @property
    def friction_scale(self) -> float:
        """``(2 / (3 pi)) m g mu_max`` [N], the factor in front of atan (eq. 10)."""
        return 2.0 / (3.0 * math.pi) * self.mass * self.gravity * self.mu_max


@dataclass(frozen=True)
class Disturbance:
    """Matched disturbance ``n(t)`` in wheel-force units [N] (eq. 13).

    ``n_i(t) = amplitude * direction_i * cos(omega t + phase)`` for
    ``t_start <= t < t_end``, else 0.  The paper's ``n = 5 cos(t)`` on
    15 s <= t < 25 s is ``amplitude=5, direction=(1, 1, 1)``, the
    ``disturbance_*`` defaults of the parameter table (no defaults here:
    :func:`twomr_sim.plant.disturbance` builds one from ``plant_node`` values).
    """

    amplitude: float       #: [N]
    omega: float           #: [rad/s]
    phase: float           #: [rad]
    t_start: float         #: [s]
    t_end: float           #: [s]
    direction: tuple       #: per wheel [-]

    def __call__(self, t: float) -> tuple:
        """Disturbance force on the three wheels at time ``t`` [N]."""
        if self.amplitude == 0.0 or not (self.t_start <= t < self.t_end):
            return (0.0, 0.0, 0.0)
        s = self.amplitude * math.cos(self.omega * t + self.phase)
        d = self.direction
        return (s * d[0], s * d[1], s * d[2])


# --------------------------------------------------------------- kinematics

def rotation(theta: float) -> np.ndarray:
    """``R3(theta)``: body twist to world velocity, ``q_dot = R3 nu``."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def jacobian(theta: float, r_o: float) -> np.ndarray:
    """World Jacobian ``J(theta)``, wheel rim speeds ``v = J q_dot`` (eq. 4).

    The Williams et al. (2002) matrix; the extracted paper text lost its
    first minus sign (model.md section 1).
    """
    p3 = math.pi / 3.0
    return np.array([
        [-math.sin(theta), math.cos(theta), r_o],
        [-math.sin(p3 - theta), -math.cos(p3 - theta), r_o],
        [math.sin(p3 + theta), -math.cos(p3 + theta), r_o],
    ])


def body_jacobian(r_o: float) -> np.ndarray:
    """Constant body Jacobian ``J_b = J(theta) R3(theta)``, ``v = J_b nu``."""
    return np.array([
        [0.0, 1.0, r_o],
        [-SQRT3_2, -0.5, r_o],
        [SQRT3_2, -0.5, r_o],
    ])


def wheel_speeds(nu, r_o: float) -> np.ndarray:
    """Wheel rim speeds ``v = J_b nu`` [m/s] from the body twist."""
    return body_jacobian(r_o) @ np.asarray(nu, dtype=float)


def body_twist(v, r_o: float) -> np.ndarray:
    """Body twist ``nu = J_b^-1 v`` from the three rim speeds [m/s]."""
    return np.linalg.solve(body_jacobian(r_o), np.asarray(v, dtype=float))


# ------------------------------------------------------------------ forces

def friction(v, p: RobotParams) -> np.ndarray:
    """Wheel friction ``f_i = (2/(3 pi)) m g mu_max atan(k v_i)`` [N] (eq. 10)."""
    return p.friction_scale * np.arctan(p.k_friction * np.asarray(v, dtype=float))


def motor_force(u, v, p: RobotParams) -> np.ndarray:
    """DC motor force ``F_i = alpha u_i - beta v_i`` [N] (eq. 7)."""
    return p.alpha * np.asarray(u, dtype=float) - p.beta * np.asarray(v, dtype=float)


def friction_voltage(v, p: RobotParams) -> np.ndarray:
    """Friction expressed in volts, ``u_f = f / alpha`` [V] (eq. 11)."""
    return friction(v, p) / p.alpha


# ---------------------------------------------------------------- dynamics

def world_dynamics(t, x, u, p: RobotParams, n=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World-form right-hand side (eqs. 8-9): ``diag(m, m, I) q_ddot = J^T (F - f + n)``.

    ``x = [x, y, theta, x_dot, y_dot, theta_dot]``; ``u`` wheel voltages [V];
    ``n`` disturbance force per wheel [N].  Returns ``x_dot``.
    """
    x = np.asarray(x, dtype=float)
    q_dot = x[3:]
    J = jacobian(x[2], p.r_o)
    v = J @ q_dot
    wrench = J.T @ (motor_force(u, v, p) - friction(v, p) + np.asarray(n, float))
    q_ddot = wrench / np.array([p.mass, p.mass, p.inertia])
    return np.concatenate([q_dot, q_ddot])


def body_dynamics(t, x, u, p: RobotParams, n=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Body-form right-hand side (model.md section 2).

    ``M nu_dot = J_b^T (alpha u - beta J_b nu - f(J_b nu) + n) + m w [vy, -vx, 0]``,
    ``q_dot = R3(theta) nu``, with ``x = [x, y, theta, vx, vy, w]``.
    """
    x = np.asarray(x, dtype=float)
    nu = x[3:]
    Jb = body_jacobian(p.r_o)
    v = Jb @ nu
    wrench = Jb.T @ (motor_force(u, v, p) - friction(v, p) + np.asarray(n, float))
    nu_dot = wrench / np.array([p.mass, p.mass, p.inertia]) + transport(nu)
    return np.concatenate([rotation(x[2]) @ nu, nu_dot])


def make_body_rhs(p: RobotParams, disturbance: Disturbance | None = None):
    """Fast scalar version of :func:`body_dynamics` for the integrator.

    Returns ``f(t, x, u) -> tuple`` on plain float sequences; constants and
    the disturbance are bound once here because a 3-vector through numpy
    costs microseconds per operation, which would dominate a 1 kHz
    simulation.  ``test_model`` checks it against :func:`body_dynamics` and
    :func:`world_dynamics`.
    """
    inv_m, r_i, r_o = 1.0 / p.mass, p.r_o / p.inertia, p.r_o
    alpha, beta, k, fs = p.alpha, p.beta, p.k_friction, p.friction_scale
    if disturbance is None:                 # no disturbance: n = 0
        amp, om, ph, t_on, t_off, d1, d2, d3 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    else:
        d = disturbance
        amp, om, ph, t_on, t_off = d.amplitude, d.omega, d.phase, d.t_start, d.t_end
        d1, d2, d3 = (float(c) for c in d.direction)
    atan, cos, sin = math.atan, math.cos, math.sin
    s3 = SQRT3_2

    def rhs(t, x, u):
        th, vx, vy, w = x[2], x[3], x[4], x[5]
        rw = r_o * w
        v1 = vy + rw                          # v = J_b nu
        v2 = -s3 * vx - 0.5 * vy + rw
        v3 = s3 * vx - 0.5 * vy + rw
        f1 = alpha * u[0] - beta * v1 - fs * atan(k * v1)   # F - f
        f2 = alpha * u[1] - beta * v2 - fs * atan(k * v2)
        f3 = alpha * u[2] - beta * v3 - fs * atan(k * v3)
        if amp != 0.0 and t_on <= t < t_off:  # + n(t)
            n = amp * cos(om * t + ph)
            f1 += n * d1
            f2 += n * d2
            f3 += n * d3
        c, s = cos(th), sin(th)
        return (c * vx - s * vy,              # q_dot = R3 nu
                s * vx + c * vy,
                w,
                s3 * (f3 - f2) * inv_m + w * vy,  # M^-1 J_b^T (...) + c(nu)
                (f1 - 0.5 * (f2 + f3)) * inv_m - w * vx,
                r_i * (f1 + f2 + f3))

    return rhs


# ----------------------------------------------------------- nominal model

def transport(nu) -> np.ndarray:
    """Rotating-frame term ``c(nu) = w [vy, -vx, 0]`` [m/s^2, m/s^2, rad/s^2]."""
    return np.array([nu[2] * nu[1], -nu[2] * nu[0], 0.0])


@dataclass(frozen=True)
class NominalModel:
    """``nu_dot = A_hat nu + c(nu) + B_hat (u - u_f + xi)`` (model.md section 3).

    Attributes are numpy arrays: ``A_hat`` [1/s] (diagonal), ``B_hat``
    [(m/s^2)/V; row 3 in (rad/s^2)/V] and its inverse ``B_hat_inv``.
    """

    A_hat: np.ndarray
    B_hat: np.ndarray
    B_hat_inv: np.ndarray

    @classmethod
    def from_constants(cls, mass: float, inertia: float, r_o: float, alpha: float,
                       beta: float) -> "NominalModel":
        """Build the model from its five constants [kg, kg m^2, m, N/V, kg/s] (no friction)."""
        Jb = body_jacobian(r_o)
        M = np.diag([mass, mass, inertia])
        M_inv = np.diag([1.0 / mass, 1.0 / mass, 1.0 / inertia])
        A_hat = -beta * M_inv @ Jb.T @ Jb
        B_hat = alpha * M_inv @ Jb.T
        B_hat_inv = np.linalg.inv(Jb.T) @ M / alpha
        return cls(A_hat=A_hat, B_hat=B_hat, B_hat_inv=B_hat_inv)

    @classmethod
    def from_params(cls, p: RobotParams) -> "NominalModel":
        """Build the model a controller that knows the robot ``p`` exactly would use."""
        return cls.from_constants(p.mass, p.inertia, p.r_o, p.alpha, p.beta)
