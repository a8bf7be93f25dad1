"""``twomr identify``: the plant's constants from a recorded excitation, by regression.

Pure module (numpy): the regression only; the samples come from a bag
through :mod:`twomr_sim.bags.samples`, the check on held-out data is
:mod:`twomr_sim.commissioning.validation`, the params file
:mod:`twomr_sim.commissioning.identified_params`, the report
:mod:`twomr_sim.commissioning.identification_report`.  The body-frame dynamics
(model.md section 2) in wheel coordinates, with ``G = J_b^-T``:

    m G[:, :2] [vx_dot - w vy, vy_dot + w vx] + I G[:, 2] w_dot
        = alpha u - beta v - f_s atan(k v),      v = J_b nu,
    f_s = (2 / (3 pi)) m g mu_max                              (eq. 10)

Row ``i`` involves wheel ``i``'s force only, so each wheel gets its own
windows.  A base of N > 3 wheels has no ``J_b^-T``: the body motion fixes the
wheel forces only up to forces that cancel (``J_b^T F = 0``), so the rows
state the forces' projection onto ``J_b``'s range, ``P = J_b (J_b^T J_b)^-1
J_b^T``, with ``G = J_b (J_b^T J_b)^-1``: row ``i`` is ``m G[i, :2] [..] + I
G[i, 2] w_dot = alpha (P u)_i - beta v_i - f_s (P atan(k v))_i`` (``P v = v``),
and ``f_s = (2 / (N pi)) m g mu_max`` (model.md section 8).  Windows:
stretches where that wheel moves faster than ``v_min`` throughout (the
friction's knee, ``|v| < ~1/k``, is below what encoders resolve), cut into
pieces of at most ``window`` seconds.  Over a window the equation is
integrated (derivatives become differences of the twist at its ends, the
integral of encoder speeds is the counted travel), giving one row.  Every
term is linear in ``theta = (alpha, beta, f_s, I)`` once ``k`` and the
twist's lag are fixed; the mass must be given (scaling ``alpha, beta, f_s,
m, I`` together leaves the motion unchanged).  ``k`` and the lag (an
encoder's count difference is the mean speed over the last period: half a
period late; transport adds whole periods) are found by a scan of the
residual (separable least squares).  Derivation and validation:
``twomr_msgs_docs/identification.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from twomr_control.robot.model import friction_scale

#: Relative standard error above which a constant is "not identifiable" [-].
MAX_REL_SE = 0.2
#: The same for beta, held tighter (95 % interval within +-10 %): ``beta v`` is a few
#: per cent of the friction force, and its interval includes k's (see identify).
MAX_REL_SE_BETA = 0.05
#: k_friction is identified when its 95 % interval spans less than this factor [-].
MAX_K_RATIO = 1.5
#: Twist lags the scan tries [sample periods]: 0 (a sampled speed) to 3 (an encoder's
#: half period plus transport), in quarter periods.
LAG_GRID = tuple(0.25 * i for i in range(13))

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
    [-], the inertia [kg m^2] (unless it was given), k_friction [s/m] and
    twist_lag [s] (how late the twist samples are); ``fixed``: the given
    constants (mass, and the inertia if known); the fit's quality: ``r2``
    [-], ``rows``, ``condition`` (of the scaled regressor), ``residuals``
    and ``fitted`` [N s] per row, ``correlation`` of the estimates of
    ``regressors`` (alpha, beta, mu_max[, inertia]), the profiles
    ``k_profile`` (``(k, rss)``) and ``lag_profile`` (``(lag [s], rss)``);
    of the data: ``speed_resolution`` [m/s], ``twist_noise_std`` [m/s, m/s,
    rad/s] (the twist minus its centred mean over the smoothing width) and
    the sample ``period`` [s].
    """

    estimates: dict
    fixed: dict
    r2: float
    rows: int
    condition: float
    residuals: np.ndarray
    fitted: np.ndarray
    k_profile: tuple
    lag_profile: tuple
    speed_resolution: float
    correlation: np.ndarray
    regressors: tuple
    twist_noise_std: tuple
    period: float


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


def delayed(t, z, lag: float):
    """Return the twist at ``t_j`` when sample ``j`` was measured ``lag`` [s] earlier.

    Linear interpolation of the samples at ``t + lag``; the last ``lag`` of
    the record repeats the last sample.
    """
    t, z = np.asarray(t, float), np.asarray(z, float)
    if lag == 0.0:
        return z
    return np.column_stack([np.interp(t + lag, t, z[:, c]) for c in range(z.shape[1])])


def smoothing_width(t, smoothing: float) -> int:
    """Return the samples (odd) of the centred mean over ``smoothing`` [s] at ``t``'s period."""
    T = float(np.median(np.diff(t)))
    return 2 * int(round(smoothing / T / 2)) + 1


def wheel_windows(vs, v_min: float, width: int, min_width: int, margin: int = 0):
    """``(wheel, a, b)`` index arrays of the regression's windows ``[a, b]``.

    For each wheel, the stretches where ``|vs|`` stays above ``v_min``
    [m/s], less ``margin`` samples at each end, cut into equal pieces of
    about ``width`` intervals; stretches shorter than ``min_width``
    intervals are left out.
    """
    vs = np.asarray(vs, float)
    out = ([], [], [])
    for i in range(vs.shape[1]):
        fast = np.concatenate([[False], np.abs(vs[:, i]) > v_min, [False]])
        edges = np.flatnonzero(np.diff(fast.astype(np.int8)))
        for start, stop in zip(edges[::2] + margin, edges[1::2] - 1 - margin):
            span = stop - start
            if span < min_width:
                continue
            cuts = np.linspace(start, stop, max(1, int(round(span / width))) + 1).round()
            for a, b in zip(cuts[:-1].astype(int), cuts[1:].astype(int)):
                out[0].append(i)
                out[1].append(a)
                out[2].append(b)
    return tuple(np.array(x, dtype=int) for x in out)


def _cumulative(dt, q):
    """Trapezoidal running integral of the samples ``q`` (n, ...) over the steps ``dt``."""
    q = np.asarray(q, float)
    steps = 0.5 * (q[:-1] + q[1:]) * (dt if q.ndim == 1 else dt[:, None])
    return np.concatenate([np.zeros((1,) + q.shape[1:]), np.cumsum(steps, axis=0)])


class _Rows:
    """The regression's rows at one twist lag; :meth:`at` adds the friction column for a ``k``.

    The twist at the windows' ends is a centred mean over ``width_smooth``
    samples; every running integral gets the same mean, so that each row
    still states the dynamics exactly (the mean of a derivative is the
    derivative of the mean): only the weighting of the window's edges
    changes, and no bias enters with the smoothing.
    """

    def __init__(self, t, z, u, J, mass, inertia, lag, windows, width_smooth):
        t, u = np.asarray(t, float), np.asarray(u, float)
        z = delayed(t, z, lag)
        self.width = width_smooth
        ends = smooth(z, width_smooth)
        n_wheels = len(J)
        # G = J_b^-T for three wheels; for N, J_b (J_b^T J_b)^-1 with the wheel forces
        # projected onto J_b's range, P = J_b (J_b^T J_b)^-1 J_b^T (module docstring)
        G = np.linalg.inv(J).T if n_wheels == 3 else J @ np.linalg.inv(J.T @ J)
        self.P = None if n_wheels == 3 else G @ J.T
        dt = np.diff(t)
        i, a, b = windows
        self.windows, self.dt = windows, dt
        self.vs = ends @ J.T                      # friction is evaluated on the smoothed speed
        Iv = self._integral(z @ J.T)              # counted travel, for encoder speeds
        Iu = smooth(np.vstack([np.zeros((1, n_wheels)),
                               np.cumsum(u[:-1] * dt[:, None], axis=0)]),
                    width_smooth)                 # the voltage is held over each period
        if self.P is not None:
            Iu = Iu @ self.P.T                    # (P v = v: the rim speeds need none)
        vx, vy, w = z[:, 0], z[:, 1], z[:, 2]
        Iwv = self._integral(np.column_stack([w * vy, w * vx]))
        Iwvy, Iwvx = Iwv[:, 0], Iwv[:, 1]
        dz = ends[b] - ends[a]
        X = dz[:, 0] - (Iwvy[b] - Iwvy[a])        # integral of the translational acceleration
        Y = dz[:, 1] + (Iwvx[b] - Iwvx[a])
        self.y = mass * (G[i, 0] * X + G[i, 1] * Y)
        self.cols = [Iu[b, i] - Iu[a, i], -(Iv[b, i] - Iv[a, i])]
        if inertia is None:
            self.inertia_col = -G[i, 2] * dz[:, 2]
        else:
            self.y = self.y + inertia * G[i, 2] * dz[:, 2]
            self.inertia_col = None

    def _integral(self, q):
        return smooth(_cumulative(self.dt, q), self.width)

    def at(self, k: float):
        """``(y, Phi)`` at friction sharpness ``k`` [s/m]."""
        i, a, b = self.windows
        Ia = self._integral(np.arctan(k * self.vs))
        if self.P is not None:
            Ia = Ia @ self.P.T
        cols = self.cols + [-(Ia[b, i] - Ia[a, i])]
        if self.inertia_col is not None:
            cols.append(self.inertia_col)
        return self.y, np.column_stack(cols)


def _names(inertia) -> list:
    return ["alpha", "beta", "f_s"] + ([] if inertia is not None else ["inertia"])


def _setup(t, z, u, J, mass, inertia, window, smoothing, v_min, min_window):
    """Return the windows (from the unshifted, smoothed speeds) and a row builder per lag."""
    T = float(np.median(np.diff(t)))
    m = smoothing_width(t, smoothing)
    windows = wheel_windows(smooth(z, m) @ J.T, v_min, max(2, int(round(window / T))),
                            max(2, int(round(min_window / T))), m // 2)
    names = _names(inertia)
    if len(windows[0]) < 4 * len(names):
        raise NotIdentifiable(f"{', '.join(PUBLIC_NAMES[n] for n in names)}: only "
                              f"{len(windows[0])} usable rows (stretches of at least "
                              f"{min_window:g} s with a wheel faster than {v_min:g} m/s); "
                              "record longer or faster (twomr excite --wheel-speed)")

    def rows(lag_periods: float) -> _Rows:
        return _Rows(t, z, u, J, mass, inertia, lag_periods * T, windows, m)
    return T, rows, names


def _solve(y, Phi):
    scale = np.linalg.norm(Phi, axis=0)
    scale[scale == 0.0] = 1.0
    A = Phi / scale
    theta_s, *_ = np.linalg.lstsq(A, y, rcond=None)
    resid = y - A @ theta_s
    return theta_s / scale, resid, A, scale


def _rss(rows: _Rows, k: float) -> float:
    return float(np.sum(_solve(*rows.at(k))[1] ** 2))


def _scan(rows_of, lags, k_range):
    """Residual over the (lag, k) grid, then a finer k scan at the best lag."""
    ks = np.logspace(math.log10(k_range[0]), math.log10(k_range[1]), 41)
    builders = [rows_of(lag) for lag in lags]
    grid = np.array([[_rss(r, k) for k in ks] for r in builders])
    li, ki = np.unravel_index(int(np.argmin(grid)), grid.shape)
    fine = np.logspace(math.log10(ks[max(ki - 1, 0)]), math.log10(ks[min(ki + 1, len(ks) - 1)]),
                       41)
    k_all = np.concatenate([ks, fine])
    r_all = np.concatenate([grid[li], [_rss(builders[li], k) for k in fine]])
    order = np.argsort(k_all)
    return builders[li], float(lags[li]), (k_all[order], r_all[order]), \
        (np.asarray(lags, float), grid.min(axis=1))


def _interval(xs, rss, s2):
    """Where the profiled residual stays within 3.84 residual variances of its minimum (95 %)."""
    inside = xs[rss <= rss.min() + 3.84 * s2]
    return float(inside.min()), float(inside.max())


def identify(t, z, u, J, mass: float, gravity: float, inertia=None, window: float = 0.5,
             k_range=(1.0, 1e5), smoothing: float = 0.05, v_min: float = 0.04,
             lags=LAG_GRID, min_window: float = 0.1) -> "Identification":
    """Estimate alpha, beta, mu_max, the inertia (unless given), k_friction and the twist's lag.

    ``t`` (n,) [s], ``z`` (n, 3) the measured body twist, ``u`` (n, 3) [V]
    the voltage applied over ``[t_j, t_j+1)``, ``J`` the base's ``J_b``.
    Rows: see the module docstring; ``window`` [s] the longest window,
    ``min_window`` [s] the shortest stretch used, ``v_min`` [m/s] the speed
    a wheel must keep throughout a window, ``smoothing`` [s] the centred
    mean on the twist at the windows' ends; ``lags`` [periods] the twist
    lags scanned, ``k_range`` [s/m] the friction sharpness scanned.

    The intervals of ``k`` and of the lag are profile intervals (where the
    re-fitted residual rises by less than 3.84 residual variances); beta's
    interval is its profile interval with ``k`` free too, since beta and the
    friction's tail ``f_s (pi/2 - 1/(k v))`` compete for the same signal.

    Returns an :class:`Identification`.  Raises :class:`NotIdentifiable`
    naming alpha, mu_max or the inertia when the data cannot fix them (beta
    and k_friction are then reported, and flagged, instead).
    """
    t, z, u = (np.asarray(a, float) for a in (t, z, u))
    T, rows_of, names = _setup(t, z, u, J, mass, inertia, window, smoothing, v_min, min_window)
    rows, lag, k_prof, lag_prof = _scan(rows_of, tuple(lags), k_range)
    ks, rss = k_prof
    k_best = float(ks[int(np.argmin(rss))])
    y, Phi = rows.at(k_best)
    theta, resid, A, scale = _solve(y, Phi)
    n, p = A.shape
    s2 = float(np.sum(resid ** 2)) / max(n - p - 2, 1)     # k and the lag were fitted too
    cond = float(np.linalg.cond(A))
    try:
        cov = s2 * np.linalg.inv(A.T @ A) / np.outer(scale, scale)
    except np.linalg.LinAlgError:
        cov = np.full((p, p), np.inf)
    k_lo, k_hi = _interval(ks, rss, s2)
    est = _estimates(names, theta, cov, cond, friction_scale(mass, gravity, 1.0, len(J)),
                     _profile_interval(rows, k_prof, 1, 3.84 * s2 + float(rss.min())))
    bad = [k for k in ("alpha", "mu_max", "inertia") if k in est and not est[k].identifiable]
    if bad:
        raise NotIdentifiable(", ".join(bad) + ": the data does not fix them ("
                              + "; ".join(_why(k, est[k], cond) for k in bad)
                              + "): record an excitation that accelerates and reverses every "
                              "wheel (trajectory profile 'excitation', twomr excite)")
    k_ok = bool(k_lo > ks[0] and k_hi < ks[-1] and k_hi / k_lo < MAX_K_RATIO)
    est["k_friction"] = Estimate(k_best, (k_lo, k_hi), (k_hi - k_lo) / (4 * k_best), k_ok)
    lag_lo, lag_hi = _interval(*lag_prof, s2)
    grid = lag_prof[0]
    # a lag cannot be negative: an interval reaching the grid's 0 is bounded there
    lag_ok = bool(lag_hi < grid[-1] and (lag_lo > grid[0] or lag == grid[0]))
    est["twist_lag"] = Estimate(lag * T, (lag_lo * T, lag_hi * T),
                                (lag_hi - lag_lo) * T / (4 * max(lag * T, T)), lag_ok)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    return Identification(
        estimates=est,
        fixed={"mass": mass, **({"inertia": inertia} if inertia is not None else {})},
        r2=1.0 - float(np.sum(resid ** 2)) / ss_tot if ss_tot > 0 else float("nan"),
        rows=int(n), condition=cond, residuals=resid, fitted=y - resid,
        k_profile=k_prof, lag_profile=(lag_prof[0] * T, lag_prof[1]),
        speed_resolution=speed_resolution(z, J),
        correlation=cov / np.outer(sd, sd) if np.all(sd > 0) else np.full((p, p), np.nan),
        regressors=tuple(PUBLIC_NAMES[x] for x in names),
        twist_noise_std=tuple(float(s) for s in np.std(
            z - smooth(z, smoothing_width(t, smoothing)), axis=0)),
        period=T)


def _profile_interval(rows: _Rows, k_profile, j: int, level: float) -> tuple:
    """Profile interval of coefficient ``j`` with ``k`` free: where ``min_k RSS <= level``.

    At a fixed ``k`` the residual of the least squares with coefficient ``j``
    held at ``c`` is ``RSS_k + (c - c_k)^2 / C_jj`` (``C = (Phi^T Phi)^-1``),
    so the profile over ``k`` is the union of those parabolas' intervals.
    ``k_profile`` is the scan's ``(k, RSS_k)``: only the ``k`` whose residual
    is under ``level`` contribute, so only they are solved again.
    """
    lo, hi = math.inf, -math.inf
    ks, rss = k_profile
    for k, r in zip(ks, rss):
        room = level - float(r)
        if room <= 0.0:
            continue
        theta, _, A, scale = _solve(*rows.at(k))
        try:
            c_jj = float(np.linalg.inv(A.T @ A)[j, j]) / scale[j] ** 2
        except np.linalg.LinAlgError:
            return (-math.inf, math.inf)
        half = math.sqrt(room * c_jj)
        lo, hi = min(lo, theta[j] - half), max(hi, theta[j] + half)
    return (float(lo), float(hi))


def _estimates(names, theta, cov, cond, fs_per_mu, beta_ci) -> dict:
    """Return the regression's constants as Estimates.

    f_s is reported as mu_max; beta's interval is the profile one over k.
    """
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    est = {}
    for name, val, err in zip(names, theta, se):
        if name == "f_s":
            val, err = val / fs_per_mu, err / fs_per_mu
        name = PUBLIC_NAMES[name]
        lo, hi = float(val - 1.96 * err), float(val + 1.96 * err)
        if name == "beta" and math.isfinite(beta_ci[0]):
            lo, hi = min(lo, beta_ci[0]), max(hi, beta_ci[1])
            err = (hi - lo) / (2 * 1.96)
        rel = float(err / abs(val)) if val != 0 and math.isfinite(err) else math.inf
        est[name] = Estimate(float(val), (lo, hi), rel,
                             bool(rel <= _max_rel_se(name) and val > 0 and cond < 1e8))
    return est


def speed_resolution(z, J) -> float:
    """Median change of a wheel's rim speed between samples where it changes [m/s].

    About the encoder step ``q / T`` for encoder odometry, the noise level for
    a noisy twist, and tiny for a perfect one.
    """
    dv = np.abs(np.diff(np.asarray(z, float) @ J.T, axis=0)).ravel()
    dv = dv[dv > 1e-12]
    return float(np.median(dv)) if dv.size else 0.0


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


__all__ = ["Estimate", "Identification", "LAG_GRID", "MAX_K_RATIO", "MAX_REL_SE",
           "MAX_REL_SE_BETA", "NotIdentifiable", "delayed", "identify", "smooth",
           "smoothing_width", "speed_resolution", "wheel_windows"]
