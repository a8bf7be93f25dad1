"""The plants of a batch: N runs of one plant with per-run constants, over numpy arrays.

Pure module (numpy).  Every step repeats :class:`twomr_sim.engine.plant.Plant`'s
arithmetic operation for operation (RK4 sub-steps under a zero-order hold of
:func:`twomr_control.robot.rhs.rhs_paper` / ``rhs_layout`` themselves, run on arrays:
:func:`_on_arrays`), with the plant's encoders,
odometry delay, slew limit and dead band, and the noise stream of
``Plant.measure`` (six normals per reading from ``numpy.random.default_rng(
noise_seed)``).  Both batch engines build their plants here
(:func:`twomr_sim.engine.batch_numpy.batch_setup`).
"""

from __future__ import annotations

import math
import types
from collections import deque

import numpy as np

from twomr_control.robot.model import friction_rate, friction_scale, step_limit
from twomr_control.robot.rhs import (disturbance_forces_arrays, disturbance_push_arrays,
                                     no_disturbance, rhs_layout, rhs_paper, rhs_wheels)
from twomr_control.robot.kinematics import body_jacobian, twist_map
from twomr_control.parameters.typed import typed

from .integrator import quiet_period, rk4_step6, substeps
from .plant import (count_length, dead_band_volts_arrays, motor_driver, motor_driver_wheels,
                    robot_params, slew_volts_arrays)
from .rebind import with_globals

__all__ = ["BatchPlants", "NOISE_BLOCK", "PERTURBABLE", "VECTOR"]

#: plant_node parameters a batch may vary per run (scalars, or 3-vectors).
PERTURBABLE = ("mass", "inertia", "alpha", "beta", "mu_max", "k_friction",
               "disturbance_amplitude", "disturbance_omega", "disturbance_phase",
               "odom_twist_noise_std", "odom_pose_noise_std", "noise_seed")
VECTOR = ("odom_twist_noise_std", "odom_pose_noise_std")
#: Rows of the noise stream drawn per run at a time (its order does not depend on it).
NOISE_BLOCK = 64


#: numpy in the place of ``math`` for the model's right-hand sides, on arrays of runs.
_NUMPY_MATH = types.SimpleNamespace(atan=np.arctan, cos=np.cos, sin=np.sin)


def _on_arrays(rhs, disturbance):
    """Return the model's right-hand side ``rhs`` itself (its code) for (N,) arrays of runs."""
    return with_globals(rhs, rhs.__name__ + "_arrays", math=_NUMPY_MATH,
                        disturbance_forces=disturbance)


#: ``(paper layout, quiet period)`` -> :func:`twomr_control.robot.rhs.rhs_paper` or
#: ``rhs_layout`` on arrays, each run's disturbance in its own window
#: (:func:`~twomr_control.robot.rhs.disturbance_forces_arrays`), or none in a period no
#: run's disturbance reaches (:func:`~.integrator.quiet_period`).
_RHS = {(paper, quiet): _on_arrays(rhs_paper if paper else rhs_layout,
                                   no_disturbance if quiet else disturbance_forces_arrays)
        for paper in (True, False) for quiet in (True, False)}
#: N != 3 wheels: :func:`twomr_control.robot.rhs.rhs_wheels` itself on arrays (its
#: disturbance by :func:`~twomr_control.robot.rhs.disturbance_push_arrays`).
_RHS_WHEELS = with_globals(rhs_wheels, "rhs_wheels_arrays", math=_NUMPY_MATH,
                           disturbance_push=disturbance_push_arrays)


#: :func:`~.plant.motor_driver` itself, its dead band and slew limit on arrays of runs.
_MOTOR_DRIVER = with_globals(motor_driver, "motor_driver_arrays",
                             dead_band_volts=dead_band_volts_arrays,
                             slew_volts=slew_volts_arrays)
_MOTOR_DRIVER_WHEELS = with_globals(motor_driver_wheels, "motor_driver_wheels_arrays",
                                    dead_band_volts=dead_band_volts_arrays,
                                    slew_volts=slew_volts_arrays)


def _rk4(plants, t0: float, i: int, x, u):
    """Sub-step ``i`` of the period from ``t0`` [s]: the single run's :func:`rk4_step6`.

    ``plants``: a :class:`BatchPlants` or a subset of its runs
    (:meth:`BatchPlants._active`), whose ``h`` [s] is a float or one per run;
    the right-hand side is the single run's, on the runs' constants ``c``.
    """
    h = plants.h
    rhs = _RHS_WHEELS if plants.paper is None else _RHS[plants.paper, plants.quiet]
    return rk4_step6(rhs, plants.c, t0 + i * h, x, u, h)


class BatchPlants:
    """N plants of one scenario with per-run constants; state as six (N,) arrays."""

    def __init__(self, values, table: dict, n: int):
        self.n = n
        c = typed("plant_node", values)
        col = {k: np.broadcast_to(np.asarray(table.get(k, getattr(c, k)), float),
                                  (n, 3) if k in VECTOR else (n,)).copy()
               for k in PERTURBABLE if k != "noise_seed"}
        self.T = float(c.step_period)
        self.period_ns = int(round(self.T * 1e9))
        p = robot_params(c)
        mass, inertia = col["mass"], col["inertia"]
        self.inv_m, self.inv_i = 1.0 / mass, 1.0 / inertia
        self.r_i = p.r_o / inertia
        self.alpha, self.beta, self.k = col["alpha"], col["beta"], col["k_friction"]
        self.fs = friction_scale(mass, p.gravity, col["mu_max"], len(p.wheel_angles))
        # every run its own RK4 step, by the plant's rule (Plant: model.stable_step), so a
        # run is a single `twomr sim` of its constants, whatever the batch around it
        rate = np.broadcast_to(friction_rate(mass, inertia, p.body_jacobian(), self.fs,
                                             self.k, self.beta), (n,))
        self.n_sub = np.array([substeps(self.T, min(c.integration_step, step_limit(float(r))))
                               for r in rate], dtype=np.int64)
        self.uniform = bool(np.all(self.n_sub == self.n_sub[0]))
        self.n_min, self.quiet = int(self.n_sub.min()), False
        # one step for all (a float: the fast path) or (N,) steps, each run frozen
        # once its own sub-steps are done
        self.h = self.T / float(self.n_sub[0]) if self.uniform else self.T / self.n_sub
        self.amp, self.om, self.ph = (col["disturbance_amplitude"], col["disturbance_omega"],
                                      col["disturbance_phase"])
        self.t_on, self.t_off = c.disturbance_t_start, c.disturbance_t_end
        self.d = tuple(float(x) for x in c.disturbance_direction)
        Jb = p.body_jacobian()
        #: N, the wheels of every run
        self.wheels = len(Jb)
        # the paper's layout, another of three wheels, or None: N != 3 (rhs_wheels)
        self.paper = bool(np.array_equal(Jb, body_jacobian(p.r_o))) if self.wheels == 3 \
            else None
        self.J = tuple(tuple(float(v) for v in row) for row in Jb)
        self.r_o = p.r_o
        # the constants of twomr_control.robot.rhs.body_rhs_constants, per run where they vary
        self.c = (self.inv_m, self.inv_i, self.alpha, self.beta, self.k, self.fs, self.r_o,
                  self.r_i, self.amp, self.om, self.ph, self.t_on, self.t_off, *self.d,
                  *(v for row in self.J for v in row))
        self.pn, self.tn = col["odom_pose_noise_std"], col["odom_twist_noise_std"]
        self.noisy = bool(np.any(self.pn) or np.any(self.tn))
        seeds = np.asarray(table.get("noise_seed", np.full(n, c.noise_seed)), int)
        self.rngs = [np.random.default_rng(int(s)) for s in seeds] if self.noisy else None
        self.noise, self.noise_row = None, NOISE_BLOCK
        x0 = (*c.initial_pose, *c.initial_twist)
        self.x = tuple(np.full(n, float(v)) for v in x0)
        self.k_step = 0
        # sensors and motor driver, as Plant.__init__ / reset state them
        self.Jinv = tuple(tuple(float(v) for v in row) for row in twist_map(Jb))
        self.count_length = count_length(c)
        self.delay_steps = c.odom_delay_steps
        self.dead_band = c.voltage_dead_band
        self.slew_step = c.voltage_slew_rate * self.T
        self.sensor_model = bool(self.count_length or self.delay_steps)
        self.travel = [np.zeros(n) for _ in range(self.wheels)]
        self.counts = tuple(np.zeros(n) for _ in range(self.wheels))
        self.u_applied = tuple(np.zeros(n) for _ in range(self.wheels))
        first = self.x[3:] if not self.count_length else self.counts
        self.history = deque([(self.x[:3], first)], maxlen=self.delay_steps + 1)
        # past the shortest run's sub-steps, only the runs still stepping are
        # integrated: their indices and constants, built when first needed, one per
        # distinct set (the set of runs with more than i sub-steps; its size names it)
        self._subsets = {}

    #: What :func:`_rk4` reads, so that a subset of the runs can stand in.
    _RHS_FIELDS = ("c", "h", "paper", "quiet")

    def _active(self, i: int):
        """``(idx, plants)``: the runs with more than ``i`` sub-steps, as :func:`_rk4` reads."""
        left = self.n_sub > i
        key = int(np.count_nonzero(left))
        if key not in self._subsets:
            idx = np.flatnonzero(left)

            def pick(v):
                if isinstance(v, tuple):
                    return tuple(pick(x) for x in v)
                per_run = isinstance(v, np.ndarray) and v.shape[:1] == (self.n,)
                return v[idx] if per_run else v
            self._subsets[key] = idx, types.SimpleNamespace(
                **{k: pick(getattr(self, k)) for k in self._RHS_FIELDS})
        return self._subsets[key]

    def step(self, u) -> None:
        """One control period: the RK4 sub-steps of :func:`rk4_step6`, then theta wrapped.

        As :meth:`Plant.step`: the motor driver first (dead band, slew), the
        encoders' rim travel by the trapezoidal rule over the sub-steps, and
        the reading of this step appended to the delay line.
        """
        if self.dead_band or self.slew_step:
            u = self._actuate(u)
        x, h = self.x, self.h
        t0 = self.k_step * self.period_ns / 1e9
        self.quiet = quiet_period(t0, self.T, self.t_on, self.t_off)
        counting = bool(self.count_length)
        if counting:
            v0 = self._rim(x)
        for i in range(int(self.n_sub.max())):
            if i < self.n_min:                  # every run still stepping
                x = _rk4(self, t0, i, x, u)
            else:                               # only those with sub-steps left
                idx, sub = self._active(i)
                sub.quiet = self.quiet
                new = _rk4(sub, t0, i, tuple(xj[idx] for xj in x),
                           tuple(uj[idx] for uj in u))
                x = tuple(xj.copy() for xj in x)     # the delay line holds the old ones
                for xj, nj in zip(x, new):
                    xj[idx] = nj
            if counting:
                live = None if i < self.n_min else i < self.n_sub   # all runs still stepping?
                v1 = self._rim(x)
                for j in range(self.wheels):
                    step = 0.5 * h * (v0[j] + v1[j])
                    self.travel[j] += step if live is None else np.where(live, step, 0.0)
                v0 = v1
        th = x[2]
        out = (th < -math.pi) | (th > math.pi)
        if out.any():       # math.remainder(th, 2 pi): the IEEE remainder, round-half-even
            q = np.round(th[out] / (2.0 * math.pi))
            th = th.copy()
            th[out] = th[out] - q * (2.0 * math.pi)
            x = (x[0], x[1], th, x[3], x[4], x[5])
        self.x = x
        self.k_step += 1
        if self.sensor_model:
            self.history.append((x[:3], self._encoder_twist(x)))

    def _actuate(self, u):
        """:meth:`Plant.actuate` over the batch: the single run's motor driver on arrays."""
        driver = _MOTOR_DRIVER if self.wheels == 3 else _MOTOR_DRIVER_WHEELS
        self.u_applied = u = driver(u, self.u_applied, self.dead_band, self.slew_step)
        return u

    def _rim(self, x):
        J = self.J
        return tuple(r[0] * x[3] + r[1] * x[4] + r[2] * x[5] for r in J)

    def _encoder_twist(self, x):
        """:meth:`Plant._encoder_twist` over the batch: the twist from count differences."""
        if not self.count_length:
            return x[3:]
        q = self.count_length
        counts = tuple(np.floor(s / q) for s in self.travel)
        v = tuple((c - c0) * q / self.T for c, c0 in zip(counts, self.counts))
        self.counts = counts
        Ji = self.Jinv
        if self.wheels != 3:                # Plant._body_twist's N-wheel sum
            return tuple(sum(a * b for a, b in zip(row, v)) for row in Ji)
        return tuple(Ji[i][0] * v[0] + Ji[i][1] * v[1] + Ji[i][2] * v[2] for i in (0, 1, 2))

    @property
    def t(self) -> float:
        return self.k_step * self.period_ns / 1e9

    def measure(self):
        """``(pose, twist)`` as 3-tuples of (N,) arrays, with the runs' noise streams."""
        x = self.x
        pose, twist = self.history[0] if self.sensor_model else (x[:3], x[3:])
        if not self.noisy:
            return pose, twist
        if self.noise_row == NOISE_BLOCK:
            self.noise = np.stack([g.standard_normal((NOISE_BLOCK, 6)) for g in self.rngs],
                                  axis=1)         # (block, N, 6)
            self.noise_row = 0
        g = self.noise[self.noise_row]
        self.noise_row += 1
        pn, tn, p, v = self.pn, self.tn, pose, twist
        return ((p[0] + pn[:, 0] * g[:, 0], p[1] + pn[:, 1] * g[:, 1], p[2] + pn[:, 2] * g[:, 2]),
                (v[0] + tn[:, 0] * g[:, 3], v[1] + tn[:, 1] * g[:, 4], v[2] + tn[:, 2] * g[:, 5]))
