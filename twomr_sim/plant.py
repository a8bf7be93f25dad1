"""The simulated TWOMR plant: true dynamics, zero-order hold, sensor noise.

Pure module (standard library and :mod:`twomr_control.model`).  Used as it
is by the offline simulator and by ``plant_node``, so both integrate the
same way.
"""

from __future__ import annotations

import math
import random

from twomr_control.model import Disturbance, RobotParams, make_body_rhs

from .integrator import rk4_step6, substeps


def robot_params(values: dict) -> RobotParams:
    """:class:`RobotParams` from validated ``plant_node`` parameters."""
    return RobotParams(mass=values["mass"], inertia=values["inertia"], r_o=values["r_o"],
                       mu_max=values["mu_max"], gravity=values["gravity"],
                       alpha=values["alpha"], beta=values["beta"],
                       k_friction=values["k_friction"])


def disturbance(values: dict) -> Disturbance:
    """:class:`Disturbance` from validated ``plant_node`` parameters."""
    return Disturbance(amplitude=values["disturbance_amplitude"],
                       omega=values["disturbance_omega"], phase=values["disturbance_phase"],
                       t_start=values["disturbance_t_start"],
                       t_end=values["disturbance_t_end"],
                       direction=tuple(values["disturbance_direction"]))


class Plant:
    """TWOMR integrated with RK4 sub-steps under a held voltage.

    State ``x = (x, y, theta, vx, vy, w)`` [m, m, rad, m/s, m/s, rad/s]
    (pose in odom, twist in the body frame); time advances in whole steps
    of ``step_period`` (``t = k * step_period``, counted in nanoseconds: no drift).
    """

    def __init__(self, values: dict):
        self.values = dict(values)
        self.params = robot_params(values)
        self.period = float(values["step_period"])
        # time is counted in whole nanoseconds, as ROS stamps are, so that
        # t = k * period_ns / 1e9 is bit-identical here and over DDS
        self.period_ns = int(round(self.period * 1e9))
        self.n_sub = substeps(self.period, values["integration_step"])
        self.h = self.period / self.n_sub           # RK4 sub-step [s]
        self.set_noise(values["odom_twist_noise_std"], values["odom_pose_noise_std"])
        self.set_disturbance(disturbance(values))
        self.reset()

    def set_noise(self, twist_std, pose_std) -> None:
        """Set the standard deviations of the odometry noise [m/s, m/s, rad/s], [m, m, rad]."""
        self.twist_noise = tuple(twist_std)
        self.pose_noise = tuple(pose_std)
        self.noisy = any(self.twist_noise) or any(self.pose_noise)

    def set_disturbance(self, dist: Disturbance) -> None:
        """Change the disturbance (a run-time parameter of the plant node)."""
        self.rhs = make_body_rhs(self.params, dist)

    def reset(self) -> None:
        self.k = 0
        self.x = tuple(float(v) for v in (*self.values["initial_pose"],
                                          *self.values["initial_twist"]))
        self.rng = random.Random(self.values["noise_seed"])

    @property
    def t_ns(self) -> int:
        """Return the simulated time [ns]."""
        return self.k * self.period_ns

    @property
    def t(self) -> float:
        """Return the simulated time [s]."""
        return self.k * self.period_ns / 1e9

    def step(self, u) -> None:
        """Hold voltages ``u`` [V] for one ``step_period`` and advance."""
        x, f, h = self.x, self.rhs, self.h
        t0 = self.k * self.period_ns / 1e9
        for i in range(self.n_sub):   # advance() inlined: this runs at 1 kHz and more
            x = rk4_step6(f, t0 + i * h, x, u, h)
        if not -math.pi <= x[2] <= math.pi:
            # keep theta in [-pi, pi] so long runs do not lose precision
            x = (x[0], x[1], math.remainder(x[2], 2.0 * math.pi), x[3], x[4], x[5])
        self.x = x
        self.k += 1

    def measure(self) -> tuple:
        """Odometry as published: ``(pose, twist)`` with Gaussian noise if enabled."""
        x = self.x
        if not self.noisy:
            return (x[0], x[1], x[2]), (x[3], x[4], x[5])
        pose, twist = [x[0], x[1], x[2]], [x[3], x[4], x[5]]
        for i in range(3):
            if self.pose_noise[i] > 0.0:
                pose[i] += self.rng.gauss(0.0, self.pose_noise[i])
            if self.twist_noise[i] > 0.0:
                twist[i] += self.rng.gauss(0.0, self.twist_noise[i])
        return tuple(pose), tuple(twist)
