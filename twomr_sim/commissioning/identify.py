"""``twomr identify``: the plant's constants from a recorded excitation, by regression.

Pure module (numpy): the regression only; the samples come from a bag
through :mod:`twomr_sim.bags.samples`, the params file it leads to is
:mod:`twomr_sim.commissioning.identified_params`, the table and the figure
:mod:`twomr_sim.analysis.identification_report`.  The body-frame
dynamics (model.md section 2) in wheel coordinates, with ``G = J_b^-T``:

    m G[:, :2] [vx_dot - w vy, vy_dot + w vx] + I G[:, 2] w_dot
        = alpha u - beta v - f_s atan(k v),      v = J_b nu,
    f_s = (2 / (3 pi)) m g mu_max                              (eq. 10)

Every term is linear in ``theta = (alpha, beta, f_s, I)`` once ``k`` is
fixed, and the mass must be given: scaling ``alpha, beta, f_s, m, I``
together leaves the motion unchanged, so only ratios to ``m`` are in the
data.  The equation is integrated over windows of ``window`` seconds
(derivatives become differences of the twist at the window's ends, and the
integrals average the noise and quantization of the samples: the sum of
encoder speeds over a window is the counted travel), giving three rows per
window.  ``k`` enters through ``atan`` only and is found by a scan of the
residual (separable least squares); its interval is where the residual
stays within the 1-sigma rise of the minimum.  Derivation and validation:
``twomr_msgs_docs/identification.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twomr_control.model import friction_scale

#: Relative standard error above which a constant is "not identifiable" [-].
MAX_REL_SE = 0.2
#: The same for beta, held tighter: with closed-loop data its estimate is biased by
#: the controller's reaction to the measurement noise more than its error shows.
MAX_REL_SE_BETA = 0.05


#: What users call the regression's unknowns (``f_s`` is reported as mu_max).
PUBLIC_NAMES = {"alpha": "alpha", "beta": "beta", "f_s": "mu_max", "inertia": "inertia"}


class NotIdentifiable(ValueError):
    """The data cannot fix the named constants (no excitation, too short, ...)."""


class Estimate(NamedTuple):
    """One identified constant: value, 95 % interval, relative standard error, verdict."""

    value: float
    ci95: tuple
    rel_se: float
    identifiable: bool


@dataclass(frozen=True)
class Identification:
    """What :func:`identify` found.

    ``estimates``: ``{name: Estimate}`` for alpha [N/V], beta [kg/s], mu_max
    [-], the inertia [kg m^2] (unless it was given) and k_friction [s/m];
    ``fixed``: the given constants (mass, and the inertia if known); the
    fit's quality: ``r2`` [-], ``rows``, ``condition`` (of the scaled
    regressor), ``residuals`` and ``fitted`` [N s] per row, ``k_profile``
    (``(k, rss)`` of the scan) and ``speed_resolution`` [m/s] of the data.
    """

    estimates: dict
    fixed: dict
    r2: float
    rows: int
    condition: float
    residuals: np.ndarray
    fitted: np.ndarray
    k_profile: tuple
    speed_resolution: float


def _windows(n: int, width: int) -> list:
    return [(a, a + width) for a in range(0, n - width, width)]


def smooth(z, width: int):
    """Centred moving average over ``width`` samples (odd), the ends left as they are.

    For encoder speeds the mean over ``m`` periods is the count difference over
    ``m`` periods: its quantization error falls like ``1/m``, not ``1/sqrt(m)``.
    """
    z = np.asarray(z, float)
    if width < 3:
        return z
    h = width // 2
    c = np.cumsum(np.vstack([np.zeros((1, z.shape[1])), z]), axis=0)
    out = z.copy()
    out[h:len(z) - h] = (c[2 * h + 1:] - c[:len(z) - 2 * h]) / (2 * h + 1)
    return out


def regression(t, z, u, J, mass: float, k: float, window: float, inertia=None, z_ends=None,
               z_atan=None, v_min: float = 0.0):
    """Rows ``(y, Phi, names)`` of the windowed regression at friction sharpness ``k``.

    ``t`` (n,) [s], ``z`` (n, 3) measured twist (integrated over each window),
    ``z_ends`` the twist used at the windows' ends for the differences (a
    smoothed ``z``; default ``z``), ``u`` (n, 3) voltage applied over
    ``[t_j, t_j+1)``.  ``inertia`` given: it moves to the known side.
    """
    t, z, u = (np.asarray(a, float) for a in (t, z, u))
    z_ends = z if z_ends is None else np.asarray(z_ends, float)
    G = np.linalg.inv(J).T
    dt = np.diff(t)
    T = float(np.median(dt))
    width = max(2, int(round(window / T)))
    v = z @ J.T                                   # rim speeds per sample
    vs = v if z_atan is None else np.asarray(z_atan, float) @ J.T
    at = np.arctan(k * vs)
    trap = 0.5 * (dt[:, None])
    rows_y, rows_phi = [], []
    for a, b in _windows(len(t), width):
        seg = slice(a, b)                         # intervals a .. b-1
        iu = np.sum(u[seg] * dt[seg, None], axis=0)             # ZOH voltage
        iv = np.sum(trap[seg] * (v[a:b] + v[a + 1:b + 1]), axis=0)
        ia = np.sum(trap[seg] * (at[a:b] + at[a + 1:b + 1]), axis=0)
        w, vx, vy = z[:, 2], z[:, 0], z[:, 1]
        iwvy = float(np.sum(trap[seg, 0] * (w[a:b] * vy[a:b] + w[a + 1:b + 1] * vy[a + 1:b + 1])))
        iwvx = float(np.sum(trap[seg, 0] * (w[a:b] * vx[a:b] + w[a + 1:b + 1] * vx[a + 1:b + 1])))
        dz = z_ends[b] - z_ends[a]
        X, Y = dz[0] - iwvy, dz[1] + iwvx         # integral of the translational accel.
        slow = np.min(np.abs(vs[a:b + 1]), axis=0) < v_min
        for i in range(3):
            if slow[i]:
                continue                          # friction's knee: not trusted (docstring)
            y = mass * (G[i, 0] * X + G[i, 1] * Y)
            phi = [iu[i], -iv[i], -ia[i]]
            if inertia is None:
                phi.append(-G[i, 2] * dz[2])
            else:
                y += inertia * G[i, 2] * dz[2]
            rows_y.append(y)
            rows_phi.append(phi)
    names = ["alpha", "beta", "f_s"] + ([] if inertia is not None else ["inertia"])
    return np.array(rows_y), np.array(rows_phi).reshape(-1, len(names) if inertia is None
                                                        else 3), names


def _solve(y, Phi):
    scale = np.linalg.norm(Phi, axis=0)
    scale[scale == 0.0] = 1.0
    A = Phi / scale
    theta_s, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ theta_s
    return theta_s / scale, resid, A, scale


def _fit(t, z, u, J, mass, k, window, inertia, ends, z_atan, v_min):
    y, Phi, names = regression(t, z, u, J, mass, k, window, inertia, ends, z_atan, v_min)
    if len(y) < 4 * len(names):
        raise NotIdentifiable(f"{', '.join(PUBLIC_NAMES[n] for n in names)}: only {len(y)} "
                              f"usable rows (windows of "
                              f"{window:g} s with every wheel faster than {v_min:g} m/s); "
                              "record longer or faster")
    theta, resid, A, scale = _solve(y, Phi)
    return y, Phi, names, theta, resid, A, scale


def speed_resolution(z, J) -> float:
    """Median change of a wheel's rim speed between samples where it changes [m/s].

    About the encoder step ``q / T`` for encoder odometry, the noise level for
    a noisy twist, and tiny for a perfect one.
    """
    dv = np.abs(np.diff(np.asarray(z, float) @ J.T, axis=0)).ravel()
    dv = dv[dv > 1e-12]
    return float(np.median(dv)) if dv.size else 0.0


def identify(t, z, u, J, mass: float, gravity: float, inertia=None, window: float = 0.5,
             k_range=(1.0, 1e5), smoothing: float = 0.05, v_min: float = 0.04) -> dict:
    """Estimate alpha, beta, mu_max, the inertia (unless given) and k_friction.

    Two passes (``twomr_msgs_docs/identification.md``):

    only the rows (window, wheel) where that wheel moves faster than ``v_min``
    [m/s] throughout are used: below, quantized or noisy speeds cannot follow
    the friction's knee (``atan(k v)`` turns within ``|v| ~ 1/k``, about a
    millimetre per second), and the errors in ``atan`` of such speeds would
    bias everything else.  ``k`` is then seen only through the tail
    ``f_s (pi/2 - 1/(k v))`` of the friction law, which is why it, and ``beta``
    (whose ``beta v`` competes with that tail), are the weakly determined ones.

    Returns an :class:`Identification`.
    Raises :class:`NotIdentifiable` naming alpha, mu_max or the inertia when
    the data cannot fix them (beta and k_friction are then reported, and
    flagged, instead: they are often weakly excited).
    """
    t, z, u = (np.asarray(a, float) for a in (t, z, u))
    T = float(np.median(np.diff(t)))
    m = 2 * int(round(smoothing / T / 2)) + 1
    ends = smooth(z, m)
    ks = np.logspace(math.log10(k_range[0]), math.log10(k_range[1]), 81)
    rss = np.array([float(np.sum(_fit(t, z, u, J, mass, k, window, inertia, ends, ends,
                                      v_min)[4] ** 2)) for k in ks])
    j = int(np.argmin(rss))
    fine = np.logspace(math.log10(ks[max(j - 1, 0)]), math.log10(ks[min(j + 1, len(ks) - 1)]),
                       41)
    frss = np.array([float(np.sum(_fit(t, z, u, J, mass, k, window, inertia, ends, ends,
                                       v_min)[4] ** 2)) for k in fine])
    ks, rss = np.concatenate([ks, fine]), np.concatenate([rss, frss])
    order = np.argsort(ks)
    ks, rss = ks[order], rss[order]
    j = int(np.argmin(rss))
    k_best = float(ks[j])
    y, Phi, names, theta, resid, A, scale = _fit(t, z, u, J, mass, k_best, window, inertia,
                                                 ends, ends, v_min)
    n, p = A.shape
    s2 = float(np.sum(resid ** 2)) / max(n - p, 1)
    cond = float(np.linalg.cond(A))
    try:
        cov = s2 * np.linalg.inv(A.T @ A) / np.outer(scale, scale)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    fs_to_mu = 1.0 / friction_scale(mass, gravity, 1.0)
    est = {}
    for name, val, err in zip(names, theta, se):
        if name == "f_s":
            val, err = val * fs_to_mu, err * fs_to_mu
        name = PUBLIC_NAMES[name]
        rel = float(err / abs(val)) if val != 0 and math.isfinite(err) else math.inf
        limit = _max_rel_se(name)
        ci = (float(val - 1.96 * err), float(val + 1.96 * err))
        est[name] = Estimate(float(val), ci, rel, bool(rel <= limit and val > 0 and cond < 1e8))
    bad = [k for k in ("alpha", "mu_max", "inertia") if k in est and not est[k].identifiable]
    if bad:
        raise NotIdentifiable(", ".join(bad) + ": the data does not fix them ("
                              + "; ".join(_why(k, est[k], cond) for k in bad)
                              + "): record an excitation that accelerates and reverses every "
                              "wheel (trajectory profile 'excitation', twomr excite)")
    # k: where the residual stays within about 2 sigma of its minimum (one parameter)
    s2k = rss[j] / max(n - p - 1, 1)
    inside = ks[rss <= rss[j] + 4.0 * s2k]
    k_lo, k_hi = float(inside.min()), float(inside.max())
    k_ok = bool(k_lo > ks[0] and k_hi < ks[-1] and k_hi / k_lo < 1.5)
    est["k_friction"] = Estimate(k_best, (k_lo, k_hi), (k_hi - k_lo) / (4 * k_best), k_ok)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return Identification(
        estimates=est,
        fixed={"mass": mass, **({"inertia": inertia} if inertia is not None else {})},
        r2=1.0 - float(np.sum(resid ** 2)) / ss_tot if ss_tot > 0 else float("nan"),
        rows=int(n), condition=cond, residuals=resid, fitted=y - resid,
        k_profile=(ks, rss), speed_resolution=speed_resolution(z, J))


def _max_rel_se(name: str) -> float:
    """Return the relative standard error above which ``name`` is not identified [-]."""
    return MAX_REL_SE_BETA if name == "beta" else MAX_REL_SE


def _why(name: str, e: Estimate, cond: float) -> str:
    """Why one constant is not identified: its sign, its error, or the conditioning."""
    if not e.value > 0:
        return f"{name} estimated as {e.value:.3g}, not positive"
    limit = _max_rel_se(name)
    if e.rel_se > limit:
        return f"{name}: relative standard error {e.rel_se:.0%} > {limit:.0%}"
    return f"{name}: the regression is ill-conditioned (condition number {cond:.1e})"


__all__ = ["Estimate", "Identification", "MAX_REL_SE", "MAX_REL_SE_BETA", "NotIdentifiable",
           "identify", "regression", "smooth", "speed_resolution"]
