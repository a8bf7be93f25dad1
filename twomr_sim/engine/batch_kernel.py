"""The numba kernel of the compiled batch (:mod:`twomr_sim.engine.batch_jit` drives it).

Imports numba, so it is imported only when the compiled engine runs (a
``twomr`` command that does not simulate a batch does not pay numba's import).
Every function is compiled once per machine and cached beside this file
(``__pycache__``).  The kernel releases the GIL; the driver runs it on slices
of the runs in threads.  (``parallel=True`` with ``prange`` ran as fast but
took four times longer to compile: 58 s against 16 s here.)

Per control period the kernel first runs each run's measurement, estimator,
law, metrics and motor driver (one run after another: branchy, cheap), then
the plant's RK4 sub-steps of :data:`~.batch_lanes.BLOCK` runs at a time, one
SIMD lane per run (:mod:`twomr_sim.engine.batch_lanes`: the plant's
right-hand side is :func:`twomr_control.robot.rhs.rhs_layout` itself, compiled
with :mod:`twomr_sim.engine.vmath`, and its RK4
:func:`twomr_sim.engine.integrator.rk4_step6` itself).  The law is
:mod:`twomr_control.laws.law`'s functions compiled, the twist estimators
:mod:`twomr_control.laws.estimators`' step functions, the friction compensation
:func:`twomr_control.laws.controller_base.friction_compensation` and the motor
driver :func:`twomr_sim.engine.plant.motor_driver` (the single run's
operations in its order); what is left here is the bookkeeping of the
arrays: the delay lines, the voltage history, the encoder counts and the
metrics' accumulators, as :mod:`twomr_sim.engine.batch_numpy` keeps them.
Measured on a Zen 3 core (4 lanes of AVX2): a 50-s paper run of the default
study takes about 7.5 ms of one core, about 5 ms of it the plant (80-120 ns
per run and RK4 sub-step).  The index layout of the constant
arrays ``F``, ``S``, ``V``, ``M`` is written down in
:func:`twomr_sim.engine.batch_jit._constants`.

numba's cache sees a change in this file only, not in the functions the
kernel compiles from others (``batch_lanes``, ``vmath``, ``model``,
``integrator``, ``law``, ``kinematics``, ``estimators``, ``controller_base``,
``plant``): the kernel's cached name carries a
digest of those files (:data:`SOURCES_DIGEST`), so an edited model is
compiled afresh, not run from a stale cache (the old files stay in
``__pycache__``, about 1 MB a set).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from twomr_control.laws import controller_base, estimators, law
from twomr_control.robot import kinematics, model
from twomr_control.robot import rhs as body_rhs

from . import batch_lanes, integrator, plant, vmath
from .batch_lanes import (BLOCK, P_H, P_NSUB, P_ROWS, P_U, VECTOR, X_RIM, X_ROWS, X_TRAVEL,
                          cached, lane_of, substeps, substeps_quiet)
from .rebind import sources_digest, with_globals

__all__ = ["SOURCES_DIGEST", "kernel"]

#: The first 12 hex digits of the SHA-256 of the other files whose functions the
#: kernel compiles, in the kernel's cached name (numba checks this file only).
SOURCES_DIGEST = sources_digest(vmath, model, body_rhs, integrator, law, kinematics,
                                batch_lanes, estimators, controller_base, plant)

_jit = numba.njit(cache=True)
_quiet = _jit(integrator.quiet_period)


def _law_compiled(f, **names):
    """``law``'s function ``f`` compiled as it is, the law functions it calls ``names``."""
    return _jit(with_globals(f, **names))


# the law (twomr_control.laws.law) compiled: its functions themselves, not copies
_tracking_error = _jit(law.tracking_error)
_sliding_variable = _jit(law.sliding_variable)
_equivalent_acceleration = _jit(law.equivalent_acceleration)
_body_volts = _jit(law.body_volts)
_pid_acceleration = _jit(law.pid_acceleration)
_limit = _jit(law.limit)
_integral_step = _jit(law.integral_step)
_switching_acceleration = _law_compiled(law.switching_acceleration,
                                        switching=_jit(law.switching))
_adapt = _law_compiled(law.adapt, _adapt1=_jit(law._adapt1))
_pose_error = _law_compiled(law.pose_error, wrap_angle=_jit(law.wrap_angle))
_reference_pose_step = _jit(law.reference_pose_step)
# the odometry's pose as the node reads it from the message (simulator.simulate's too)
_pose_as_published = _law_compiled(kinematics.pose_as_published,
                                   yaw_quaternion=_jit(kinematics.yaw_quaternion),
                                   quaternion_yaw=_jit(kinematics.quaternion_yaw))


# the twist estimators' steps, the friction compensation and the motor driver:
# the single run's functions compiled
_low_pass_step = _jit(estimators.low_pass_step)
_observer_predict = _jit(estimators.observer_predict)
_observer_correct = _jit(estimators.observer_correct)
_motor_driver = _law_compiled(plant.motor_driver,
                              dead_band_volts=_jit(plant.dead_band_volts),
                              slew_volts=_jit(plant.slew_volts))


def _scalar_atan(x):
    """``math.atan``: what :func:`twomr_control.robot.model.friction_volts` calls on a float."""
    return math.atan(x)


_friction_compensation = _law_compiled(
    controller_base.friction_compensation,
    friction_volts=_law_compiled(model.friction_volts, _atan=_jit(_scalar_atan)))


@_jit
def _matrix(M):
    """Return a 3x3 array as the 3-tuple of 3-tuples the law's functions take."""
    return ((M[0, 0], M[0, 1], M[0, 2]), (M[1, 0], M[1, 1], M[1, 2]),
            (M[2, 0], M[2, 1], M[2, 2]))


def _kernel(k0, k1, n_steps, period_ns, F, S, V, M, pc, nsub, hs, zs, zdds, inwin, wfirst, chat,
            noise, pn, tn, xs, enc, phist, ctl, est, ohist,
            sum2, smax, afirst, amax, amaxrun, tv, pose_out):
    """Advance the runs of these arrays through steps ``k0 .. k1 - 1`` of ``n_steps``.

    Per step, as :func:`twomr_sim.engine.batch_numpy.simulate_batch_numpy`: for each run
    measure (delay line, noise rows ``noise[kk - k0]``), estimate, the law,
    the metrics and the motor driver; then the plant's period, :data:`BLOCK`
    runs at a time (skipped at ``kk == n_steps``).  All state is in the arrays
    after ``pc`` (updated in place).
    """
    n = xs.shape[0]
    kind, psik, adaptive, decay = F[1], F[2], F[3] == 1, F[4] == 1   # F[0]: any layout here
    fric, meas, comp, estk, od, pd = F[5], F[6] == 1, F[7] == 1, F[8], F[9], F[10]
    posei = F[6] == 2                   # integral_error pose: the reference pose in ctl[12:15]
    counting, noisy, sensor = F[11] == 1, F[12] == 1, F[13] == 1
    lim, fscale, fk, q, db, slew, T = S[0], S[1], S[2], S[3], S[4], S[5], S[6]
    t_on, t_off = S[7], S[8]            # the disturbance's window [s]
    A, B, FJ, OA, OB, J, Ji = M[0], M[1], M[2], M[3], M[4], M[5], M[6]
    At, Bt, FJt, OAt, OBt = _matrix(A), _matrix(B), _matrix(FJ), _matrix(OA), _matrix(OB)
    kp, ki, kd, rho, delta = V[0], V[1], V[2], V[3], V[4]
    rate, dz, amin, amax_l, leak = V[5], V[6], V[7], V[8], V[9]
    lp, l1, l2 = (V[10, 0], V[10, 1], V[10, 2]), (V[11, 0], V[11, 1], V[11, 2]), \
        (V[12, 0], V[12, 1], V[12, 2])
    n_win = inwin.shape[0]
    two_pi = 2.0 * math.pi
    nblk = (n + BLOCK - 1) // BLOCK         # the plant's lane arrays (runs innermost)
    P = np.zeros(nblk * P_ROWS * BLOCK)
    X = np.zeros(nblk * X_ROWS * BLOCK)
    for r in range(n):
        for j in range(6):
            X[lane_of(r, j, X_ROWS)] = xs[r, j]
        for j in range(3):
            X[lane_of(r, X_TRAVEL + j, X_ROWS)] = enc[r, j]
        for j in range(pc.shape[1]):
            P[lane_of(r, j, P_ROWS)] = pc[r, j]
        P[lane_of(r, P_H, P_ROWS)] = hs[r]
        P[lane_of(r, P_NSUB, P_ROWS)] = nsub[r]
    for kk in range(k0, k1):
        for r in range(n):
            ix = lane_of(r, 0, X_ROWS)
            x0, x1, x2 = X[ix], X[ix + BLOCK], X[ix + 2 * BLOCK]
            x3, x4, x5 = X[ix + 3 * BLOCK], X[ix + 4 * BLOCK], X[ix + 5 * BLOCK]
            # ---- measure (Plant.measure / BatchPlants.measure)
            if sensor:
                j = max(0, kk - pd) % (pd + 1)
                p0, p1, p2 = phist[r, j, 0], phist[r, j, 1], phist[r, j, 2]
                z0, z1, z2 = phist[r, j, 3], phist[r, j, 4], phist[r, j, 5]
            else:
                p0, p1, p2, z0, z1, z2 = x0, x1, x2, x3, x4, x5
            if noisy:
                g = kk - k0
                p0 = p0 + pn[r, 0] * noise[g, r, 0]
                p1 = p1 + pn[r, 1] * noise[g, r, 1]
                p2 = p2 + pn[r, 2] * noise[g, r, 2]
                z0 = z0 + tn[r, 0] * noise[g, r, 3]
                z1 = z1 + tn[r, 1] * noise[g, r, 4]
                z2 = z2 + tn[r, 2] * noise[g, r, 5]
            pose_out[r, 0], pose_out[r, 1], pose_out[r, 2] = p0, p1, p2
            # ---- estimate (estimators.LowPass / TwistObserver on the arrays)
            if estk == 0:
                v0, v1, v2 = z0, z1, z2
            elif estk == 1:
                if kk == 0:
                    v0, v1, v2 = z0, z1, z2
                else:
                    v0, v1, v2 = _low_pass_step((est[r, 0], est[r, 1], est[r, 2]),
                                                (z0, z1, z2), lp)
                est[r, 0], est[r, 1], est[r, 2] = v0, v1, v2
            else:
                m = kk                       # voltages appended so far (none at step 0)
                if kk > 0:
                    jj = (kk - 1) % (od + 1)
                    ohist[r, jj, 0] = ctl[r, 9]
                    ohist[r, jj, 1] = ctl[r, 10]
                    ohist[r, jj, 2] = ctl[r, 11]
                ln = min(m, od + 1)
                dh = (est[r, 3], est[r, 4], est[r, 5])
                if kk == 0:
                    nh = (z0, z1, z2)
                else:
                    if ln > od:
                        jj = (m - ln) % (od + 1)
                        ut = (ohist[r, jj, 0], ohist[r, jj, 1], ohist[r, jj, 2])
                    else:
                        ut = (0.0, 0.0, 0.0)
                    nu_p = _observer_predict(OAt, OBt, dh, (est[r, 0], est[r, 1], est[r, 2]),
                                             ut, T)
                    nh, dh = _observer_correct(nu_p, dh, (z0, z1, z2), l1, l2)
                    est[r, 3], est[r, 4], est[r, 5] = dh
                est[r, 0], est[r, 1], est[r, 2] = nh
                v = nh
                if od > 0:
                    start = m - ln + 1 if ln > od else m - ln
                    for e_i in range(start, m):
                        jj = e_i % (od + 1)
                        v = _observer_predict(OAt, OBt, dh, v, (ohist[r, jj, 0],
                                              ohist[r, jj, 1], ohist[r, jj, 2]), T)
                v0, v1, v2 = v
            # ---- the law: twomr_control.laws.law's functions, as the single run calls them
            zd = (zs[kk, 0], zs[kk, 1], zs[kk, 2])
            zh = (v0, v1, v2)
            e = _tracking_error(zd, zh)                                  # eq. 14
            e0, e1, e2 = e
            uf0, uf1, uf2 = 0.0, 0.0, 0.0
            if fric != 0:                 # eq. 11's u_f on the reference or the estimate
                uf0, uf1, uf2 = _friction_compensation(FJt, zd if fric == 1 else zh,
                                                       fscale, fk)
            if posei:                     # PoseIntegral.error (started at the first pose)
                pp = _pose_as_published((p0, p1, p2))
                if kk == 0:
                    ctl[r, 12], ctl[r, 13], ctl[r, 14] = pp
                ie = _pose_error((ctl[r, 12], ctl[r, 13], ctl[r, 14]), pp)
            else:
                ie = (ctl[r, 0], ctl[r, 1], ctl[r, 2])
            k = (ctl[r, 3], ctl[r, 4], ctl[r, 5])
            sg = (0.0, 0.0, 0.0)
            if kind == 0:
                if kk == 0:
                    ctl[r, 6], ctl[r, 7], ctl[r, 8] = v0, v1, v2
                acc = _pid_acceleration(kp, ki, kd, e, ie, zh,
                                        (ctl[r, 6], ctl[r, 7], ctl[r, 8]), T)
                w0, w1, w2 = _body_volts(Bt, acc)
                if fric != 0:
                    w0, w1, w2 = uf0 + w0, uf1 + w1, uf2 + w2
                ctl[r, 6], ctl[r, 7], ctl[r, 8] = v0, v1, v2
            else:
                sg = _sliding_variable(e, ie, rho)                       # eq. 15
                q0, q1, q2 = _equivalent_acceleration((zdds[kk, 0], zdds[kk, 1], zdds[kk, 2]),
                                                      At, zh, e, rho)    # eq. 17
                if comp:
                    q0, q1, q2 = q0 - est[r, 3], q1 - est[r, 4], q2 - est[r, 5]
                w0, w1, w2 = _body_volts(Bt, (q0, q1, q2))
                if fric != 0:
                    w0, w1, w2 = w0 + uf0, w1 + uf1, w2 + uf2
                t0, t1, t2 = _body_volts(Bt, _switching_acceleration(psik, k, sg, delta))
                w0, w1, w2 = w0 + t0, w1 + t1, w2 + t2
            sg0, sg1, sg2 = sg
            (w0, w1, w2), sat, _scale = _limit((w0, w1, w2), lim)
            if posei:                     # PoseIntegral.advance: lagged reference, or twist
                if sat:
                    zl = (z0, z1, z2)
                elif kk >= od:
                    zl = (zs[kk - od, 0], zs[kk - od, 1], zs[kk - od, 2])
                else:
                    zl = (0.0, 0.0, 0.0)
                ctl[r, 12], ctl[r, 13], ctl[r, 14] = \
                    _reference_pose_step((ctl[r, 12], ctl[r, 13], ctl[r, 14]), zl, T)
                ctl[r, 0], ctl[r, 1], ctl[r, 2] = ie
            elif not sat:                                                # anti-windup
                if meas:
                    ei = _tracking_error(zd, (z0, z1, z2))
                else:
                    ei = e
                ctl[r, 0], ctl[r, 1], ctl[r, 2] = _integral_step(ie, ei, T)
            a_used = ctl[r, 5]
            a_used0, a_used1 = ctl[r, 3], ctl[r, 4]      # the gains in translation
            if kind == 2 and adaptive and not sat:                       # eqs. 19-20
                ctl[r, 3], ctl[r, 4], ctl[r, 5] = \
                    _adapt(k, sg, T, rate, dz, decay, leak, amin, amax_l)
            ctl[r, 9], ctl[r, 10], ctl[r, 11] = w0 - uf0, w1 - uf1, w2 - uf2
            # ---- metrics (simulate_batch's accumulators)
            for wi in range(n_win):
                if inwin[wi, kk]:
                    sum2[r, wi, 0] = sum2[r, wi, 0] + e0 * e0
                    sum2[r, wi, 1] = sum2[r, wi, 1] + e1 * e1
                    sum2[r, wi, 2] = sum2[r, wi, 2] + e2 * e2
                    if kind != 0:
                        smax[r, wi, 0] = max(smax[r, wi, 0], abs(sg0))
                        smax[r, wi, 1] = max(smax[r, wi, 1], abs(sg1))
                        smax[r, wi, 2] = max(smax[r, wi, 2], abs(sg2))
                    if kind == 2 and adaptive:
                        if kk == wfirst[wi]:
                            afirst[r, wi] = a_used
                            amax[r, wi] = a_used
                        else:
                            amax[r, wi] = max(amax[r, wi], a_used)
            if kind == 2 and adaptive:
                if kk == 0:
                    amaxrun[r, 0], amaxrun[r, 1], amaxrun[r, 2] = a_used0, a_used1, a_used
                else:
                    amaxrun[r, 0] = max(amaxrun[r, 0], a_used0)
                    amaxrun[r, 1] = max(amaxrun[r, 1], a_used1)
                    amaxrun[r, 2] = max(amaxrun[r, 2], a_used)
            if chat[kk]:
                if kk > 0:
                    tv[r, 0] = tv[r, 0] + abs(w0 - tv[r, 3])
                    tv[r, 1] = tv[r, 1] + abs(w1 - tv[r, 4])
                    tv[r, 2] = tv[r, 2] + abs(w2 - tv[r, 5])
                tv[r, 3], tv[r, 4], tv[r, 5] = w0, w1, w2
            if kk >= n_steps:
                continue
            # ---- the motor driver (BatchPlants._actuate)
            if db != 0.0 or slew != 0.0:
                w0, w1, w2 = _motor_driver((w0, w1, w2), (enc[r, 6], enc[r, 7], enc[r, 8]),
                                           db, slew)
                enc[r, 6], enc[r, 7], enc[r, 8] = w0, w1, w2
            iu = lane_of(r, P_U, P_ROWS)
            P[iu], P[iu + BLOCK], P[iu + 2 * BLOCK] = w0, w1, w2
            ir = ix + X_RIM * BLOCK            # rim speeds at the period's start
            X[ir] = J[0, 0] * x3 + J[0, 1] * x4 + J[0, 2] * x5
            X[ir + BLOCK] = J[1, 0] * x3 + J[1, 1] * x4 + J[1, 2] * x5
            X[ir + 2 * BLOCK] = J[2, 0] * x3 + J[2, 1] * x4 + J[2, 2] * x5
        if kk >= n_steps:
            continue
        # ---- the plant's period (BatchPlants.step), BLOCK runs side by side
        tk = kk * period_ns / 1e9
        quiet = _quiet(tk, T, t_on, t_off)
        for blk in range(nblk):
            b0, b1 = blk * BLOCK, min(n, (blk + 1) * BLOCK)
            # whole vectors of 4 lanes (no scalar remainder): the lanes past the last
            # run hold zeros: no sub-steps, so their zeros are kept
            m = min(BLOCK, (b1 - b0 + VECTOR - 1) // VECTOR * VECTOR)
            if quiet:
                substeps_quiet(0, np.max(nsub[b0:b1]), blk, m, tk, P, X, J)
            else:
                substeps(0, np.max(nsub[b0:b1]), blk, m, tk, P, X, J)
        for r in range(n):
            ix = lane_of(r, 0, X_ROWS)
            x2 = X[ix + 2 * BLOCK]
            if x2 < -math.pi or x2 > math.pi:   # the IEEE remainder, round-half-even
                x2 = x2 - np.rint(x2 / two_pi) * two_pi
                X[ix + 2 * BLOCK] = x2
            if sensor:
                jj = (kk + 1) % (pd + 1)
                phist[r, jj, 0], phist[r, jj, 1], phist[r, jj, 2] = X[ix], X[ix + BLOCK], x2
                if counting:
                    it = ix + X_TRAVEL * BLOCK
                    c0 = np.floor(X[it] / q)
                    c1 = np.floor(X[it + BLOCK] / q)
                    c2 = np.floor(X[it + 2 * BLOCK] / q)
                    s0 = (c0 - enc[r, 3]) * q / T
                    s1 = (c1 - enc[r, 4]) * q / T
                    s2 = (c2 - enc[r, 5]) * q / T
                    enc[r, 3], enc[r, 4], enc[r, 5] = c0, c1, c2
                    phist[r, jj, 3] = Ji[0, 0] * s0 + Ji[0, 1] * s1 + Ji[0, 2] * s2
                    phist[r, jj, 4] = Ji[1, 0] * s0 + Ji[1, 1] * s1 + Ji[1, 2] * s2
                    phist[r, jj, 5] = Ji[2, 0] * s0 + Ji[2, 1] * s1 + Ji[2, 2] * s2
                else:
                    phist[r, jj, 3], phist[r, jj, 4], phist[r, jj, 5] = \
                        X[ix + 3 * BLOCK], X[ix + 4 * BLOCK], X[ix + 5 * BLOCK]
    for r in range(n):
        for j in range(6):
            xs[r, j] = X[lane_of(r, j, X_ROWS)]
        for j in range(3):
            enc[r, j] = X[lane_of(r, X_TRAVEL + j, X_ROWS)]


kernel = cached(_kernel, "kernel", SOURCES_DIGEST)
