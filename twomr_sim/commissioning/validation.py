"""An identified model against data it was not fitted to (what MATLAB's compare and resid show).

Pure module (numpy).  The model, driven by the recorded voltages from the
measured twist at the start of the held-out data, is simulated over it (a
simulation, not a one-step prediction: the errors add up as they would in
the controller's nominal model); then

* the fit per channel, ``100 (1 - |z - z_sim| / |z - mean(z)|)`` [%]
  (normalized root-mean-square error; 100 % is a perfect fit, 0 % no better
  than the mean);
* the residual ``e = z - z_sim``: its autocorrelation (is anything left to
  model?) and its cross-correlation with each wheel's voltage (does the
  error still depend on the input?) for lags up to :data:`MAX_LAG`, with
  the 99 % bound ``2.58 / sqrt(N)`` of a white sequence.

A simulation error is rarely white (the model's small errors are slow);
what matters most for a controller's nominal model is the fit and a
cross-correlation inside the bounds.  Derivation: identification.md.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from twomr_control.robot.model import RobotParams, stable_step
from twomr_control.robot.rhs import make_body_rhs

from ..engine.integrator import advance, substeps
from .identify import delayed

#: Largest lag of the residual correlations [samples].
MAX_LAG = 25
#: Two-sided 99 % quantile of the standard normal: the bound of a white sequence's
#: correlation is Z99 / sqrt(N) [-].
Z99 = 2.5758
#: Longest RK4 sub-step of the simulation [s], shortened as the plant shortens it
#: for a stiff friction (:func:`twomr_control.robot.model.stable_step`).
SIM_STEP = 0.001


@dataclass(frozen=True)
class Validation:
    """The model on held-out data.

    ``t`` [s], ``z`` measured and ``z_sim`` simulated body twist (n, 3);
    ``fit_percent`` per channel (vx, vy, w) [%]; ``autocorr`` (3, MAX_LAG+1)
    of each channel's residual at lags 0..MAX_LAG; ``crosscorr`` (3, 3,
    2 MAX_LAG+1) of channel c's residual with wheel i's voltage at lags
    -MAX_LAG..MAX_LAG (positive: the voltage leads); ``bound`` the 99 %
    bound [-]; ``outside_auto`` (3,) and ``outside_cross`` (3, 3) the share
    of lags (the autocorrelation's lag 0 left out) beyond it [-].
    """

    t: np.ndarray
    z: np.ndarray
    z_sim: np.ndarray
    fit_percent: tuple
    autocorr: np.ndarray
    crosscorr: np.ndarray
    bound: float
    outside_auto: tuple
    outside_cross: np.ndarray


def identified_model(res, base: RobotParams) -> RobotParams:
    """Return ``base`` (the layout, gravity, the user's values) with what ``res`` identified.

    ``res`` an :class:`~twomr_sim.commissioning.identify.Identification`;
    constants it did not fix keep ``base``'s values.
    """
    fields = set(RobotParams.__dataclass_fields__)
    new = {k: float(v) for k, v in res.fixed.items() if k in fields}
    new.update({k: e.value for k, e in res.estimates.items() if k in fields and e.identifiable})
    return replace(base, **new)


def simulate_twist(p: RobotParams, t, u, nu0, lag: float = 0.0) -> np.ndarray:
    """Body twist of the model ``p`` under the voltages ``u`` held over ``[t_j, t_j+1)``.

    Starts from the twist ``nu0`` [m/s, m/s, rad/s] at ``t[0]`` (no
    disturbance); returns the twist as a sensor ``lag`` [s] late would
    report it at each ``t_j`` (n, 3).
    """
    t, u = np.asarray(t, float), np.asarray(u, float)
    rhs = make_body_rhs(p)
    x = (0.0, 0.0, 0.0, *(float(v) for v in nu0))
    out = np.empty((len(t), 3))
    out[0] = x[3:]
    step = min(SIM_STEP, stable_step(p))
    for j in range(len(t) - 1):
        T = float(t[j + 1] - t[j])
        x = advance(rhs, float(t[j]), x, tuple(float(v) for v in u[j]), T,
                    substeps(T, step))
        out[j + 1] = x[3:]
    if lag > 0.0:       # what a late sensor shows at t_j is the twist at t_j - lag
        out = np.column_stack([np.interp(t - lag, t, out[:, c]) for c in range(3)])
    return out


def fit_percent(z, z_sim) -> tuple:
    """Return the normalized root-mean-square fit per column [%] (100: perfect; 0: the mean's)."""
    z, z_sim = np.asarray(z, float), np.asarray(z_sim, float)
    num = np.linalg.norm(z - z_sim, axis=0)
    den = np.linalg.norm(z - z.mean(axis=0), axis=0)
    return tuple(float(100.0 * (1.0 - n / d)) if d > 0 else float("nan")
                 for n, d in zip(num, den))


def correlation(a, b, max_lag: int) -> np.ndarray:
    """Return the normalized cross-correlation ``r(tau) = mean(a[j+tau] b[j]) / (sd_a sd_b)``.

    Means removed; ``tau = -max_lag .. max_lag``; zeros where a series is
    constant.
    """
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    n = len(a)
    sd = float(np.std(a) * np.std(b))
    if sd == 0.0:
        return np.zeros(2 * max_lag + 1)
    r = [float(np.dot(a[tau:], b[:n - tau])) if tau >= 0
         else float(np.dot(a[:n + tau], b[-tau:])) for tau in range(-max_lag, max_lag + 1)]
    return np.array(r) / (n * sd)


def validate(p: RobotParams, t, z, u, lag: float = 0.0, max_lag: int = MAX_LAG) -> Validation:
    """Simulate ``p`` over held-out ``(t, z, u)`` and analyse the residual.

    ``lag`` [s]: the twist's measured lag (the model starts from the twist
    the lagged sample implies, and is compared as the sensor would show it).
    """
    t, z, u = (np.asarray(a, float) for a in (t, z, u))
    if len(t) < 4 * max_lag:
        raise ValueError(f"{len(t)} held-out samples: at least {4 * max_lag} are needed")
    z_sim = simulate_twist(p, t, u, delayed(t, z, lag)[0], lag)
    e = z - z_sim
    bound = Z99 / np.sqrt(len(t))
    auto = np.array([correlation(e[:, c], e[:, c], max_lag)[max_lag:] for c in range(3)])
    cross = np.array([[correlation(e[:, c], u[:, i], max_lag) for i in range(u.shape[1])]
                      for c in range(3)])         # (3, N wheels, lags)
    return Validation(
        t=t, z=z, z_sim=z_sim, fit_percent=fit_percent(z, z_sim), autocorr=auto,
        crosscorr=cross, bound=float(bound),
        outside_auto=tuple(float(np.mean(np.abs(a[1:]) > bound)) for a in auto),
        outside_cross=np.mean(np.abs(cross) > bound, axis=2))


__all__ = ["MAX_LAG", "SIM_STEP", "Validation", "Z99", "correlation", "fit_percent",
           "identified_model", "simulate_twist", "validate"]
