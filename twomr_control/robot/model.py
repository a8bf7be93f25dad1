"""TWOMR dynamics and the controller's nominal model, on the kinematics of :mod:`.kinematics`.

Pure module: numpy and the standard library only.  It states the model of
``twomr_msgs_docs/model.md`` (sections 1-3), which is the paper's model
(Alakshendra et al. 2016, eqs. 1-13) written consistently.

Conventions
-----------
- World pose ``q = [x, y, theta]`` [m, m, rad]; body twist
  ``nu = [vx, vy, w]`` [m/s, m/s, rad/s] (forward, left, yaw rate; REP 103).
- Wheel order and drive directions default to the paper's: wheel 1 at the
  body's +x axis driving along +y, wheels 2 and 3 at +2 pi/3 and +4 pi/3 rad.
  Any other layout is a :func:`~twomr_control.robot.kinematics.body_jacobian` with each
  wheel's angle, distance and drive sign (:class:`RobotParams` carries them).
- Plant state for simulation ``x = [x, y, theta, vx, vy, w]`` (body form) or
  ``[x, y, theta, x_dot, y_dot, theta_dot]`` (world form).
- Right-hand sides follow python-control's ``f(t, x, u, params)`` order.
  Their fast scalar forms, which the integrator and every batch engine run,
  are in :mod:`.rhs`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kinematics import body_jacobian, jacobian, rotation

__all__ = ["Disturbance", "NominalModel", "RobotParams", "body_dynamics", "friction",
           "friction_rate", "friction_scale", "friction_voltage", "friction_volts",
           "friction_volts_wheels", "motor_force", "stable_step", "step_limit", "transport",
           "world_dynamics"]


@dataclass(frozen=True)
class RobotParams:
    """Physical constants of the robot and its motors.

    No defaults here: the values (the paper's Sect. 4, and the published
    alpha, beta, k of ``model.md`` section 5) live in the parameter table,
    :data:`twomr_control.parameters.table.PLANT`; build one with
    :func:`twomr_sim.engine.plant.robot_params` from validated ``plant_node`` values.
    """

    mass: float            #: m [kg]
    inertia: float         #: I, yaw moment of inertia [kg m^2]
    r_o: float             #: centre-to-wheel distance [m]
    mu_max: float          #: peak friction coefficient [-]
    gravity: float         #: g [m/s^2]
    alpha: float           #: motor force per volt [N/V] (eq. 7)
    beta: float            #: motor back-EMF damping [kg/s] (eq. 7)
    k_friction: float      #: atan sharpness k [s/m] (eq. 10)
    wheel_angles: tuple    #: angular position of each wheel in the body frame [rad]
    wheel_distances: tuple  #: centre-to-wheel distance per wheel, 0 = r_o [m]
    wheel_signs: tuple     #: +1 if a positive voltage drives the wheel counter-clockwise [-]

    def body_jacobian(self) -> np.ndarray:
        """Return this robot's ``J_b`` (:func:`body_jacobian` of its wheel layout)."""
        return body_jacobian(self.r_o, self.wheel_angles, self.wheel_distances,
                             self.wheel_signs)

    def has_paper_layout(self) -> bool:
        """Return True when ``J_b`` is exactly the paper's (wheels at 0, 2 pi/3, 4 pi/3)."""
        return bool(np.array_equal(self.body_jacobian(), body_jacobian(self.r_o)))

    @property
    def friction_scale(self) -> float:
        """``(2 / (N pi)) m g mu_max`` [N], the factor in front of atan (eq. 10; N = 3: paper)."""
        return friction_scale(self.mass, self.gravity, self.mu_max, len(self.wheel_angles))


@dataclass(frozen=True)
class Disturbance:
    """Matched disturbance ``n(t)`` in wheel-force units [N] (eq. 13).

    ``n_i(t) = amplitude * direction_i * cos(omega t + phase)`` for
    ``t_start <= t < t_end``, else 0.  The paper's ``n = 5 cos(t)`` on
    15 s <= t < 25 s is ``amplitude=5, direction=(1, 1, 1)``, the
    ``disturbance_*`` defaults of the parameter table (no defaults here:
    :func:`twomr_sim.engine.plant.disturbance` builds one from ``plant_node`` values).
    """

    amplitude: float       #: [N]
    omega: float           #: [rad/s]
    phase: float           #: [rad]
    t_start: float         #: [s]
    t_end: float           #: [s]
    direction: tuple       #: per wheel [-]

    def __call__(self, t: float) -> tuple:
        """Disturbance force on each wheel at time ``t`` [N] (one per entry of ``direction``)."""
        if self.amplitude == 0.0 or not (self.t_start <= t < self.t_end):
            return (0.0,) * len(self.direction)
        s = self.amplitude * math.cos(self.omega * t + self.phase)
        return tuple(s * d for d in self.direction)


# ------------------------------------------------------------------ forces

def friction_scale(mass, gravity, mu_max, wheels: int = 3):
    """``f_s = (2 / (3 pi)) m g mu_max`` [N], the friction law's factor (eq. 10).

    ``(2 / pi) atan`` tends to 1 at speed, so the peak friction of a wheel is
    ``mu_max`` times its load ``m g / 3``; a base of N wheels on level ground
    loads each with ``m g / N``, so ``f_s = (2 / (N pi)) m g mu_max`` (model.md
    section 8).  Works on floats and on numpy arrays alike (the batch passes
    one per run).
    """
    return 2.0 / (float(wheels) * math.pi) * mass * gravity * mu_max


def friction(v, p: RobotParams) -> np.ndarray:
    """Wheel friction ``f_i = (2/(3 pi)) m g mu_max atan(k v_i)`` [N] (eq. 10)."""
    return p.friction_scale * np.arctan(p.k_friction * np.asarray(v, dtype=float))


def motor_force(u, v, p: RobotParams) -> np.ndarray:
    """DC motor force ``F_i = alpha u_i - beta v_i`` [N] (eq. 7)."""
    return p.alpha * np.asarray(u, dtype=float) - p.beta * np.asarray(v, dtype=float)


def friction_voltage(v, p: RobotParams) -> np.ndarray:
    """Friction expressed in volts, ``u_f = f / alpha`` [V] (eq. 11)."""
    return friction(v, p) / p.alpha


def friction_volts(v, scale: float, k: float) -> tuple:
    """Return the friction law in volts on three rim speeds, ``scale * atan(k v_i)`` [V] (eq. 11).

    ``scale = f_s / alpha`` [V] (:func:`friction_scale` over alpha), ``k`` [s/m].
    ``v``: three floats (a law's step: ``math.atan``) or three arrays (the batch
    on measured speeds: ``np.arctan``); the compiled batch has numba compile
    this function with ``_atan`` its scalar ``math.atan``.
    """
    return (scale * _atan(k * v[0]), scale * _atan(k * v[1]), scale * _atan(k * v[2]))


def friction_volts_wheels(v, scale: float, k: float) -> tuple:
    """:func:`friction_volts` on the rim speeds of any number of wheels (the same numbers)."""
    return tuple(scale * _atan(k * vi) for vi in v)


def _atan(x):
    """Return ``math.atan(x)`` for a float, ``np.arctan(x)`` for an array."""
    return math.atan(x) if isinstance(x, float) else np.arctan(x)


#: Largest ``|lambda h|`` on the negative real axis for which classical RK4 is
#: stable, less a margin (the exact bound is 2.785) [-].
RK4_STABLE_REAL = 2.7


def friction_rate(mass, inertia, jacobian, scale, k, beta=0.0):
    """Fastest decay rate of the wheel speeds at rest [1/s] (eqs. 7, 9, 10).

    Near ``v = 0`` friction and back-EMF act as a damper of slope
    ``f_s k + beta`` [N s/m] on every wheel, and the rim speeds ``v = J_b nu``
    then obey ``v_dot = -(f_s k + beta) J_b M^-1 J_b^T v``: the rate is that
    slope times the largest eigenvalue of ``J_b M^-1 J_b^T``
    (``M = diag(m, m, I)``).  About 2.6e3 1/s for the paper's robot; it grows
    with mu_max and k and as the inertia shrinks.  ``mass``, ``inertia``,
    ``scale`` (:func:`friction_scale`) and ``k`` may be (N,) arrays (one per
    run); the result then is too.
    """
    J = np.asarray(jacobian, dtype=float)
    m, i = np.broadcast_arrays(np.asarray(mass, float), np.asarray(inertia, float))
    m_inv = np.zeros(m.shape + (3, 3))
    m_inv[..., 0, 0] = m_inv[..., 1, 1] = 1.0 / m
    m_inv[..., 2, 2] = 1.0 / i
    top = np.linalg.eigvalsh(J @ m_inv @ J.T)[..., -1]
    rate = (np.asarray(scale, float) * np.asarray(k, float) + beta) * top
    return float(rate) if np.ndim(rate) == 0 else rate


def stable_step(p: RobotParams) -> float:
    """Longest RK4 step [s] at which the friction at rest is integrated stably.

    ``RK4_STABLE_REAL / friction_rate``: 1.03 ms for the paper's robot, so its
    1 ms step stands; a robot with twice the friction and less inertia needs
    0.28 ms, and with a longer step RK4 turns the stuck wheels' friction into a
    numerical oscillation that moves the robot (its heading drifts by tens of
    mrad over the U-turn).  The plant and the batch shorten ``integration_step``
    to this when it is longer.
    """
    return step_limit(friction_rate(p.mass, p.inertia, p.body_jacobian(),
                                    p.friction_scale, p.k_friction, p.beta))


def step_limit(rate: float) -> float:
    """``RK4_STABLE_REAL / rate`` [s] for a decay rate [1/s]; no limit (inf) at rate 0."""
    return RK4_STABLE_REAL / rate if rate > 0.0 else math.inf


# ---------------------------------------------------------------- dynamics

def world_dynamics(t, x, u, p: RobotParams, n=(0.0, 0.0, 0.0)) -> np.ndarray:
    """World-form right-hand side (eqs. 8-9): ``diag(m, m, I) q_ddot = J^T (F - f + n)``.

    ``x = [x, y, theta, x_dot, y_dot, theta_dot]``; ``u`` wheel voltages [V];
    ``n`` disturbance force per wheel [N].  Returns ``x_dot``.
    """
    x = np.asarray(x, dtype=float)
    q_dot = x[3:]
    Jb = p.body_jacobian()
    # the paper's layout through the paper's (Williams) matrix, so that the test
    # of this form against body_dynamics compares two independent statements
    J = jacobian(x[2], p.r_o) if p.has_paper_layout() else Jb @ rotation(x[2]).T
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
    Jb = p.body_jacobian()
    v = Jb @ nu
    wrench = Jb.T @ (motor_force(u, v, p) - friction(v, p) + np.asarray(n, float))
    nu_dot = wrench / np.array([p.mass, p.mass, p.inertia]) + transport(nu)
    return np.concatenate([rotation(x[2]) @ nu, nu_dot])


# ----------------------------------------------------------- nominal model

def transport(nu) -> np.ndarray:
    """Rotating-frame term ``c(nu) = w [vy, -vx, 0]`` [m/s^2, m/s^2, rad/s^2]."""
    return np.array([nu[2] * nu[1], -nu[2] * nu[0], 0.0])


@dataclass(frozen=True)
class NominalModel:
    """``nu_dot = A_hat nu + c(nu) + B_hat (u - u_f + xi)`` (model.md section 3).

    Attributes are numpy arrays: ``A_hat`` [1/s] (diagonal for the paper's
    layout; a layout with unequal distances or angles couples the channels), ``B_hat``
    (3 x N for N wheels) [(m/s^2)/V; row 3 in (rad/s^2)/V] and its inverse
    ``B_hat_inv`` (N x 3): for three wheels ``B_hat^-1``, for more the
    Moore-Penrose right inverse ``B_hat^T (B_hat B_hat^T)^-1 = J_b (J_b^T J_b)^-1
    M / alpha``, the voltages of least norm that give a body acceleration.
    """

    A_hat: np.ndarray
    B_hat: np.ndarray
    B_hat_inv: np.ndarray

    @classmethod
    def from_controller(cls, p) -> "NominalModel":
        """Build the model from ``controller_node``'s ``nominal_*`` (a ControllerParams)."""
        return cls.from_constants(
            p.nominal_mass, p.nominal_inertia, p.nominal_r_o, p.nominal_alpha, p.nominal_beta,
            angles=p.nominal_wheel_angles, distances=p.nominal_wheel_distances,
            signs=p.nominal_wheel_signs)

    @classmethod
    def from_constants(cls, mass: float, inertia: float, r_o: float, alpha: float,
                       beta: float, **layout) -> "NominalModel":
        """Build the model from its five constants [kg, kg m^2, m, N/V, kg/s] (no friction).

        ``layout``: ``angles``, ``distances``, ``signs`` of :func:`body_jacobian`
        (default: the paper's).
        """
        Jb = body_jacobian(r_o, **layout)
        if np.linalg.matrix_rank(Jb, tol=1e-9 * max(1.0, r_o)) < 3:
            raise ValueError(f"the wheel layout is singular: its {len(Jb)} drive directions "
                             f"cannot produce every body twist (J_b = {Jb.tolist()})")
        M = np.diag([mass, mass, inertia])
        M_inv = np.diag([1.0 / mass, 1.0 / mass, 1.0 / inertia])
        A_hat = -beta * M_inv @ Jb.T @ Jb
        # entries that cancel exactly on paper (the paper's layout gives a diagonal
        # A_hat) come out of the matrix product as 1e-18-sized rounding: make them
        # the zeros they are
        A_hat[np.abs(A_hat) < 1e-12 * np.max(np.abs(A_hat))] = 0.0
        B_hat = alpha * M_inv @ Jb.T
        if len(Jb) == 3:
            B_hat_inv = np.linalg.inv(Jb.T) @ M / alpha
        else:   # the right inverse of least norm: B_hat B_hat_inv = I (model.md section 8)
            B_hat_inv = Jb @ np.linalg.solve(Jb.T @ Jb, M) / alpha
        return cls(A_hat=A_hat, B_hat=B_hat, B_hat_inv=B_hat_inv)

    @classmethod
    def from_params(cls, p: RobotParams) -> "NominalModel":
        """Build the model a controller that knows the robot ``p`` exactly would use."""
        return cls.from_constants(p.mass, p.inertia, p.r_o, p.alpha, p.beta,
                                  angles=p.wheel_angles, distances=p.wheel_distances,
                                  signs=p.wheel_signs)
