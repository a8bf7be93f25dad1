"""The simulated TWOMR plant: true dynamics, zero-order hold, sensors and motor driver.

Pure module (standard library, numpy, :mod:`twomr_control.robot.model` and ``.rhs``).  Used
as it is by the offline simulator and by ``plant_node``, so both integrate
the same way.

What a real base adds to the paper's perfect sensor, each off by default
(model.md section 7; typical values in ``twomr_msgs_docs/real_base.md``):

* wheel encoders: the twist is computed from count differences over each
  period, ``v_i = dN_i * 2 pi r_w / (N_rev * gear_ratio * T)``,
  ``nu = J_b^-1 v`` (least squares for N > 3 wheels; quantized, as a real driver's);
* Gaussian noise on twist and pose;
* a measurement delay of whole periods;
* the motor driver's dead band and slew limit on the applied voltage.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from twomr_control.robot.kinematics import twist_map
from twomr_control.robot.model import Disturbance, RobotParams, stable_step
from twomr_control.robot.rhs import body_rhs_constants
from twomr_control.parameters.typed import typed

from . import jit
from .integrator import rk4_step6, substeps


def robot_params(values) -> RobotParams:
    """:class:`RobotParams` from ``plant_node``'s parameters (struct or validated dict)."""
    p = typed("plant_node", values)
    return RobotParams(mass=p.mass, inertia=p.inertia, r_o=p.r_o,
                       mu_max=p.mu_max, gravity=p.gravity,
                       alpha=p.alpha, beta=p.beta,
                       k_friction=p.k_friction,
                       wheel_angles=tuple(p.wheel_angles),
                       wheel_distances=tuple(p.wheel_distances),
                       wheel_signs=tuple(p.wheel_signs))


def disturbance(values) -> Disturbance:
    """:class:`Disturbance` from ``plant_node``'s parameters (struct or validated dict)."""
    p = typed("plant_node", values)
    return Disturbance(amplitude=p.disturbance_amplitude,
                       omega=p.disturbance_omega, phase=p.disturbance_phase,
                       t_start=p.disturbance_t_start,
                       t_end=p.disturbance_t_end,
                       direction=tuple(p.disturbance_direction))


def dead_band_volts(v: float, dead_band: float) -> float:
    """Return ``v`` [V], or 0 inside the dead band ``(-dead_band, dead_band)`` [V]."""
    return 0.0 if -dead_band < v < dead_band else v


def slew_volts(v: float, prev: float, slew: float) -> float:
    """Return ``v`` [V] moved at most ``slew`` [V per period] from ``prev`` [V]."""
    return prev + min(max(v - prev, -slew), slew)


def dead_band_volts_arrays(v, dead_band: float):
    """:func:`dead_band_volts` over an array of runs (the numpy batch's twin)."""
    return np.where((-dead_band < v) & (v < dead_band), 0.0, v)


def slew_volts_arrays(v, prev, slew: float):
    """:func:`slew_volts` over arrays of runs (the numpy batch's twin)."""
    return prev + np.minimum(np.maximum(v - prev, -slew), slew)


def motor_driver(u, prev, dead_band: float, slew: float) -> tuple:
    """Return the voltages a motor driver applies for the command ``u`` [V]: dead band, then slew.

    A command inside ``(-dead_band, dead_band)`` [V] gives 0; then each
    voltage moves at most ``slew`` [V per period] from ``prev``, the one
    applied over the last period (0 for either: no effect).  The single run
    calls it on floats; the compiled batch has numba compile it, and the
    numpy batch runs it on arrays with :func:`dead_band_volts_arrays` and
    :func:`slew_volts_arrays` for :func:`dead_band_volts` and :func:`slew_volts`.
    """
    u0, u1, u2 = u[0], u[1], u[2]
    if dead_band != 0.0:
        u0 = dead_band_volts(u0, dead_band)
        u1 = dead_band_volts(u1, dead_band)
        u2 = dead_band_volts(u2, dead_band)
    if slew != 0.0:
        u0 = slew_volts(u0, prev[0], slew)
        u1 = slew_volts(u1, prev[1], slew)
        u2 = slew_volts(u2, prev[2], slew)
    return (u0, u1, u2)


def motor_driver_wheels(u, prev, dead_band: float, slew: float) -> tuple:
    """:func:`motor_driver` for N wheels: the dead band, then the slew limit, per wheel."""
    out = []
    for v, p in zip(u, prev):
        if dead_band != 0.0:
            v = dead_band_volts(v, dead_band)
        if slew != 0.0:
            v = slew_volts(v, p, slew)
        out.append(v)
    return tuple(out)


def count_length(values) -> float:
    """Return the rim travel of one encoder count, 2 pi r_w / (N_rev gear) [m]; 0: none."""
    p = typed("plant_node", values)
    cpr = p.encoder_counts_per_rev
    return 2.0 * math.pi * p.wheel_radius / (cpr * p.gear_ratio) if cpr else 0.0


class Plant:
    """TWOMR integrated with RK4 sub-steps under a held voltage.

    State ``x = (x, y, theta, vx, vy, w)`` [m, m, rad, m/s, m/s, rad/s]
    (pose in odom, twist in the body frame); time advances in whole steps
    of ``step_period`` (``t = k * step_period``, counted in nanoseconds: no drift).
    """

    #: the wheel joints' angles [rad] where the physics has them (MuJoCo), else None
    wheel_positions = None

    def __init__(self, values):
        #: the ``plant_node`` parameters (a PlantParams; a validated dict is turned into one)
        self.config = c = typed("plant_node", values)
        self.params = robot_params(c)
        self.period = float(c.step_period)
        # time is counted in whole nanoseconds, as ROS stamps are, so that
        # t = k * period_ns / 1e9 is bit-identical here and over DDS
        self.period_ns = int(round(self.period * 1e9))
        # integration_step, or shorter where the friction is too stiff for it
        self.n_sub = substeps(self.period, min(c.integration_step, stable_step(self.params)))
        self.h = self.period / self.n_sub           # RK4 sub-step [s]
        Jb = self.params.body_jacobian()
        #: N, the number of wheels (rows of J_b)
        self.n_wheels = len(Jb)
        self.Jb = tuple(tuple(float(v) for v in row) for row in Jb)
        # J_b^-1, or for N > 3 wheels the least-squares twist of N rim speeds
        self.Jb_inv = tuple(tuple(float(v) for v in row) for row in twist_map(Jb))
        self._driver = motor_driver if self.n_wheels == 3 else motor_driver_wheels
        #: rim travel of one encoder count [m] (0: no encoders)
        self.count_length = count_length(c)
        self.delay_steps = c.odom_delay_steps
        self.dead_band = c.voltage_dead_band
        self.slew_step = c.voltage_slew_rate * self.period   # [V per period]
        self.set_noise(c.odom_twist_noise_std, c.odom_pose_noise_std)
        self.set_disturbance(disturbance(c))
        self.reset()

    def set_noise(self, twist_std, pose_std) -> None:
        """Set the standard deviations of the odometry noise [m/s, m/s, rad/s], [m, m, rad]."""
        self.twist_noise = tuple(twist_std)
        self.pose_noise = tuple(pose_std)
        self.noisy = any(self.twist_noise) or any(self.pose_noise)

    def set_disturbance(self, dist: Disturbance) -> None:
        """Change the disturbance (a run-time parameter of the plant node)."""
        rhs, c = body_rhs_constants(self.params, dist)
        #: the right-hand side ``f(c, t, x, u)`` and its constants (rk4_step6's form)
        self.rhs, self.rhs_constants = rhs, c
        # the compiled RK4 loop when numba is there (twomr_sim.engine.jit): the same numbers
        self._advance = jit.stepper(rhs, c)

    def reset(self) -> None:
        """Back to ``t = 0`` at the initial state, the encoders at 0 counts."""
        self.k = 0
        self.x = tuple(float(v) for v in (*self.config.initial_pose,
                                          *self.config.initial_twist))
        # numpy's PCG64 stream, six normals per reading (pose, then twist, whichever
        # stds are 0): the batch engine draws the same stream in blocks per run
        self.rng = np.random.default_rng(self.config.noise_seed)
        n = self.n_wheels
        self.travel = [0.0] * n              # rim travel of each wheel [m]
        self.counts = (0,) * n               # encoder counts at the last step
        self.u_applied = (0.0,) * n          # what the motor driver applies [V]
        # encoder twist before any count difference exists: 0 (a driver's first reading)
        first = (self.x[3], self.x[4], self.x[5]) if not self.count_length else (0.0, 0.0, 0.0)
        self.history = deque([((self.x[0], self.x[1], self.x[2]), first)],
                             maxlen=self.delay_steps + 1)

    @property
    def sensor_model(self) -> bool:
        """Whether encoders or a delay shape the odometry (else it is the state itself)."""
        return bool(self.count_length or self.delay_steps)

    def twist_std(self) -> tuple:
        """Return the standard deviation of the published twist per axis [m/s, m/s, rad/s].

        Encoder quantization (the difference of two uniformly distributed
        rounding errors has variance ``q^2 / 6`` per wheel, ``q`` the speed of
        one count per period) mapped through ``J_b^-1``, plus the Gaussian noise.
        """
        q = self.count_length / self.period
        out = []
        for i in range(3):
            var = sum(self.Jb_inv[i][j] ** 2 for j in range(self.n_wheels)) * q * q / 6.0
            out.append(math.sqrt(var + self.twist_noise[i] ** 2))
        return tuple(out)

    def actuate(self, u) -> tuple:
        """Voltages the motor driver applies for command ``u`` [V] (:func:`motor_driver`)."""
        self.u_applied = u = self._driver(u, self.u_applied, self.dead_band, self.slew_step)
        return u

    @property
    def t_ns(self) -> int:
        """Return the simulated time [ns]."""
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        """Return the simulated time [s]."""
        return self.k * self.period_ns / 1e9

    def step(self, u) -> None:
        """Apply voltages ``u`` [V] for one ``step_period`` and advance.

        ``u`` goes through the motor driver (:meth:`actuate`) when it has a
        dead band or slew limit; the applied voltage is held for the period.
        """
        if self.dead_band or self.slew_step:
            u = self.actuate(u)
        x, f, c, h = self.x, self.rhs, self.rhs_constants, self.h
        t0 = self.k * self.period_ns / 1e9
        if self.count_length:
            x = self._step_counting(x, u, t0)
        elif self._advance is not None:
            x = self._advance(t0, x, (float(u[0]), float(u[1]), float(u[2])), h, self.n_sub)
        else:
            for i in range(self.n_sub):   # advance() inlined: this runs at 1 kHz and more
                x = rk4_step6(f, c, t0 + i * h, x, u, h)
        if not -math.pi <= x[2] <= math.pi:
            # keep theta in [-pi, pi] so long runs do not lose precision
            x = (x[0], x[1], math.remainder(x[2], 2.0 * math.pi), x[3], x[4], x[5])
        self.x = x
        self.k += 1
        if self.sensor_model:
            self.history.append(((x[0], x[1], x[2]), self._encoder_twist(x)))

    def _rim(self, x) -> tuple:
        J = self.Jb
        return tuple(r[0] * x[3] + r[1] * x[4] + r[2] * x[5] for r in J)

    def _step_counting(self, x, u, t0) -> tuple:
        """Run the RK4 sub-steps, adding up each wheel's rim travel (trapezoidal rule)."""
        f, c, h, travel = self.rhs, self.rhs_constants, self.h, self.travel
        v0 = self._rim(x)
        for i in range(self.n_sub):
            x = rk4_step6(f, c, t0 + i * h, x, u, h)
            v1 = self._rim(x)
            for j in range(len(travel)):
                travel[j] += 0.5 * h * (v0[j] + v1[j])
            v0 = v1
        return x

    def _encoder_twist(self, x) -> tuple:
        """Return the twist a driver computes from this period's count differences."""
        if not self.count_length:
            return (x[3], x[4], x[5])
        return self._body_twist(self._counted_rim_speeds(self.travel))

    def _counted_rim_speeds(self, travel) -> tuple:
        """Return the rim speeds [m/s] the encoders give for the rims' ``travel`` [m].

        Each wheel's count is ``floor(travel / count_length)``; the speed is this
        period's count difference times one count's travel over the period.
        """
        q = self.count_length
        counts = tuple(math.floor(s / q) for s in travel)
        v = tuple((n - n0) * q / self.period for n, n0 in zip(counts, self.counts))
        self.counts = counts
        return v

    def _body_twist(self, v) -> tuple:
        """Return the body twist ``J_b^-1 v`` [m/s, m/s, rad/s] of the rim speeds ``v``.

        N > 3 wheels: the least-squares twist (:func:`~twomr_control.robot.kinematics.twist_map`).
        """
        Ji = self.Jb_inv
        if self.n_wheels != 3:
            return tuple(sum(a * b for a, b in zip(row, v)) for row in Ji)
        return tuple(Ji[i][0] * v[0] + Ji[i][1] * v[1] + Ji[i][2] * v[2] for i in (0, 1, 2))

    def measure(self) -> tuple:
        """Odometry as published: ``(pose, twist)``.

        The true state, or with encoders or a delay the reading of
        ``odom_delay_steps`` periods ago (pose true, twist from the
        encoders); then Gaussian noise if enabled.
        """
        if self.sensor_model:
            pose, twist = self.history[0]
        else:
            x = self.x
            pose, twist = (x[0], x[1], x[2]), (x[3], x[4], x[5])
        if not self.noisy:
            return pose, twist
        g = self.rng.standard_normal(6).tolist()
        pn, tn = self.pose_noise, self.twist_noise
        return ((pose[0] + pn[0] * g[0], pose[1] + pn[1] * g[1], pose[2] + pn[2] * g[2]),
                (twist[0] + tn[0] * g[3], twist[1] + tn[1] * g[4], twist[2] + tn[2] * g[5]))
