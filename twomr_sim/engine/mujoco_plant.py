"""The TWOMR plant in MuJoCo: contacts, rollers and wheel inertia nobody here wrote.

``physics: mujoco`` of ``plant_node`` (``twomr_msgs_docs/mujoco.md``).  The same
interface as :class:`~twomr_sim.engine.plant.Plant`, so the offline simulator
and ``plant_node`` step it the same way (lockstep equals ``twomr sim`` bit for
bit on either physics), with what MuJoCo changes:

* the base is the MJCF of :func:`twomr_control.robot.mjcf.mjcf`; each
  ``step_period`` holds the motor driver's voltages on the wheel actuators
  (torque ``r_w (alpha u - beta v)``) for ``n_sub`` MuJoCo steps of at most
  ``integration_step``, the paper's disturbance ``n_i(t)`` added as the wheel
  torque ``r_w n_i`` at each step's start;
* :attr:`x` (``ground_truth/odom``, the ``*_true`` columns) is the free joint's
  pose and its twist in the body frame;
* the odometry is what a driver computes from its wheels: the joint angles
  (quantized to ``encoder_counts_per_rev`` when set), their differences over
  each period through ``J_b^-1`` as the twist, and the pose dead-reckoned from
  that twist (:func:`twomr_control.robot.wheel_odometry.arc_step`); delay and
  Gaussian noise on top as on the paper's plant.

MuJoCo is imported here only, when a MuJoCo plant is made.
"""

from __future__ import annotations

import math

from twomr_control.robot.mjcf import mjcf
from twomr_control.robot.rhs import disturbance_push
from twomr_control.robot.wheel_odometry import arc_step

from .integrator import substeps
from .plant import Plant

__all__ = ["MUJOCO_VERSIONS", "MujocoPlant", "MujocoUnavailable", "SETTLE_TIME", "load_mujoco"]

#: The MuJoCo releases this plant is tested with (``requirements/dev.txt`` pins the same).
MUJOCO_VERSIONS = ((3, 2), (5, 0))
#: Time the base settles on its wheels at 0 V before ``t = 0`` [s].
SETTLE_TIME = 0.2


class MujocoUnavailable(RuntimeError):
    """MuJoCo is missing, of a release outside :data:`MUJOCO_VERSIONS`, or refuses the model.

    A command answers it as bad input (one line, exit 2); ``plant_node`` refuses to
    start with the same line (``refuse_start``).
    """

    refuse_start = True


def load_mujoco():
    """Return the ``mujoco`` module, or raise :class:`MujocoUnavailable` saying what to do."""
    try:
        import mujoco
    except ImportError as exc:
        raise MujocoUnavailable(
            f"physics: mujoco needs the mujoco package ({exc}): "
            "pip install -r requirements/dev.txt, or make venv") from None
    version = tuple(int(p) for p in mujoco.__version__.split(".")[:2])
    lo, hi = MUJOCO_VERSIONS
    if not lo <= version < hi:
        raise MujocoUnavailable(
            f"physics: mujoco is tested with mujoco {lo[0]}.{lo[1]} up to before "
            f"{hi[0]}.{hi[1]}; this is {mujoco.__version__}: pip install "
            f"'mujoco>={lo[0]}.{lo[1]},<{hi[0]}.{hi[1]}'")
    return mujoco


class MujocoPlant(Plant):
    """TWOMR simulated by MuJoCo under a held voltage, with wheel odometry as its sensor.

    Time advances in whole ``step_period`` steps, counted in nanoseconds, as on
    :class:`Plant`; the state :attr:`x` is the true ``(x, y, theta, vx, vy, w)``.
    """

    #: the odometry is always a sensor's: wheel odometry, never the true state
    sensor_model = True

    def __init__(self, values):
        self._mj = load_mujoco()
        super().__init__(values)

    def _build(self) -> None:
        """Compile the model for this plant's parameters (once)."""
        mj, c = self._mj, self.config
        # MuJoCo's own step: integration_step, not the paper friction's stable step
        self.n_sub = substeps(self.period, c.integration_step)
        self.h = h = self.period / self.n_sub
        try:
            self.model = mj.MjModel.from_xml_string(mjcf(c.as_dict(), timestep=h))
        except (ValueError, mj.FatalError) as exc:
            raise MujocoUnavailable(f"MuJoCo refused the base's model: {exc}") from None
        self.data = mj.MjData(self.model)
        names = list(c.wheel_joint_names)
        self._qadr = [int(self.model.jnt_qposadr[self.model.joint(n).id]) for n in names]
        self._dadr = [int(self.model.jnt_dofadr[self.model.joint(n).id]) for n in names]
        # views into MuJoCo's arrays (the free joint is the first: qpos 0:7, qvel 0:6)
        self._free_q, self._free_v = self.data.qpos[0:7], self.data.qvel[0:6]
        self._ctrl = self.data.ctrl

    def set_disturbance(self, dist) -> None:
        """Change the disturbance (a run-time parameter of the plant node)."""
        self.disturbance = (float(dist.amplitude), float(dist.omega), float(dist.phase),
                            float(dist.t_start), float(dist.t_end),
                            *(float(v) for v in dist.direction))
        self.rhs = self.rhs_constants = self._advance = None   # no RK4 here

    def reset(self) -> None:
        """Back to ``t = 0``: settled on the floor at ``initial_pose`` with ``initial_twist``."""
        if not hasattr(self, "model"):
            self._build()
        mj, m, d, c = self._mj, self.model, self.data, self.config
        mj.mj_resetData(m, d)
        for _ in range(max(1, int(round(SETTLE_TIME / m.opt.timestep)))):
            mj.mj_step(m, d)                     # settle: the contacts find their depth
        x0, y0, th0 = (float(v) for v in c.initial_pose)
        vx, vy, w = (float(v) for v in c.initial_twist)
        d.qpos[0], d.qpos[1] = x0, y0
        d.qpos[3:7] = (math.cos(th0 / 2), 0.0, 0.0, math.sin(th0 / 2))
        d.qvel[:] = 0.0
        cs, sn = math.cos(th0), math.sin(th0)
        d.qvel[0], d.qvel[1], d.qvel[5] = cs * vx - sn * vy, sn * vx + cs * vy, w
        rim = self._rim((0.0, 0.0, 0.0, vx, vy, w))
        for i in range(len(self._qadr)):
            d.qpos[self._qadr[i]] = 0.0
            d.qvel[self._dadr[i]] = rim[i] / c.wheel_radius
        d.qfrc_applied[:] = 0.0
        d.ctrl[:] = 0.0
        d.time = 0.0
        mj.mj_forward(m, d)
        super().reset()                          # counters, noise stream, history
        self.x = self._true_state()
        self._angles = (0.0,) * len(self._qadr)  # wheel angles at the last period [rad]
        self._pose = (x0, y0, th0)               # wheel odometry's pose
        first = (0.0, 0.0, 0.0) if self.count_length else (vx, vy, w)
        self.history.clear()
        self.history.append((self._pose, first))

    def _true_state(self) -> tuple:
        """Return the free joint's pose [m, m, rad] and body twist [m/s, m/s, rad/s]."""
        x, y, _, qw, qx, qy, qz = self._free_q.tolist()   # (one call: this runs at 200 Hz)
        gx, gy, _, _, _, w = self._free_v.tolist()
        th = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        cs, sn = math.cos(th), math.sin(th)
        # the free joint's angular velocity is in the body frame: its z is the yaw rate
        return (x, y, th, cs * gx + sn * gy, -sn * gx + cs * gy, w)

    @property
    def wheel_positions(self) -> tuple:
        """Return the wheel joints' angles [rad], positive along each wheel's drive direction."""
        q = self.data.qpos.tolist()
        return tuple(q[a] for a in self._qadr)

    def step(self, u) -> None:
        """Apply voltages ``u`` [V] for one ``step_period`` and advance.

        The motor driver (dead band, slew) as on the paper's plant; the result
        is held on the actuators, whose control range is ``voltage_limit``.
        """
        if self.dead_band or self.slew_step:
            u = self.actuate(u)
        m, d = self.model, self.data
        self._ctrl[:] = u
        t0, dist = self.k * self.period_ns / 1e9, self.disturbance
        if dist[0] != 0.0 and dist[3] < t0 + self.period and t0 < dist[4]:
            h, rw, frc, dadr = self.h, self.config.wheel_radius, d.qfrc_applied, self._dadr
            for i in range(self.n_sub):
                n = disturbance_push(t0 + i * h, *dist[:5])
                for a, di in zip(dadr, dist[5:]):          # n(t) along each wheel's direction
                    frc[a] = rw * (n * di)
                self._mj.mj_step(m, d)
            frc[:] = 0.0
        else:                                    # the voltage held: the steps in one call
            self._mj.mj_step(m, d, self.n_sub)
        self.x = self._true_state()
        self.k += 1
        self.history.append((self._odometry_pose_twist()))

    def _odometry_pose_twist(self) -> tuple:
        """Return this period's wheel odometry ``(pose, twist)`` from the wheel joints' angles."""
        angles, rw = self.wheel_positions, self.config.wheel_radius
        if self.count_length:        # the rims' travel counted, as on the paper's plant
            v = self._counted_rim_speeds(tuple(a * rw for a in angles))
        else:
            v = tuple((a - a0) * rw / self.period for a, a0 in zip(angles, self._angles))
        self._angles = angles
        nu = self._body_twist(v)
        pose = arc_step(self._pose, nu, self.period)
        if not -math.pi <= pose[2] <= math.pi:
            pose = (pose[0], pose[1], math.remainder(pose[2], 2.0 * math.pi))
        self._pose = pose
        return pose, nu
