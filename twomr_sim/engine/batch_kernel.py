"""The numba kernel of the compiled batch (:mod:`twomr_sim.engine.batch_jit` drives it).

Imports numba, so it is imported only when the compiled engine runs (a
``twomr`` command that does not simulate a batch does not pay numba's import).
Every function is compiled once per machine and cached beside this file
(``__pycache__``).  The kernel releases the GIL and runs the runs it is
given one after another (each with its time loop inside); the driver runs it
on slices of the runs in threads.  (``parallel=True`` with ``prange`` ran as
fast but took four times longer to compile: 58 s against 16 s here.)
The arithmetic repeats :mod:`twomr_sim.engine.batch`'s operation for operation;
:func:`twomr_control.model.rhs_paper` / ``rhs_layout`` themselves.  The index
layout of the constant arrays ``F``, ``S``, ``V``, ``M`` is written down in
:func:`twomr_sim.engine.batch_jit._constants`.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from twomr_control import model

__all__ = ["kernel"]

_jit = numba.njit(cache=True)
_rhs_paper, _rhs_layout = _jit(model.rhs_paper), _jit(model.rhs_layout)


@_jit
def _rhs(paper, c, t, x, u):
    """Return the plant's right-hand side: the paper's layout or any layout."""
    if paper:
        return _rhs_paper(c, t, x, u)
    return _rhs_layout(c, t, x, u)


@_jit
def _psi(kind, s):
    """Return the switching function psi(s) (controllers.switching_function)."""
    if kind == 0:
        return 1.0 if s > 1.0 else (-1.0 if s < -1.0 else s)
    if kind == 1:
        return math.tanh(s)
    return 1.0 if s > 0.0 else (-1.0 if s < 0.0 else 0.0)


@_jit
def _volts(M, a0, a1, a2):
    """``M a``: body acceleration to volts (B_hat^-1) or any 3x3 product."""
    return (M[0, 0] * a0 + M[0, 1] * a1 + M[0, 2] * a2,
            M[1, 0] * a0 + M[1, 1] * a1 + M[1, 2] * a2,
            M[2, 0] * a0 + M[2, 1] * a1 + M[2, 2] * a2)


@_jit
def _predict(A, B, d, nu0, nu1, nu2, u0, u1, u2, dt):
    """TwistObserver._predict: one Euler step of the nominal model with d_hat."""
    c0, c1 = nu2 * nu1, -nu2 * nu0
    return (nu0 + dt * (A[0, 0] * nu0 + A[0, 1] * nu1 + A[0, 2] * nu2 + c0
                        + B[0, 0] * u0 + B[0, 1] * u1 + B[0, 2] * u2 + d[0]),
            nu1 + dt * (A[1, 0] * nu0 + A[1, 1] * nu1 + A[1, 2] * nu2 + c1
                        + B[1, 0] * u0 + B[1, 1] * u1 + B[1, 2] * u2 + d[1]),
            nu2 + dt * (A[2, 0] * nu0 + A[2, 1] * nu1 + A[2, 2] * nu2 + 0.0
                        + B[2, 0] * u0 + B[2, 1] * u1 + B[2, 2] * u2 + d[2]))


@numba.njit(cache=True, nogil=True)
def kernel(k0, k1, n_steps, period_ns, F, S, V, M, pc, nsub, hs, zs, zdds, inwin, wfirst, chat,
           noise, pn, tn, xs, enc, phist, ctl, est, ohist,
           sum2, smax, afirst, amax, amaxrun, tv, pose_out):
    """Advance the runs of these arrays through steps ``k0 .. k1 - 1`` of ``n_steps``.

    Per step, as :func:`twomr_sim.engine.batch.simulate_batch`: measure (delay
    line, noise rows ``noise[:, kk - k0]``), estimate, the law, the metrics,
    then the plant's period (skipped at ``kk == n_steps``).  All state is in
    the arrays after ``pc`` (updated in place).
    """
    n = xs.shape[0]
    paper, kind, psik, adaptive, law = F[0] == 1, F[1], F[2], F[3] == 1, F[4]
    fric, meas, comp, estk, od, pd = F[5], F[6] == 1, F[7] == 1, F[8], F[9], F[10]
    counting, noisy, sensor = F[11] == 1, F[12] == 1, F[13] == 1
    lim, fscale, fk, q, db, slew, T = S[0], S[1], S[2], S[3], S[4], S[5], S[6]
    A, B, FJ, OA, OB, J, Ji = M[0], M[1], M[2], M[3], M[4], M[5], M[6]
    kp, ki, kd, rho, delta = V[0], V[1], V[2], V[3], V[4]
    rate, dz, amin, amax_l, leak, lp, l1, l2 = V[5], V[6], V[7], V[8], V[9], V[10], \
        V[11], V[12]
    n_win = inwin.shape[0]
    two_pi = 2.0 * math.pi
    for r in range(n):
        c = (pc[r, 0], pc[r, 1], pc[r, 2], pc[r, 3], pc[r, 4], pc[r, 5], pc[r, 6],
             pc[r, 7], pc[r, 8], pc[r, 9], pc[r, 10], pc[r, 11], pc[r, 12], pc[r, 13],
             pc[r, 14], pc[r, 15], pc[r, 16], pc[r, 17], pc[r, 18], pc[r, 19],
             pc[r, 20], pc[r, 21], pc[r, 22], pc[r, 23], pc[r, 24])
        n_sub, h = nsub[r], hs[r]          # the run's own RK4 step (Plant's rule)
        h2, h6 = 0.5 * h, h / 6.0
        x0, x1, x2, x3, x4, x5 = xs[r, 0], xs[r, 1], xs[r, 2], xs[r, 3], xs[r, 4], xs[r, 5]
        dh = np.empty(3)
        for kk in range(k0, k1):
            # ---- measure (Plant.measure / BatchPlants.measure)
            if sensor:
                j = max(0, kk - pd) % (pd + 1)
                p0, p1, p2 = phist[r, j, 0], phist[r, j, 1], phist[r, j, 2]
                z0, z1, z2 = phist[r, j, 3], phist[r, j, 4], phist[r, j, 5]
            else:
                p0, p1, p2, z0, z1, z2 = x0, x1, x2, x3, x4, x5
            if noisy:
                g = kk - k0
                p0 = p0 + pn[r, 0] * noise[r, g, 0]
                p1 = p1 + pn[r, 1] * noise[r, g, 1]
                p2 = p2 + pn[r, 2] * noise[r, g, 2]
                z0 = z0 + tn[r, 0] * noise[r, g, 3]
                z1 = z1 + tn[r, 1] * noise[r, g, 4]
                z2 = z2 + tn[r, 2] * noise[r, g, 5]
            pose_out[r, 0], pose_out[r, 1], pose_out[r, 2] = p0, p1, p2
            # ---- estimate (estimators.LowPass / TwistObserver on the arrays)
            if estk == 0:
                v0, v1, v2 = z0, z1, z2
            elif estk == 1:
                if kk == 0:
                    v0, v1, v2 = z0, z1, z2
                else:
                    v0 = est[r, 0] + lp[0] * (z0 - est[r, 0])
                    v1 = est[r, 1] + lp[1] * (z1 - est[r, 1])
                    v2 = est[r, 2] + lp[2] * (z2 - est[r, 2])
                est[r, 0], est[r, 1], est[r, 2] = v0, v1, v2
            else:
                m = kk                       # voltages appended so far (none at step 0)
                if kk > 0:
                    jj = (kk - 1) % (od + 1)
                    ohist[r, jj, 0] = ctl[r, 9]
                    ohist[r, jj, 1] = ctl[r, 10]
                    ohist[r, jj, 2] = ctl[r, 11]
                ln = min(m, od + 1)
                dh[0], dh[1], dh[2] = est[r, 3], est[r, 4], est[r, 5]
                if kk == 0:
                    nh0, nh1, nh2 = z0, z1, z2
                else:
                    if ln > od:
                        jj = (m - ln) % (od + 1)
                        ut0, ut1, ut2 = ohist[r, jj, 0], ohist[r, jj, 1], ohist[r, jj, 2]
                    else:
                        ut0, ut1, ut2 = 0.0, 0.0, 0.0
                    q0, q1, q2 = _predict(OA, OB, dh, est[r, 0], est[r, 1], est[r, 2],
                                          ut0, ut1, ut2, T)
                    y0, y1, y2 = z0 - q0, z1 - q1, z2 - q2
                    nh0, nh1, nh2 = q0 + l1[0] * y0, q1 + l1[1] * y1, q2 + l1[2] * y2
                    dh[0] = dh[0] + l2[0] * y0
                    dh[1] = dh[1] + l2[1] * y1
                    dh[2] = dh[2] + l2[2] * y2
                    est[r, 3], est[r, 4], est[r, 5] = dh[0], dh[1], dh[2]
                est[r, 0], est[r, 1], est[r, 2] = nh0, nh1, nh2
                v0, v1, v2 = nh0, nh1, nh2
                if od > 0:
                    start = m - ln + 1 if ln > od else m - ln
                    for e_i in range(start, m):
                        jj = e_i % (od + 1)
                        v0, v1, v2 = _predict(OA, OB, dh, v0, v1, v2, ohist[r, jj, 0],
                                              ohist[r, jj, 1], ohist[r, jj, 2], T)
            # ---- the law (BatchControllers._law)
            zd0, zd1, zd2 = zs[kk, 0], zs[kk, 1], zs[kk, 2]
            e0, e1, e2 = zd0 - v0, zd1 - v1, zd2 - v2
            uf0, uf1, uf2 = 0.0, 0.0, 0.0
            if fric != 0:
                if fric == 1:
                    s0, s1, s2 = zd0, zd1, zd2
                else:
                    s0, s1, s2 = v0, v1, v2
                r0 = FJ[0, 0] * s0 + FJ[0, 1] * s1 + FJ[0, 2] * s2
                r1 = FJ[1, 0] * s0 + FJ[1, 1] * s1 + FJ[1, 2] * s2
                r2 = FJ[2, 0] * s0 + FJ[2, 1] * s1 + FJ[2, 2] * s2
                uf0 = fscale * math.atan(fk * r0)
                uf1 = fscale * math.atan(fk * r1)
                uf2 = fscale * math.atan(fk * r2)
            sg0, sg1, sg2 = 0.0, 0.0, 0.0
            if kind == 0:
                if kk == 0:
                    ctl[r, 6], ctl[r, 7], ctl[r, 8] = v0, v1, v2
                a0 = kp[0] * e0 + ki[0] * ctl[r, 0] - kd[0] * (v0 - ctl[r, 6]) / T
                a1 = kp[1] * e1 + ki[1] * ctl[r, 1] - kd[1] * (v1 - ctl[r, 7]) / T
                a2 = kp[2] * e2 + ki[2] * ctl[r, 2] - kd[2] * (v2 - ctl[r, 8]) / T
                w0, w1, w2 = _volts(B, a0, a1, a2)
                if fric != 0:
                    w0, w1, w2 = uf0 + w0, uf1 + w1, uf2 + w2
                ctl[r, 6], ctl[r, 7], ctl[r, 8] = v0, v1, v2
            else:
                sg0 = e0 + rho[0] * ctl[r, 0]
                sg1 = e1 + rho[1] * ctl[r, 1]
                sg2 = e2 + rho[2] * ctl[r, 2]
                q0 = zdds[kk, 0] - (A[0, 0] * v0 + A[0, 1] * v1 + A[0, 2] * v2) \
                    - v2 * v1 + rho[0] * e0
                q1 = zdds[kk, 1] - (A[1, 1] * v1 + A[1, 0] * v0 + A[1, 2] * v2) \
                    + v2 * v0 + rho[1] * e1
                q2 = zdds[kk, 2] - (A[2, 2] * v2 + A[2, 0] * v0 + A[2, 1] * v1) \
                    + rho[2] * e2
                if comp:
                    q0, q1, q2 = q0 - est[r, 3], q1 - est[r, 4], q2 - est[r, 5]
                k_0, k_1, k_2 = ctl[r, 3], ctl[r, 4], ctl[r, 5]
                w0, w1, w2 = _volts(B, q0, q1, q2)
                if fric != 0:
                    w0, w1, w2 = w0 + uf0, w1 + uf1, w2 + uf2
                t0, t1, t2 = _volts(B, k_0 * _psi(psik, sg0 / delta[0]),
                                    k_1 * _psi(psik, sg1 / delta[1]),
                                    k_2 * _psi(psik, sg2 / delta[2]))
                w0, w1, w2 = w0 + t0, w1 + t1, w2 + t2
            peak = max(max(abs(w0), abs(w1)), abs(w2))
            sat = peak > lim
            if sat:
                w0, w1, w2 = (w0 / peak) * lim, (w1 / peak) * lim, (w2 / peak) * lim
            else:
                if meas:
                    i0, i1, i2 = zd0 - z0, zd1 - z1, zd2 - z2
                else:
                    i0, i1, i2 = e0, e1, e2
                ctl[r, 0] = ctl[r, 0] + i0 * T
                ctl[r, 1] = ctl[r, 1] + i1 * T
                ctl[r, 2] = ctl[r, 2] + i2 * T
            a_used = ctl[r, 5]
            if kind == 2 and adaptive and not sat:
                for i in range(3):
                    ki_ = ctl[r, 3 + i]
                    s = abs(sg0 if i == 0 else (sg1 if i == 1 else sg2))
                    if s > dz[i]:
                        an = ki_ + rate[i] * s * T
                    elif law == 1:
                        an = ki_ - rate[i] * s * T
                    else:
                        an = ki_
                    if leak[i] != 0.0:
                        an = an - leak[i] * (ki_ - amin[i]) * T
                    ctl[r, 3 + i] = min(max(an, amin[i]), amax_l[i])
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
                amaxrun[r] = a_used if kk == 0 else max(amaxrun[r], a_used)
            if chat[kk]:
                if kk > 0:
                    tv[r, 0] = tv[r, 0] + abs(w0 - tv[r, 3])
                    tv[r, 1] = tv[r, 1] + abs(w1 - tv[r, 4])
                    tv[r, 2] = tv[r, 2] + abs(w2 - tv[r, 5])
                tv[r, 3], tv[r, 4], tv[r, 5] = w0, w1, w2
            if kk >= n_steps:
                continue
            # ---- the plant's step (BatchPlants.step)
            if db != 0.0 or slew != 0.0:
                if db != 0.0:
                    w0 = 0.0 if -db < w0 < db else w0
                    w1 = 0.0 if -db < w1 < db else w1
                    w2 = 0.0 if -db < w2 < db else w2
                if slew != 0.0:
                    w0 = enc[r, 6] + min(max(w0 - enc[r, 6], -slew), slew)
                    w1 = enc[r, 7] + min(max(w1 - enc[r, 7], -slew), slew)
                    w2 = enc[r, 8] + min(max(w2 - enc[r, 8], -slew), slew)
                enc[r, 6], enc[r, 7], enc[r, 8] = w0, w1, w2
            u = (w0, w1, w2)
            tk = kk * period_ns / 1e9
            m0, m1, m2 = 0.0, 0.0, 0.0
            if counting:
                m0 = J[0, 0] * x3 + J[0, 1] * x4 + J[0, 2] * x5
                m1 = J[1, 0] * x3 + J[1, 1] * x4 + J[1, 2] * x5
                m2 = J[2, 0] * x3 + J[2, 1] * x4 + J[2, 2] * x5
            for i in range(n_sub):
                t = tk + i * h
                a = _rhs(paper, c, t, (x0, x1, x2, x3, x4, x5), u)
                b = _rhs(paper, c, t + h2, (x0 + h2 * a[0], x1 + h2 * a[1], x2 + h2 * a[2],
                                            x3 + h2 * a[3], x4 + h2 * a[4],
                                            x5 + h2 * a[5]), u)
                d3 = _rhs(paper, c, t + h2, (x0 + h2 * b[0], x1 + h2 * b[1],
                                             x2 + h2 * b[2], x3 + h2 * b[3],
                                             x4 + h2 * b[4], x5 + h2 * b[5]), u)
                d = _rhs(paper, c, t + h, (x0 + h * d3[0], x1 + h * d3[1], x2 + h * d3[2],
                                           x3 + h * d3[3], x4 + h * d3[4],
                                           x5 + h * d3[5]), u)
                x0 = x0 + h6 * (a[0] + 2.0 * (b[0] + d3[0]) + d[0])
                x1 = x1 + h6 * (a[1] + 2.0 * (b[1] + d3[1]) + d[1])
                x2 = x2 + h6 * (a[2] + 2.0 * (b[2] + d3[2]) + d[2])
                x3 = x3 + h6 * (a[3] + 2.0 * (b[3] + d3[3]) + d[3])
                x4 = x4 + h6 * (a[4] + 2.0 * (b[4] + d3[4]) + d[4])
                x5 = x5 + h6 * (a[5] + 2.0 * (b[5] + d3[5]) + d[5])
                if counting:
                    n0 = J[0, 0] * x3 + J[0, 1] * x4 + J[0, 2] * x5
                    n1 = J[1, 0] * x3 + J[1, 1] * x4 + J[1, 2] * x5
                    n2 = J[2, 0] * x3 + J[2, 1] * x4 + J[2, 2] * x5
                    enc[r, 0] = enc[r, 0] + 0.5 * h * (m0 + n0)
                    enc[r, 1] = enc[r, 1] + 0.5 * h * (m1 + n1)
                    enc[r, 2] = enc[r, 2] + 0.5 * h * (m2 + n2)
                    m0, m1, m2 = n0, n1, n2
            if x2 < -math.pi or x2 > math.pi:   # the IEEE remainder, round-half-even
                x2 = x2 - np.rint(x2 / two_pi) * two_pi
            if sensor:
                jj = (kk + 1) % (pd + 1)
                phist[r, jj, 0], phist[r, jj, 1], phist[r, jj, 2] = x0, x1, x2
                if counting:
                    c0 = np.floor(enc[r, 0] / q)
                    c1 = np.floor(enc[r, 1] / q)
                    c2 = np.floor(enc[r, 2] / q)
                    s0 = (c0 - enc[r, 3]) * q / T
                    s1 = (c1 - enc[r, 4]) * q / T
                    s2 = (c2 - enc[r, 5]) * q / T
                    enc[r, 3], enc[r, 4], enc[r, 5] = c0, c1, c2
                    phist[r, jj, 3] = Ji[0, 0] * s0 + Ji[0, 1] * s1 + Ji[0, 2] * s2
                    phist[r, jj, 4] = Ji[1, 0] * s0 + Ji[1, 1] * s1 + Ji[1, 2] * s2
                    phist[r, jj, 5] = Ji[2, 0] * s0 + Ji[2, 1] * s1 + Ji[2, 2] * s2
                else:
                    phist[r, jj, 3], phist[r, jj, 4], phist[r, jj, 5] = x3, x4, x5
        xs[r, 0], xs[r, 1], xs[r, 2], xs[r, 3], xs[r, 4], xs[r, 5] = x0, x1, x2, x3, x4, x5
