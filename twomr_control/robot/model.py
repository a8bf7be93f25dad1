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
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .kinematics import SQRT3_2, body_jacobian, jacobian, rotation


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
    J = jacobian(x[2], p.r_o) if _is_paper_layout(Jb, p.r_o) else Jb @ rotation(x[2]).T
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


def _is_paper_layout(Jb: np.ndarray, r_o: float) -> bool:
    return bool(np.array_equal(Jb, body_jacobian(r_o)))


def body_rhs_constants(p: RobotParams, disturbance: Disturbance | None = None):
    """Return ``(rhs, c)``: the scalar right-hand side for ``p``'s layout and its constants.

    ``rhs(c, t, x, u) -> tuple`` is :func:`rhs_paper` for the paper's layout,
    :func:`rhs_layout` for another of three wheels and :func:`rhs_wheels` for
    N != 3 wheels; ``c`` is the flat tuple of floats they read (masses, motor,
    friction, disturbance with one direction per wheel, then the 3 N entries
    of ``J_b``, which only :func:`rhs_layout` and :func:`rhs_wheels` read).
    Plain functions of plain floats, so that the optional compiled stepper
    (:mod:`twomr_sim.engine.jit`) compiles these very functions instead of a
    copy.  The constants come first (not python-control's last ``params``) so that
    ``functools.partial`` binds them at C speed.
    """
    Jb = p.body_jacobian()
    n_wheels = len(Jb)
    if disturbance is None:                 # no disturbance: n = 0
        dist = (0.0, 0.0, 0.0, 0.0, 0.0) + (0.0,) * n_wheels
    else:
        d = disturbance
        dist = (float(d.amplitude), float(d.omega), float(d.phase), float(d.t_start),
                float(d.t_end), *(float(v) for v in d.direction))
    base = (1.0 / p.mass, 1.0 / p.inertia, float(p.alpha), float(p.beta),
            float(p.k_friction), float(p.friction_scale), float(p.r_o),
            p.r_o / p.inertia, *dist)
    c = base + tuple(float(v) for row in Jb for v in row)
    if n_wheels != 3:
        if disturbance is not None and len(disturbance.direction) != n_wheels:
            raise ValueError(f"the disturbance has {len(disturbance.direction)} directions "
                             f"for {n_wheels} wheels")
        return rhs_wheels, c
    return (rhs_paper if _is_paper_layout(Jb, p.r_o) else rhs_layout), c


def make_body_rhs(p: RobotParams, disturbance: Disturbance | None = None):
    """Fast scalar version of :func:`body_dynamics` for the integrator.

    Returns ``f(t, x, u) -> tuple`` on plain float sequences: the function of
    :func:`body_rhs_constants` with its constants bound, because a 3-vector
    through numpy costs microseconds per operation, which would dominate a
    1 kHz simulation.  ``test_model`` checks both layouts' forms against
    :func:`body_dynamics` and :func:`world_dynamics`.
    """
    rhs, c = body_rhs_constants(p, disturbance)
    return functools.partial(rhs, c)


def disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """Return the wheel forces ``F - f`` [N] plus the disturbance ``n(t) d`` while it acts.

    ``n(t) = amp cos(om t + ph)`` [N] on ``t_on <= t < t_off`` [s] along the
    direction ``d = (d1, d2, d3)`` [-] (model.md section 2); 0 elsewhere.  On
    floats, for :func:`rhs_paper` and :func:`rhs_layout`; the numpy batch runs
    those with :func:`disturbance_forces_arrays`, its twin on per-run arrays.
    """
    if amp != 0.0 and t_on <= t < t_off:
        n = amp * math.cos(om * t + ph)
        return f1 + n * d1, f2 + n * d2, f3 + n * d3
    return f1, f2, f3


def disturbance_forces_arrays(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """:func:`disturbance_forces` over arrays of runs: each run's own window and amplitude.

    ``t`` [s] and the constants may be floats or (N,) arrays; where a run's
    disturbance does not act its forces are returned as they came.
    """
    on = (t_on <= t) & (t < t_off) & (amp != 0.0)
    if not np.any(on):
        return f1, f2, f3
    n = amp * np.cos(om * t + ph)
    return (np.where(on, f1 + n * d1, f1), np.where(on, f2 + n * d2, f2),
            np.where(on, f3 + n * d3, f3))


def no_disturbance(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3):
    """:func:`disturbance_forces` for a period no run's disturbance reaches: the forces."""
    return f1, f2, f3


def rhs_paper(c, t, x, u):
    """Body-form right-hand side for the paper's layout, on floats (model.md section 2).

    ``c`` from :func:`body_rhs_constants`.  The paper's ``J_b`` unrolled with
    its zeros left out: a quarter fewer operations than :func:`rhs_layout`.
    """
    inv_m, _inv_i, alpha, beta, k, fs, r_o, r_i, amp, om, ph, t_on, t_off, d1, d2, d3 = c[:16]
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    s3 = SQRT3_2
    rw = r_o * w
    v1 = vy + rw                          # v = J_b nu
    v2 = -s3 * vx - 0.5 * vy + rw
    v3 = s3 * vx - 0.5 * vy + rw
    f1 = alpha * u[0] - beta * v1 - fs * math.atan(k * v1)   # F - f
    f2 = alpha * u[1] - beta * v2 - fs * math.atan(k * v2)
    f3 = alpha * u[2] - beta * v3 - fs * math.atan(k * v3)
    f1, f2, f3 = disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3)
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy,            # q_dot = R3 nu
            si * vx + co * vy,
            w,
            s3 * (f3 - f2) * inv_m + w * vy,  # M^-1 J_b^T (...) + c(nu)
            (f1 - 0.5 * (f2 + f3)) * inv_m - w * vx,
            r_i * (f1 + f2 + f3))


def rhs_layout(c, t, x, u):
    """Body-form right-hand side for any wheel layout, on floats (model.md section 2).

    ``c`` from :func:`body_rhs_constants`, ending with ``J_b`` row by row.
    """
    (inv_m, inv_i, alpha, beta, k, fs, _r_o, _r_i, amp, om, ph, t_on, t_off, d1, d2, d3,
     a1, b1, c1, a2, b2, c2, a3, b3, c3) = c
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    v1 = a1 * vx + b1 * vy + c1 * w           # v = J_b nu
    v2 = a2 * vx + b2 * vy + c2 * w
    v3 = a3 * vx + b3 * vy + c3 * w
    f1 = alpha * u[0] - beta * v1 - fs * math.atan(k * v1)   # F - f
    f2 = alpha * u[1] - beta * v2 - fs * math.atan(k * v2)
    f3 = alpha * u[2] - beta * v3 - fs * math.atan(k * v3)
    f1, f2, f3 = disturbance_forces(f1, f2, f3, t, amp, om, ph, t_on, t_off, d1, d2, d3)
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy,                # q_dot = R3 nu
            si * vx + co * vy,
            w,
            (a1 * f1 + a2 * f2 + a3 * f3) * inv_m + w * vy,   # M^-1 J_b^T (...) + c(nu)
            (b1 * f1 + b2 * f2 + b3 * f3) * inv_m - w * vx,
            (c1 * f1 + c2 * f2 + c3 * f3) * inv_i)


def disturbance_push(t, amp, om, ph, t_on, t_off):
    """Return ``n(t) = amp cos(om t + ph)`` [N] on ``t_on <= t < t_off`` [s], else 0.

    The scalar of :func:`disturbance_forces` without the forces: :func:`rhs_wheels`
    multiplies it by each wheel's direction.  Floats; the numpy batch runs
    :func:`rhs_wheels` with :func:`disturbance_push_arrays`, its twin on arrays.
    """
    if amp != 0.0 and t_on <= t < t_off:
        return amp * math.cos(om * t + ph)
    return 0.0


def disturbance_push_arrays(t, amp, om, ph, t_on, t_off):
    """:func:`disturbance_push` over arrays of runs: each run's own window and amplitude."""
    on = (t_on <= t) & (t < t_off) & (amp != 0.0)
    return np.where(on, amp * np.cos(om * t + ph), 0.0)


def rhs_wheels(c, t, x, u):
    """Body-form right-hand side for any number N of wheels (model.md sections 2 and 8).

    ``c`` from :func:`body_rhs_constants`: 8 constants, the disturbance's 5
    and its N directions, then ``J_b`` row by row (3 N).  The same sums as
    :func:`rhs_layout`, over N wheels: ``M nu_dot = J_b^T (F - f + n) + m c(nu)``.
    Floats, or (N,) arrays of runs in the numpy batch (with numpy's atan, cos,
    sin and :func:`disturbance_push_arrays`).
    """
    inv_m, inv_i, alpha, beta, k, fs = c[0], c[1], c[2], c[3], c[4], c[5]
    n = (len(c) - 13) // 4
    d, jb = c[13:13 + n], c[13 + n:]
    th, vx, vy, w = x[2], x[3], x[4], x[5]
    push = disturbance_push(t, c[8], c[9], c[10], c[11], c[12])
    fx = fy = fw = 0.0
    for i in range(n):
        a, b, r = jb[3 * i], jb[3 * i + 1], jb[3 * i + 2]
        v = a * vx + b * vy + r * w                              # v = J_b nu
        f = alpha * u[i] - beta * v - fs * math.atan(k * v) + push * d[i]   # F - f + n
        fx, fy, fw = fx + a * f, fy + b * f, fw + r * f
    co, si = math.cos(th), math.sin(th)
    return (co * vx - si * vy, si * vx + co * vy, w,
            fx * inv_m + w * vy, fy * inv_m - w * vx, fw * inv_i)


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
