"""The compiled twin of :mod:`twomr_sim.engine.batch_numpy`: a batch step in one numba kernel.

Pure module (numpy; numba is imported only when the kernel is first asked
for).  :func:`simulate_batch_jit` takes the arguments of
:func:`twomr_sim.engine.batch.simulate_batch` and returns the same dict.  The
constants come from the same objects the numpy batch builds (its ``BatchPlants``
and ``BatchControllers``, which take them from the single-run code), the plant's
right-hand side is :func:`twomr_control.robot.rhs.rhs_layout` compiled as it is
(not a copy) but with the vectorizable ``atan``, ``sin`` and ``cos`` of
:mod:`twomr_sim.engine.vmath` (within 2 ulp of the C library's), and the
per-step arithmetic repeats the numpy batch's operation for operation,
without fast-math: RK4 sub-steps
under a zero-order hold, the motor driver's dead band and slew limit, the
encoders' trapezoidal rim travel and counts, the odometry delay line, the
noise stream (the same ``default_rng(noise_seed)`` rows, drawn here in
numpy and handed to the kernel), the twist estimators (low-pass, observer
with its delay), friction compensation, the three laws with the common-factor
voltage limit, anti-windup and the adaptive law, and the metrics the claims
need.  ``test_batch_jit.py`` holds it equal to the numpy batch and to single
runs (final position within 1e-9 m) for the three laws and the real-base
options.

The driver sorts the runs by their number of RK4 sub-steps (the kernel
vectorizes the plant over blocks of runs that share it), splits them into
one slice of about equal work per thread (:func:`set_threads`; the kernel
releases the GIL) and runs the kernel over a span of steps at a time, so a
progress callback can be called between spans; all state lives in arrays
between spans, and the results come back in the caller's order.  The kernel
is compiled once per machine (15-30 s) and cached beside its file
(``__pycache__``); loading the cache costs 0.5-1 s per process.

:func:`engine` chooses it: ``TWOMR_BATCH_ENGINE`` (or ``twomr montecarlo
--engine``) ``auto`` (default: numba when importable), ``numba`` (an error
says how to install it when missing) or ``numpy`` (the fallback; the same
numbers to 1e-9 m).
"""

from __future__ import annotations

import importlib.util
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from twomr_control.laws.estimators import LowPass, low_pass_gains
from twomr_control.parameters.typed import typed

from .batch_numpy import batch_reference, batch_setup
from .windows import PAPER_WINDOWS, chattering_span, window_masks

__all__ = ["ENV", "engine", "available", "set_threads", "simulate_batch_jit"]

ENV = "TWOMR_BATCH_ENGINE"
#: Most steps the kernel runs between two progress calls [-].
SPAN = 500
#: Most noise rows (runs x steps) drawn for one span [-]: 6 doubles each.
NOISE_ROWS = 1_000_000

# index layout of the kernel's constant arrays (names for the reader; the kernel
# reads them by these numbers)
_F_PAPER, _F_KIND, _F_PSI, _F_ADAPT, _F_LAW, _F_FRIC, _F_MEAS, _F_COMP, _F_EST, \
    _F_ODELAY, _F_PDELAY, _F_COUNT, _F_NOISY, _F_SENSOR = range(14)
_S_LIM, _S_FSCALE, _S_FK, _S_Q, _S_DB, _S_SLEW, _S_T, _S_TON, _S_TOFF = range(9)
_V_KP, _V_KI, _V_KD, _V_RHO, _V_DELTA, _V_RATE, _V_DZ, _V_AMIN, _V_AMAX, _V_LEAK, _V_LP, \
    _V_L1, _V_L2 = range(13)
_M_A, _M_B, _M_FJ, _M_OA, _M_OB, _M_J, _M_JINV = range(7)
_threads = os.cpu_count() or 1
_KINDS = {"pid": 0, "ismc": 1, "aismc": 2}


def engine(asked: str | None = None) -> str:
    """Return the batch engine to use: ``numba`` or ``numpy``.

    ``asked`` (``--engine``), else ``TWOMR_BATCH_ENGINE``, else ``auto``: numba
    when it can be imported.  ``numba`` with numba missing and any other value
    are a ValueError that says what to do.
    """
    value = (asked if asked is not None else os.environ.get(ENV, "auto")).strip().lower() \
        or "auto"
    if value not in ("auto", "numba", "numpy"):
        raise ValueError(f"{ENV}={value!r}: use auto, numba or numpy")
    if value == "numpy":
        return "numpy"
    if available():
        return "numba"
    if value == "numba":
        raise ValueError(f"{ENV}=numba but numba is not installed: pip install numba "
                         f"(requirements/optional.txt), or set {ENV}=numpy")
    return "numpy"


def available() -> bool:
    """Return True when numba is installed (it is not imported, nothing is compiled)."""
    return importlib.util.find_spec("numba") is not None


def set_threads(workers: int) -> None:
    """Run the kernel on ``workers`` threads from now on (default: one per core)."""
    global _threads
    _threads = max(1, int(workers))


def _build():
    """Return the kernel (compiled or loaded from the cache on first call); False without numba."""
    if not available():
        return False
    from .batch_kernel import kernel
    return kernel


def _vec3(v) -> np.ndarray:
    return np.asarray(v, float).reshape(3)


def _constants(plants, ctrl, T: float):
    """Return the kernel's flag, scalar, vector and matrix arrays (from the batch's objects)."""
    kind = _KINDS[ctrl.kind]
    smc = kind != 0
    adaptive = smc and ctrl.adaptive is not None
    est = ctrl.estimator
    est_kind = 0 if est is None else (1 if isinstance(est, LowPass) else 2)
    fr = ctrl.friction
    F = np.array([plants.paper, kind, ctrl.psi_kind if smc else 0, adaptive,
                  1 if adaptive and ctrl.adaptive.law != "abs" else 0,
                  0 if fr is None else (1 if fr.source == "reference" else 2),
                  2 if ctrl.pose_lag is not None else ctrl.integrate_measured,
                  ctrl.compensate_disturbance, est_kind,
                  est.delay_steps if est_kind == 2 else 0, plants.delay_steps,
                  bool(plants.count_length), plants.noisy, plants.sensor_model],
                 dtype=np.int64)
    S = np.array([ctrl.lim, fr.scale if fr else 0.0, fr.k if fr else 0.0,
                  plants.count_length or 1.0, plants.dead_band, plants.slew_step, T,
                  plants.t_on, plants.t_off], float)
    zero = (0.0, 0.0, 0.0)
    law = ctrl.adaptive if adaptive else None
    lp = low_pass_gains(est.bandwidth, T) if est_kind == 1 else zero
    l1, l2 = est.gains(T) if est_kind == 2 else (zero, zero)
    V = np.array([_vec3(x) for x in (
        ctrl.kp if not smc else zero, ctrl.ki if not smc else zero,
        ctrl.kd if not smc else zero, ctrl.rho if smc else zero,
        ctrl.delta if smc else (1.0, 1.0, 1.0),
        law.rate if law else zero, law.dead_zone if law else zero,
        law.a_min if law else zero, law.a_max if law else zero,
        law.leakage if law else zero, lp, l1, l2)])
    eye = np.eye(3)
    M = np.array([np.asarray(ctrl.A, float), np.asarray(ctrl.B, float),
                  np.asarray(fr.J, float) if fr else eye,
                  np.asarray(est.A, float) if est_kind == 2 else eye,
                  np.asarray(est.B, float) if est_kind == 2 else eye,
                  np.asarray(plants.J, float), np.asarray(plants.Jinv, float)])
    return F, S, V, M


def _plant_constants(plants) -> np.ndarray:
    """Return the plants' ``c``, a row per run.

    The constants of :func:`twomr_control.robot.rhs.body_rhs_constants`.
    """
    n = plants.n

    def col(v):
        return np.broadcast_to(np.asarray(v, float), (n,))
    return np.ascontiguousarray(np.stack([col(v) for v in plants.c], axis=1))


def _parts(nsub: np.ndarray, threads: int) -> list:
    """Return ``[(a, b), ...]``: slices of the runs, one per thread, of about equal work.

    A run's work is taken as its RK4 sub-steps plus two (its law and sensors).
    """
    n = len(nsub)
    work = np.cumsum(nsub + 2.0)
    k = min(n, threads)
    cuts = [0, *(int(np.searchsorted(work, work[-1] * i / k)) + 1 for i in range(1, k)), n]
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _spans(kernel, pool, parts, span, N, plants, rngs, shared, per_run, progress) -> None:
    """Run the kernel over all steps, ``span`` at a time, each part of the runs in a thread.

    The noise of a span is drawn run by run from the runs' own generators
    ``rngs`` (the rows ``Plant.measure`` would draw), so it does not depend on
    the split, by the thread of the part (numpy's generators release the GIL),
    into an array of (steps, runs, 6): the kernel reads one step's rows
    together.
    """
    quiet = np.zeros((1, 1, 6))                 # not read when no run is noisy

    def part(ab, k0, k1):
        a, b = ab
        noise = quiet
        if plants.noisy:
            noise = np.empty((k1 - k0, b - a, 6))
            for i, g in enumerate(rngs[a:b]):
                noise[:, i] = g.standard_normal((k1 - k0, 6))
        runs = tuple(x[a:b] for x in per_run)
        kernel(k0, k1, N, plants.period_ns, *shared[:4], *runs[:3], *shared[4:], noise,
               *runs[3:])
    for k0 in range(0, N + 1, span):
        k1 = min(N + 1, k0 + span)
        if pool is None:
            part(parts[0], k0, k1)
        else:
            list(pool.map(part, parts, [k0] * len(parts), [k1] * len(parts)))
        if progress is not None:
            progress(k0)


def simulate_batch_jit(scenario, controller: str, table: dict, n: int,
                       duration: float | None = None, ideal_end=None,
                       t_end: float | None = None, progress=None) -> dict:
    """:func:`twomr_sim.engine.batch.simulate_batch` run by the compiled kernel.

    Same arguments and the same returned dict (the numpy batch's, to 1e-9 m).
    ``progress(steps_done)`` is called every :data:`SPAN` steps.  Raises
    RuntimeError when numba is not installed.
    """
    kernel = _build()
    if not kernel:
        raise RuntimeError("the compiled batch needs numba: pip install numba "
                           "(requirements/optional.txt), or use the numpy engine")
    plants, ctrl, N, t_end = batch_setup(scenario, controller, table, n, duration, t_end)
    T = plants.T
    zs, zdds = (np.ascontiguousarray(np.asarray(a, float))
                for a in batch_reference(scenario, N, T))
    F, S, V, M = _constants(plants, ctrl, T)
    pc = _plant_constants(plants)
    nsub = np.broadcast_to(np.asarray(plants.n_sub, np.int64), (n,)).copy()
    hs = plants.T / nsub.astype(float)
    names, inwin, chat = window_masks(N, plants.period_ns, t_end)
    wfirst = np.array([int(np.argmax(m)) if m.any() else -1 for m in inwin], np.int64)
    pv = typed("plant_node", scenario.plant)
    xs = np.tile(np.array([*pv.initial_pose, *pv.initial_twist], float), (n, 1))
    enc = np.zeros((n, 9))
    pd = plants.delay_steps
    phist = np.zeros((n, pd + 1, 6))
    phist[:, 0, :3] = xs[:, :3]
    phist[:, 0, 3:] = 0.0 if plants.count_length else xs[:, 3:]
    # the law's state per run: integral (or pose error) 0:3, a_hat 3:6, the PI's previous
    # twist 6:9, the model input 9:12, the reference pose (integral_error pose) 12:15
    ctl = np.zeros((n, 15))
    if ctrl.kind != "pid":
        ctl[:, 3:6] = np.asarray(ctrl.a_hat, float).T
    est = np.zeros((n, 6))
    ohist = np.zeros((n, int(F[_F_ODELAY]) + 1, 3))
    W = len(names)
    sum2, smax = np.zeros((n, W, 3)), np.zeros((n, W, 3))
    afirst, amax, amaxrun = np.zeros((n, W)), np.zeros((n, W)), np.zeros((n, 3))
    tv, pose = np.zeros((n, 6)), np.zeros((n, 3))
    pn = np.ascontiguousarray(plants.pn, float).reshape(n, 3)
    tn = np.ascontiguousarray(plants.tn, float).reshape(n, 3)
    span = max(1, min(SPAN, NOISE_ROWS // n))      # the noise of a span stays ~50 MB
    # runs with the same number of sub-steps side by side (the kernel's blocks share
    # their longest), put back in the caller's order at the end
    order = np.argsort(nsub, kind="stable")
    per_run = tuple(np.ascontiguousarray(a[order]) for a in (
        pc, nsub, hs, pn, tn, xs, enc, phist, ctl, est, ohist, sum2, smax, afirst, amax,
        amaxrun, tv, pose))
    rngs = [plants.rngs[i] for i in order] if plants.noisy else None
    parts = _parts(per_run[1], _threads)
    pool = ThreadPoolExecutor(len(parts)) if len(parts) > 1 else None
    try:
        _spans(kernel, pool, parts, span, N, plants, rngs,
               (F, S, V, M, zs, zdds, inwin, wfirst, chat), per_run, progress)
    finally:
        if pool is not None:
            pool.shutdown()
    back = np.empty_like(order)
    back[order] = np.arange(n)
    sum2, smax, afirst, amax, amaxrun, tv, pose = (a[back] for a in per_run[11:])
    true = per_run[5][back]               # the plant's state at the last row
    adaptive = bool(F[_F_ADAPT])
    span = chattering_span(chat, plants.period_ns)
    acc = {}
    for wi, name in enumerate(names):
        count = int(inwin[wi].sum())
        acc[name] = {"sum2": [sum2[:, wi, i].copy() for i in range(3)], "count": count,
                     "smax": [smax[:, wi, i].copy() for i in range(3)],
                     "a_first": afirst[:, wi].copy() if adaptive and count else None,
                     "a_max": amax[:, wi].copy() if adaptive and count else None,
                     "ab": PAPER_WINDOWS[name]}
    out = {"final_x": pose[:, 0].copy(), "final_y": pose[:, 1].copy(),
           "final_theta": pose[:, 2].copy(),
           "chattering": [tv[:, i] / span for i in range(3)],
           "a_hat_w_max": amaxrun[:, 2].copy() if adaptive else None,
           "a_hat_max": amaxrun.copy() if adaptive else None,
           "windows": acc, "n": n, "controller": controller, "t_rows": (0.0, N * T, T)}
    out["true_final_x"], out["true_final_y"] = true[:, 0].copy(), true[:, 1].copy()
    if ideal_end is not None:          # the true pose's, as metrics.compute measures it
        out["final_distance"] = np.hypot(true[:, 0] - ideal_end[0], true[:, 1] - ideal_end[1])
    return out
