"""The batch engine of ``twomr montecarlo``: many closed-loop runs at once, over numpy arrays.

Pure module (numpy).  A batch is ``N`` runs of one scenario that differ in the
plant's constants, disturbance and sensor noise (the controller keeps its
nominal model: the robustness the paper's claims are about).  Every state is
an array over the batch axis, and every step repeats the single-run code's
arithmetic operation for operation: :class:`twomr_sim.engine.plant.Plant` (RK4
sub-steps under a zero-order hold, :func:`twomr_control.model.make_body_rhs`),
:class:`twomr_control.controllers.SlidingModeController` and
:class:`~twomr_control.controllers.PidController` (voltage limit by one
common factor, anti-windup, the adaptive law, the twist estimator of
:mod:`twomr_control.estimators` run on the arrays as it is), the plant's
encoders, odometry delay, slew limit and dead band, and the noise stream of
``Plant.measure`` (six normals per reading from ``numpy.random.default_rng(
noise_seed)``).  ``test_montecarlo.py`` checks a batch against ``simulate`` run
by run.  No time series are kept: the metrics the claims need are
accumulated as the runs go (:func:`run_metrics` gives them in the form
:func:`twomr_sim.analysis.claims.evaluate` reads).
"""

from __future__ import annotations

import functools
import math
import types
from collections import deque

import numpy as np

from twomr_control.controllers import (integrated_error, make_controller,
                                       make_reference_limiter, model_input,
                                       reference_derivative)
from twomr_control.model import (SQRT3_2, body_jacobian, friction_rate, friction_scale,
                                 step_limit)
from twomr_control.typed_params import typed

from .integrator import rk4_step6, substeps
from ..analysis.metrics import PAPER_WINDOWS, covers
from .plant import count_length, robot_params
from .simulator import n_steps, reference_sampler

#: plant_node parameters a batch may vary per run (scalars, or 3-vectors).
PERTURBABLE = ("mass", "inertia", "alpha", "beta", "mu_max", "k_friction",
               "disturbance_amplitude", "disturbance_omega", "disturbance_phase",
               "odom_twist_noise_std", "odom_pose_noise_std", "noise_seed")
VECTOR = ("odom_twist_noise_std", "odom_pose_noise_std")
#: Rows of the noise stream drawn per run at a time (its order does not depend on it).
NOISE_BLOCK = 64


def _rk4(plants, t0: float, i: int, x, u):
    """Sub-step ``i`` of the period from ``t0`` [s]: the single run's :func:`rk4_step6`.

    ``plants``: a :class:`BatchPlants` or a subset of its runs
    (:meth:`BatchPlants._active`), whose ``h`` [s] is a float or one per run.
    """
    h = plants.h
    return rk4_step6(functools.partial(BatchPlants.rhs, plants), t0 + i * h, x, u, h)


def quiet_period(t0: float, T: float, t_on: float, t_off: float) -> bool:
    """Return True when no RK4 stage of the period from ``t0`` [s] can meet the disturbance.

    The stages' times lie in ``[t0, t0 + T]`` up to rounding, and the
    disturbance acts on ``t_on <= t < t_off`` [s]; ``2 T`` keeps the rounding
    of ``t0 + i h + h`` on the safe side.  Plain float arithmetic: the compiled
    batch (:mod:`twomr_sim.engine.batch_kernel`) compiles this very function.
    """
    return t0 + 2.0 * T < t_on or t0 >= t_off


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
        self.fs = friction_scale(mass, p.gravity, col["mu_max"])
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
        self.paper = bool(np.array_equal(Jb, body_jacobian(p.r_o)))
        self.J = tuple(tuple(float(v) for v in row) for row in Jb)
        self.r_o = p.r_o
        self.pn, self.tn = col["odom_pose_noise_std"], col["odom_twist_noise_std"]
        self.noisy = bool(np.any(self.pn) or np.any(self.tn))
        seeds = np.asarray(table.get("noise_seed", np.full(n, c.noise_seed)), int)
        self.rngs = [np.random.default_rng(int(s)) for s in seeds] if self.noisy else None
        self.noise, self.noise_row = None, NOISE_BLOCK
        x0 = (*c.initial_pose, *c.initial_twist)
        self.x = tuple(np.full(n, float(v)) for v in x0)
        self.k_step = 0
        # sensors and motor driver, as Plant.__init__ / reset state them
        self.Jinv = tuple(tuple(float(v) for v in row) for row in np.linalg.inv(Jb))
        self.count_length = count_length(c)
        self.delay_steps = c.odom_delay_steps
        self.dead_band = c.voltage_dead_band
        self.slew_step = c.voltage_slew_rate * self.T
        self.sensor_model = bool(self.count_length or self.delay_steps)
        self.travel = [np.zeros(n), np.zeros(n), np.zeros(n)]
        self.counts = (np.zeros(n), np.zeros(n), np.zeros(n))
        self.u_applied = (np.zeros(n), np.zeros(n), np.zeros(n))
        first = self.x[3:] if not self.count_length else self.counts
        self.history = deque([(self.x[:3], first)], maxlen=self.delay_steps + 1)
        # past the shortest run's sub-steps, only the runs still stepping are
        # integrated: their indices and constants, built when first needed, one per
        # distinct set (the set of runs with more than i sub-steps; its size names it)
        self._subsets = {}

    #: What :meth:`rhs` and :func:`_rk4` read, so that a subset of the runs can stand in.
    _RHS_FIELDS = ("alpha", "beta", "k", "fs", "inv_m", "inv_i", "r_i", "amp", "om", "ph",
                   "h", "t_on", "t_off", "d", "paper", "J", "r_o", "quiet")

    def _active(self, i: int):
        """``(idx, plants)``: the runs with more than ``i`` sub-steps, as :meth:`rhs` reads."""
        left = self.n_sub > i
        key = int(np.count_nonzero(left))
        if key not in self._subsets:
            idx = np.flatnonzero(left)

            def pick(v):
                per_run = isinstance(v, np.ndarray) and v.shape[:1] == (self.n,)
                return v[idx] if per_run else v
            self._subsets[key] = idx, types.SimpleNamespace(
                **{k: pick(getattr(self, k)) for k in self._RHS_FIELDS})
        return self._subsets[key]

    def rhs(self, t, x, u):
        """:func:`twomr_control.model.make_body_rhs` over the batch (same operation order)."""
        th, vx, vy, w = x[2], x[3], x[4], x[5]
        alpha, beta, k, fs = self.alpha, self.beta, self.k, self.fs
        if self.paper:
            s3 = SQRT3_2
            rw = self.r_o * w
            v1 = vy + rw
            v2 = -s3 * vx - 0.5 * vy + rw
            v3 = s3 * vx - 0.5 * vy + rw
        else:
            (a1, b1, c1), (a2, b2, c2), (a3, b3, c3) = self.J
            v1 = a1 * vx + b1 * vy + c1 * w
            v2 = a2 * vx + b2 * vy + c2 * w
            v3 = a3 * vx + b3 * vy + c3 * w
        f1 = alpha * u[0] - beta * v1 - fs * np.arctan(k * v1)
        f2 = alpha * u[1] - beta * v2 - fs * np.arctan(k * v2)
        f3 = alpha * u[2] - beta * v3 - fs * np.arctan(k * v3)
        if np.ndim(t) == 0:
            if self.t_on <= t < self.t_off:
                n = self.amp * np.cos(self.om * t + self.ph)
                f1 = f1 + n * self.d[0]
                f2 = f2 + n * self.d[1]
                f3 = f3 + n * self.d[2]
        elif not self.quiet:     # per-run sub-step times: the disturbance where it is on
            on = (self.t_on <= t) & (t < self.t_off)
            if on.any():
                n = self.amp * np.cos(self.om * t + self.ph)
                f1 = np.where(on, f1 + n * self.d[0], f1)
                f2 = np.where(on, f2 + n * self.d[1], f2)
                f3 = np.where(on, f3 + n * self.d[2], f3)
        c, s = np.cos(th), np.sin(th)
        if self.paper:
            return (c * vx - s * vy, s * vx + c * vy, w,
                    s3 * (f3 - f2) * self.inv_m + w * vy,
                    (f1 - 0.5 * (f2 + f3)) * self.inv_m - w * vx,
                    self.r_i * (f1 + f2 + f3))
        return (c * vx - s * vy, s * vx + c * vy, w,
                (a1 * f1 + a2 * f2 + a3 * f3) * self.inv_m + w * vy,
                (b1 * f1 + b2 * f2 + b3 * f3) * self.inv_m - w * vx,
                (c1 * f1 + c2 * f2 + c3 * f3) * self.inv_i)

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
                for j in (0, 1, 2):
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
        """:meth:`Plant.actuate` over the batch: dead band, then the slew limit."""
        db, slew = self.dead_band, self.slew_step
        if db:
            u = tuple(np.where((-db < ui) & (ui < db), 0.0, ui) for ui in u)
        if slew:
            u = tuple(p + np.minimum(np.maximum(ui - p, -slew), slew)
                      for ui, p in zip(u, self.u_applied))
        self.u_applied = u = tuple(u)
        return u

    def _rim(self, x):
        J = self.J
        return tuple(J[i][0] * x[3] + J[i][1] * x[4] + J[i][2] * x[5] for i in (0, 1, 2))

    def _encoder_twist(self, x):
        """:meth:`Plant._encoder_twist` over the batch: the twist from count differences."""
        if not self.count_length:
            return x[3:]
        q = self.count_length
        counts = tuple(np.floor(s / q) for s in self.travel)
        v = tuple((c - c0) * q / self.T for c, c0 in zip(counts, self.counts))
        self.counts = counts
        Ji = self.Jinv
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


class BatchControllers:
    """N copies of one control law (same gains and nominal model), state per run."""

    def __init__(self, values, n: int):
        ref = make_controller(values)          # the single-run object: its constants
        self.kind = typed("controller_node", values).controller
        self.A = ref.a_mat
        self.B = ref.b_inv
        self.lim = ref.voltage_limit
        self.ie = [np.zeros(n), np.zeros(n), np.zeros(n)]
        # the twist estimator (twist_filter) is the single-run object itself: its
        # update is per-channel arithmetic that runs unchanged on (N,) arrays
        self.estimator, self.u_prev = ref.estimator, None
        # friction compensation (eq. 11's u_f): the single-run object, its formula on the
        # reference (floats, the same for every run) or on the (N,) estimated twists
        self.friction = ref.friction
        self.integrate_measured = ref.integrate_measured
        self.compensate_disturbance = getattr(ref, "compensate_disturbance", False)
        if self.kind == "pid":
            self.kp, self.ki, self.kd = ref.kp, ref.ki, ref.kd
            self.zp = None
        else:
            self.rho, self.delta, self.psi_kind = ref.rho, ref.delta, ref.switching
            self.adaptive = ref.adaptive
            self.a_hat = [np.full(n, a) for a in ref.a_hat]

    def _psi(self, s):
        if self.psi_kind == "sat":
            return np.clip(s, -1.0, 1.0)
        if self.psi_kind == "tanh":
            return np.tanh(s)
        return np.sign(s)

    def _volts(self, a0, a1, a2):
        (b0, b1, b2) = self.B
        return (b0[0] * a0 + b0[1] * a1 + b0[2] * a2,
                b1[0] * a0 + b1[1] * a1 + b1[2] * a2,
                b2[0] * a0 + b2[1] * a1 + b2[2] * a2)

    def _limit(self, u):
        peak = np.maximum(np.maximum(np.abs(u[0]), np.abs(u[1])), np.abs(u[2]))
        sat = peak > self.lim
        if not sat.any():
            return u, sat
        return tuple(np.where(sat, (uj / np.where(sat, peak, 1.0)) * self.lim, uj)
                     for uj in u), sat

    def update(self, z, z_d, zdd, dt):
        """One step for all runs: ``(u, e, sigma, a_used)`` (sigma, a_used None for PID)."""
        u, e, sigma, a_used, uf = self._law(self._estimate(z, dt), z, z_d, zdd, dt)
        self.u_prev = model_input(u, uf)
        return u, e, sigma, a_used

    def _estimate(self, z, dt):
        """``z_hat`` as the single-run law gets it (``_BodyTwistController._estimate``)."""
        if self.estimator is None:
            return z
        return self.estimator.update(z, self.u_prev, dt)

    def _law(self, z, z_measured, z_d, zdd, dt):
        vx, vy, w = z
        ie = self.ie
        if self.kind == "pid":
            e = (z_d[0] - vx, z_d[1] - vy, z_d[2] - w)
            zp = self.zp if self.zp is not None else z
            acc = [self.kp[i] * e[i] + self.ki[i] * ie[i] - self.kd[i] * (z[i] - zp[i]) / dt
                   for i in (0, 1, 2)]
            u_fb, uf = self._volts(*acc), None
            if self.friction is not None:
                uf = self.friction.volts(z, z_d)
                u_fb = (uf[0] + u_fb[0], uf[1] + u_fb[1], uf[2] + u_fb[2])
            u, sat = self._limit(u_fb)
            keep = ~sat
            ei = integrated_error(self.integrate_measured, e, z_measured, z_d)
            for i in (0, 1, 2):
                ie[i] = np.where(keep, ie[i] + ei[i] * dt, ie[i])
            self.zp = z
            return u, e, None, None, uf
        rho, d, A, k = self.rho, self.delta, self.A, self.a_hat
        e = (z_d[0] - vx, z_d[1] - vy, z_d[2] - w)
        sigma = (e[0] + rho[0] * ie[0], e[1] + rho[1] * ie[1], e[2] + rho[2] * ie[2])
        acc_eq = (zdd[0] - (A[0][0] * vx + A[0][1] * vy + A[0][2] * w) - w * vy + rho[0] * e[0],
                  zdd[1] - (A[1][1] * vy + A[1][0] * vx + A[1][2] * w) + w * vx + rho[1] * e[1],
                  zdd[2] - (A[2][2] * w + A[2][0] * vx + A[2][1] * vy) + rho[2] * e[2])
        if self.compensate_disturbance:
            dh = self.estimator.d_hat
            acc_eq = (acc_eq[0] - dh[0], acc_eq[1] - dh[1], acc_eq[2] - dh[2])
        acc_sw = (k[0] * self._psi(sigma[0] / d[0]), k[1] * self._psi(sigma[1] / d[1]),
                  k[2] * self._psi(sigma[2] / d[2]))
        u_eq, uf = self._volts(*acc_eq), None
        if self.friction is not None:
            uf = self.friction.volts(z, z_d)
            u_eq = (u_eq[0] + uf[0], u_eq[1] + uf[1], u_eq[2] + uf[2])
        u_sw = self._volts(*acc_sw)
        u, sat = self._limit((u_eq[0] + u_sw[0], u_eq[1] + u_sw[1], u_eq[2] + u_sw[2]))
        keep = ~sat
        ei = integrated_error(self.integrate_measured, e, z_measured, z_d)
        for i in (0, 1, 2):
            ie[i] = np.where(keep, ie[i] + ei[i] * dt, ie[i])
        a_used = k
        if self.adaptive is not None:
            law = self.adaptive
            new = []
            for i in (0, 1, 2):
                s = np.abs(sigma[i])
                grow = k[i] + law.rate[i] * s * dt
                if law.law == "abs":
                    a = np.where(s > law.dead_zone[i], grow, k[i])
                else:
                    a = np.where(s > law.dead_zone[i], grow, k[i] - law.rate[i] * s * dt)
                if law.leakage[i]:
                    a = a - law.leakage[i] * (k[i] - law.a_min[i]) * dt
                a = np.minimum(np.maximum(a, law.a_min[i]), law.a_max[i])
                new.append(np.where(keep, a, k[i]))
            self.a_hat = new
        else:
            a_used = None
        return u, e, sigma, a_used, uf


def batch_reference(scenario, steps: int, T: float) -> tuple:
    """``z_d`` and the clipped derivative the controller uses, per step (all runs alike).

    With reference limits ``z_d`` is the limited reference, by the limiter
    the single-run law uses (it depends on the requests and ``dt`` only, and
    a batch run never holds).
    """
    z_d_at = reference_sampler(scenario)
    lim = scenario.controller["max_reference_accel"]
    limiter = make_reference_limiter(typed("controller_node", scenario.controller))
    zs, zdds, prev = [], [], None
    for kk in range(steps + 1):
        z = tuple(float(v) for v in z_d_at(kk * int(round(T * 1e9)) / 1e9))
        if limiter is not None:
            z = limiter.step(z, T)
        zs.append(z)
        zdds.append(reference_derivative(z, prev, T, lim))
        prev = z
    return zs, zdds


def batch_setup(scenario, controller: str, table: dict, n: int, duration, t_end) -> tuple:
    """``(plants, controllers, steps, t_end)`` of a batch (both engines start here)."""
    plants = BatchPlants(scenario.plant, table, n)
    ctrl = BatchControllers(dict(scenario.controller, controller=controller), n)
    N = n_steps(duration if duration is not None else scenario.trajectory["duration"],
                plants.T)
    return plants, ctrl, N, (N * plants.T if t_end is None else t_end)


def window_masks(steps: int, period_ns: int, t_end: float) -> tuple:
    """Which steps each metric window and the chattering sum take (all runs alike).

    Returns ``(names, in_window, chattering)``: the :data:`PAPER_WINDOWS` names,
    a ``(windows, steps + 1)`` boolean array (``a - 1e-9 <= t < b - 1e-9``, as
    the metrics of a single run) and a ``(steps + 1,)`` one (``t < t_end - 1e-9``:
    the profile's time).  Both engines read these.
    """
    t = np.array([kk * period_ns / 1e9 for kk in range(steps + 1)])
    names = tuple(PAPER_WINDOWS)
    inwin = np.array([(t >= a - 1e-9) & (t < b - 1e-9)
                      for a, b in (PAPER_WINDOWS[k] for k in names)]).reshape(len(names), -1)
    return names, inwin, t < t_end - 1e-9


def chattering_span(chat, period_ns: int) -> float:
    """Time [s] from the first to the last step the chattering sums (NaN for under two)."""
    rows = np.flatnonzero(chat)
    if len(rows) < 2:
        return math.nan
    return rows[-1] * period_ns / 1e9 - rows[0] * period_ns / 1e9


def simulate_batch(scenario, controller: str, table: dict, n: int,
                   duration: float | None = None, ideal_end=None, t_end: float | None = None,
                   progress=None, engine: str | None = None) -> dict:
    """Run ``n`` closed loops of ``scenario`` with the plant constants of ``table``.

    ``table``: ``{plant parameter: (n,) or (n, 3) values}`` for names in
    :data:`PERTURBABLE` (others as in the scenario).  Returns per-run arrays:
    ``final_x``, ``final_y``, ``final_theta``, and the accumulated metrics
    (:func:`run_metrics` turns one run's into a metrics dict).
    ``progress(steps_done)`` is called every 500 steps.  ``engine``: ``numba``
    (the compiled twin, :mod:`twomr_sim.engine.batch_jit`), ``numpy`` (this
    module's arrays) or None for :func:`twomr_sim.engine.batch_jit.engine`'s
    choice; both give the same numbers.
    """
    from . import batch_jit
    if (engine or batch_jit.engine()) == "numba":
        return batch_jit.simulate_batch_jit(scenario, controller, table, n, duration,
                                            ideal_end, t_end, progress)
    plants, ctrl, N, t_end = batch_setup(scenario, controller, table, n, duration, t_end)
    T = plants.T
    zs, zdds = batch_reference(scenario, N, T)
    names, inwin, chat = window_masks(N, plants.period_ns, t_end)
    acc = {name: {"sum2": [np.zeros(n) for _ in range(3)], "count": 0,
                  "smax": [np.zeros(n) for _ in range(3)], "a_first": None,
                  "a_max": None, "ab": PAPER_WINDOWS[name]} for name in names}
    tv = [np.zeros(n) for _ in range(3)]
    u_prev = None
    a_max_run = None
    for kk in range(N + 1):
        pose, twist = plants.measure()
        u, e, sigma, a_used = ctrl.update(twist, zs[kk], zdds[kk], T)
        for wi, w in enumerate(acc.values()):
            if not inwin[wi, kk]:
                continue
            w["count"] += 1
            for i in (0, 1, 2):
                w["sum2"][i] += e[i] * e[i]
                if sigma is not None:
                    w["smax"][i] = np.maximum(w["smax"][i], np.abs(sigma[i]))
            if a_used is not None:
                if w["a_first"] is None:
                    w["a_first"] = a_used[2].copy()
                w["a_max"] = a_used[2].copy() if w["a_max"] is None else \
                    np.maximum(w["a_max"], a_used[2])
        if a_used is not None:
            a_max_run = a_used[2].copy() if a_max_run is None else \
                np.maximum(a_max_run, a_used[2])
        if chat[kk]:                          # chattering over the profile, as metrics do
            if u_prev is not None:
                for i in (0, 1, 2):
                    tv[i] += np.abs(u[i] - u_prev[i])
            u_prev = u
        if kk < N:
            plants.step(u)
        if progress is not None and kk % 500 == 0:
            progress(kk)
    span = chattering_span(chat, plants.period_ns)
    out = {"final_x": pose[0], "final_y": pose[1], "final_theta": pose[2],
           "chattering": [x / span for x in tv], "a_hat_w_max": a_max_run,
           "windows": acc, "n": n, "controller": controller, "t_rows": (0.0, N * T, T)}
    if ideal_end is not None:
        out["final_distance"] = np.hypot(pose[0] - ideal_end[0], pose[1] - ideal_end[1])
    return out


def run_metrics(batch: dict, r: int) -> dict:
    """Run ``r``'s metrics in the form :func:`twomr_sim.analysis.claims.evaluate` reads."""
    chs = ("vx", "vy", "w")
    windows = {}
    t_first, t_last, period = batch["t_rows"]
    for name, w in batch["windows"].items():
        m = {"samples": w["count"], "covered": covers(t_first, t_last, period, *w["ab"])}
        for i, ch in enumerate(chs):
            m["rms_e_" + ch] = float(np.sqrt(w["sum2"][i][r] / w["count"])) if w["count"] \
                else None
            m["max_sigma_" + ch] = float(w["smax"][i][r]) if batch["controller"] != "pid" \
                else None
        m["a_hat_w_first"] = float(w["a_first"][r]) if w["a_first"] is not None else None
        m["a_hat_w_max"] = float(w["a_max"][r]) if w["a_max"] is not None else None
        windows[name] = m
    out = {"windows": windows, "chattering_index": [float(c[r]) for c in batch["chattering"]]}
    if "final_distance" in batch:
        out["final_distance_to_ideal_end"] = float(batch["final_distance"][r])
    return out
