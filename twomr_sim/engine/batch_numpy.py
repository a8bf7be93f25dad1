"""The numpy batch engine: many closed-loop runs at once, every state an array over the runs.

Pure module (numpy).  A batch is ``N`` runs of one scenario that differ in the
plant's constants, disturbance and sensor noise (the controller keeps its
nominal model: the robustness the paper's claims are about).  Every step
repeats the single-run code's arithmetic operation for operation: the plants of
:mod:`twomr_sim.engine.batch_plants`, the law of :mod:`twomr_control.laws.law` (its
functions on ``(N,)`` arrays, the three element-wise rules by their twins there), and
:class:`twomr_control.laws.sliding_mode.SlidingModeController` and
:class:`~twomr_control.laws.pid.PidController` (voltage limit by one
common factor, anti-windup, the adaptive law, the twist estimator of
:mod:`twomr_control.laws.estimators` run on the arrays as it is).
``test_montecarlo.py`` checks a batch against ``simulate`` run by run.  No time
series are kept: the metrics the claims need are accumulated as the runs go.
:func:`batch_setup` and :func:`batch_reference` are where both engines start
(:mod:`twomr_sim.engine.batch_jit` is the compiled twin);
:func:`twomr_sim.engine.batch.simulate_batch` chooses between them.
"""

from __future__ import annotations

import numpy as np

from twomr_control.laws import law
from twomr_control.robot.kinematics import pose_as_published
from twomr_control.laws.controller_base import integrated_error, model_input, reference_derivative
from twomr_control.laws.controllers import make_controller, make_reference_limiter
from twomr_control.parameters.typed import typed

from .batch_plants import BatchPlants
from .simulator import n_steps, reference_sampler
from .windows import PAPER_WINDOWS, chattering_span, window_masks

__all__ = ["BatchControllers", "batch_reference", "batch_setup", "simulate_batch_numpy"]


class BatchControllers:
    """N copies of one control law (same gains and nominal model), state per run."""

    def __init__(self, values, n: int):
        ref = make_controller(values)          # the single-run object: its constants
        self.kind = typed("controller_node", values).controller
        self.A = ref.a_mat
        self.B = ref.b_inv
        self.lim = ref.voltage_limit
        #: N, the wheels; their voltages by the single run's choice of three-wheel or N forms
        self.wheels = ref.n_wheels
        self.volts_of, self.add_volts = ref.volts_of, ref.add_volts
        self.ie = [np.zeros(n), np.zeros(n), np.zeros(n)]
        # the twist estimator (twist_filter) is the single-run object itself: its
        # update is per-channel arithmetic that runs unchanged on (N,) arrays
        self.estimator, self.u_prev = ref.estimator, None
        # friction compensation (eq. 11's u_f): the single-run object, its formula on the
        # reference (floats, the same for every run) or on the (N,) estimated twists
        self.friction = ref.friction
        self.integrate_measured = ref.integrate_measured
        # integral_error pose: the reference pose per run (started at the first measured
        # pose), the references it lags by (PoseIntegral's rules; a batch never holds)
        self.pose_lag = None if ref.pose_integral is None else ref.pose_integral.lag
        self.pose_d, self.z_d_hist = None, []
        self.compensate_disturbance = getattr(ref, "compensate_disturbance", False)
        if self.kind == "pid":
            self.kp, self.ki, self.kd = ref.kp, ref.ki, ref.kd
            self.zp = None
        else:
            self.rho, self.delta, self.psi_kind = ref.rho, ref.delta, ref.psi_kind
            self.adaptive = ref.adaptive
            self.a_hat = [np.full(n, a) for a in ref.a_hat]

    def update(self, z, z_d, zdd, dt, pose=None):
        """One step for all runs: ``(u, e, sigma, a_used)`` (sigma, a_used None for PID).

        ``pose``: the measured poses, read with ``integral_error: pose`` only.
        """
        u, e, sigma, a_used, uf = self._law(self._estimate(z, dt), z, z_d, zdd, dt, pose)
        self.u_prev = model_input(u, uf)
        return u, e, sigma, a_used

    def _estimate(self, z, dt):
        """``z_hat`` as the single-run law gets it (``BodyTwistController._estimate``)."""
        if self.estimator is None:
            return z
        return self.estimator.update(z, self.u_prev, dt)

    def _integral(self, pose):
        """Return the integral term: ``ie``, or the pose error (PoseIntegral.error per run).

        The pose functions run per run on floats, as the single run calls them
        (math's cos and sin, not numpy's, which differ by an ulp: the pose
        integral carries such a difference to micrometres over a U-turn).
        """
        if self.pose_lag is None:
            return self.ie
        poses = [pose_as_published(p) for p in zip(*pose)]
        if self.pose_d is None:
            self.pose_d = poses                                     # E = 0 at the start
        return _columns([law.pose_error(d, p) for d, p in zip(self.pose_d, poses)])

    def _advance_pose(self, z_d, z_measured, dt, sat) -> None:
        """PoseIntegral.advance per run: the lagged reference, or the twist if limited."""
        self.z_d_hist.append(tuple(float(v) for v in z_d))
        lagged = self.z_d_hist.pop(0) if len(self.z_d_hist) > self.pose_lag else \
            (0.0, 0.0, 0.0)
        zm = list(zip(*(np.broadcast_to(v, sat.shape) for v in z_measured)))
        self.pose_d = [law.reference_pose_step(d, zm[r] if sat[r] else lagged, dt)
                       for r, d in enumerate(self.pose_d)]

    def _law(self, z, z_measured, z_d, zdd, dt, pose=None):
        """Run the single run's law on the arrays: :mod:`twomr_control.laws.law`'s functions."""
        ie = self._integral(pose)
        e = law.tracking_error(z_d, z)                                   # eq. 14
        uf = None
        if self.kind == "pid":
            zp = self.zp if self.zp is not None else z
            u_fb = self.volts_of(self.B, law.pid_acceleration(self.kp, self.ki, self.kd,
                                                              e, ie, z, zp, dt))
            if self.friction is not None:
                uf = self.friction.volts(z, z_d)
                u_fb = self.add_volts(uf, u_fb)
            u, sat = law.limit_array(u_fb, self.lim)
            sigma = a_used = None
            self.zp = z
        else:
            rho, k = self.rho, self.a_hat
            sigma = law.sliding_variable(e, ie, rho)                     # eq. 15
            acc_eq = law.equivalent_acceleration(zdd, self.A, z, e, rho)  # eq. 17
            if self.compensate_disturbance:
                dh = self.estimator.d_hat
                acc_eq = (acc_eq[0] - dh[0], acc_eq[1] - dh[1], acc_eq[2] - dh[2])
            acc_sw = [k[i] * law.switching_array(self.psi_kind, sigma[i] / self.delta[i])
                      for i in (0, 1, 2)]                                # eqs. 18 / 20
            u_eq = self.volts_of(self.B, acc_eq)
            if self.friction is not None:
                uf = self.friction.volts(z, z_d)
                u_eq = self.add_volts(u_eq, uf)
            u_sw = self.volts_of(self.B, acc_sw)
            u, sat = law.limit_array(self.add_volts(u_eq, u_sw), self.lim)
            a_used = k
        keep = ~sat                                                      # anti-windup
        if self.pose_lag is not None:
            self._advance_pose(z_d, z_measured, dt, sat)
            self.ie = list(ie)
        else:
            ei = integrated_error(self.integrate_measured, e, z_measured, z_d)
            new = law.integral_step(ie, ei, dt)
            self.ie = [np.where(keep, new[i], ie[i]) for i in (0, 1, 2)]
        if self.kind != "pid" and self.adaptive is not None:             # eqs. 19-20
            g = self.adaptive
            a = law.adapt_array(k, sigma, dt, g.rate, g.dead_zone, g.law != "abs", g.leakage,
                                g.a_min, g.a_max)
            self.a_hat = [np.where(keep, a[i], k[i]) for i in (0, 1, 2)]
        elif self.kind != "pid":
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
    ctrl = BatchControllers(scenario.controller.replace(controller=controller), n)
    N = n_steps(duration if duration is not None else scenario.trajectory["duration"],
                plants.T)
    return plants, ctrl, N, (N * plants.T if t_end is None else t_end)


def simulate_batch_numpy(scenario, controller: str, table: dict, n: int,
                         duration: float | None = None, ideal_end=None,
                         t_end: float | None = None, progress=None) -> dict:
    """:func:`twomr_sim.engine.batch.simulate_batch` on numpy arrays (same arguments, same dict).

    ``progress(steps_done)`` is called every 500 steps.
    """
    plants, ctrl, N, t_end = batch_setup(scenario, controller, table, n, duration, t_end)
    T = plants.T
    zs, zdds = batch_reference(scenario, N, T)
    names, inwin, chat = window_masks(N, plants.period_ns, t_end)
    acc = {name: {"sum2": [np.zeros(n) for _ in range(3)], "count": 0,
                  "smax": [np.zeros(n) for _ in range(3)], "a_first": None,
                  "a_max": None, "ab": PAPER_WINDOWS[name]} for name in names}
    tv = [np.zeros(n) for _ in range(plants.wheels)]
    u_prev = None
    a_max_run = None
    for kk in range(N + 1):
        pose, twist = plants.measure()
        u, e, sigma, a_used = ctrl.update(twist, zs[kk], zdds[kk], T, pose)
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
            now = np.column_stack([np.broadcast_to(a, (n,)) for a in a_used])
            a_max_run = now.copy() if a_max_run is None else np.maximum(a_max_run, now)
        if chat[kk]:                          # chattering over the profile, as metrics do
            if u_prev is not None:
                for i in range(plants.wheels):
                    tv[i] += np.abs(u[i] - u_prev[i])
            u_prev = u
        if kk < N:
            plants.step(u)
        if progress is not None and kk % 500 == 0:
            progress(kk)
    span = chattering_span(chat, plants.period_ns)
    out = {"final_x": pose[0], "final_y": pose[1], "final_theta": pose[2],
           "chattering": [x / span for x in tv],
           "a_hat_w_max": None if a_max_run is None else a_max_run[:, 2].copy(),
           "a_hat_max": a_max_run,
           "windows": acc, "n": n, "controller": controller, "t_rows": (0.0, N * T, T)}
    true = plants.x                       # the plant's state at the last row
    out["true_final_x"], out["true_final_y"] = np.array(true[0]), np.array(true[1])
    if ideal_end is not None:          # the true pose's, as metrics.compute measures it
        out["final_distance"] = np.hypot(true[0] - ideal_end[0], true[1] - ideal_end[1])
    return out


def _columns(rows) -> tuple:
    """Return ``[(a, b, c), ...]`` per run as the three ``(N,)`` arrays of the batch."""
    a = np.array(rows, dtype=float).reshape(-1, 3)
    return a[:, 0], a[:, 1], a[:, 2]
