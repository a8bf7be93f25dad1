"""Metrics of a run: per-window tracking errors, sliding variables, chattering.

Pure module (numpy only).  A run is a dict of arrays keyed by
:data:`twomr_sim.engine.timeseries.COLUMNS`; windows are half-open ``[a, b)`` [s].

Rows may be incomplete: a recorded run can end (or lose a message) with an
odometry row whose controller answer was not recorded, so its error and
voltage columns hold NaN.  Every metric uses the rows where its own columns
are finite; one NaN never turns a window's figure into "n/a", and
``incomplete_rows`` says how many rows lacked something.

What each figure is measured against is part of the result
(:data:`AGAINST`): the errors ``e`` are the controller's own (the reference
minus its twist estimate, what the paper's claims are about); where the run
has the true state (a simulation, a bag with ground truth:
:data:`~twomr_sim.engine.timeseries.TRUTH_COLUMNS`) ``rms_e_true_*`` is the
error of the true twist, and the final distance is always the true pose's
when there is one (``final_distance_against`` says which).
"""

from __future__ import annotations

import numpy as np

from ..engine.timeseries import CHANNELS, TRUTH_COLUMNS, voltage_columns, wheel_count
from ..engine.windows import PAPER_WINDOWS, covers

#: Fewest rows a window must hold for a claim on it to be judged [-].
MIN_WINDOW_SAMPLES = 10
#: What the figures are measured against, as ``compute`` reports it.
AGAINST = {"e": "the controller's twist estimate (e = z_d - z_hat: the paper's errors)",
           "e_true": "the true twist (rms_e_true_*: z_d - nu)",
           "true_pose": "the true pose", "odometry_pose": "the odometry pose (the run has no "
           "true state)"}


def _finite_or_none(x):
    x = float(x)
    return x if np.isfinite(x) else None


def window(run: dict, a: float, b: float) -> np.ndarray:
    """Boolean mask of the rows with ``a <= t < b``."""
    t = run["t"]
    return (t >= a - 1e-9) & (t < b - 1e-9)


def rms(x) -> float:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def sample_periods(t) -> np.ndarray:
    """Length of time each row stands for (forward difference, last = previous) [s]."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return np.zeros_like(t)
    dt = np.diff(t)
    return np.append(dt, dt[-1])


#: The columns a complete row has besides the odometry (what the controller answered).
CONTROL_COLUMNS = ("e_vx", "e_vy", "e_w", "u1", "u2", "u3")


def incomplete_rows(run: dict) -> int:
    """Rows where any of :data:`CONTROL_COLUMNS` (and ``u4 ..`` of more wheels) is missing."""
    missing = np.zeros(run["t"].size, dtype=bool)
    for c in CONTROL_COLUMNS[:3] + voltage_columns(wheel_count(run)):
        missing |= ~np.isfinite(run[c])
    return int(missing.sum())


def chattering_index(run: dict, t_end: float | None = None) -> list:
    """Total variation of each wheel voltage divided by the run's length [V/s].

    ``sum_k |u_i[k+1] - u_i[k]| / (t_last - t_first)`` over the rows with
    ``t < t_end`` (default: all rows) where ``u_i`` is known (rows without a
    recorded answer are skipped, not counted as a jump).
    """
    t = run["t"]
    m = np.ones_like(t, dtype=bool) if t_end is None else t < t_end - 1e-9
    out = []
    for w in voltage_columns(wheel_count(run)):
        ok = m & np.isfinite(run[w])
        tt, u = t[ok], run[w][ok]
        span = float(tt[-1] - tt[0]) if tt.size > 1 else 0.0
        out.append(float(np.sum(np.abs(np.diff(u)))) / span if span > 0 else float("nan"))
    return out


def window_metrics(run: dict, a: float, b: float) -> dict:
    """RMS, max |e|, IAE and max |sigma| per channel over ``[a, b)``; first and max a_hat_w.

    ``samples`` counts the rows in the window and ``covered`` says whether the
    run spans all of it (:func:`covers`).
    """
    m = window(run, a, b)
    t = run["t"]
    dt_all = sample_periods(t)
    period = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    out = {"t_start": a, "t_end": b, "samples": int(m.sum()),
           "covered": bool(t.size and covers(float(t[0]), float(t[-1]), period, a, b))}
    for ch in CHANNELS:
        ok = m & np.isfinite(run["e_" + ch])
        e, dt = run["e_" + ch][ok], dt_all[ok]
        s = run["sigma_" + ch][m & np.isfinite(run["sigma_" + ch])]
        out["rms_e_" + ch] = _finite_or_none(rms(e))
        out["max_e_" + ch] = _finite_or_none(np.max(np.abs(e))) if e.size else None
        out["iae_" + ch] = _finite_or_none(np.sum(np.abs(e) * dt)) if e.size else None
        out["max_sigma_" + ch] = _finite_or_none(np.max(np.abs(s))) if s.size else None
        if ch + "_true" in run:                       # the true twist's error
            ok = m & np.isfinite(run[ch + "_true"]) & np.isfinite(run[ch + "_d"])
            out["rms_e_true_" + ch] = _finite_or_none(
                rms(run[ch + "_d"][ok] - run[ch + "_true"][ok])) if ok.any() else None
    a = run["a_hat_w"][m] if "a_hat_w" in run else np.array([])
    a = a[np.isfinite(a)]
    out["a_hat_w_first"] = _finite_or_none(a[0]) if a.size else None
    out["a_hat_w_max"] = _finite_or_none(np.max(a)) if a.size else None
    return out


def value_at(run: dict, column: str, t: float):
    """Value of ``column`` at the first row with ``t_row >= t`` (None if none)."""
    idx = np.searchsorted(run["t"], t - 1e-9)
    return _finite_or_none(run[column][idx]) if idx < run["t"].size else None


def _true_end(run: dict):
    """``(t, x, y, theta)`` of the last row with a true pose, or None."""
    if TRUTH_COLUMNS[0] not in run:
        return None
    ok = np.flatnonzero(np.isfinite(run["x_true"]) & np.isfinite(run["y_true"]))
    if not ok.size:
        return None
    i = int(ok[-1])
    return (float(run["t"][i]), float(run["x_true"][i]), float(run["y_true"][i]),
            float(run["theta_true"][i]))


def compute(run: dict, ideal_end=None, windows=None, t_end=None) -> dict:
    """All metrics of a run as a JSON-ready dict.

    ``ideal_end``: ``(x, y, theta)`` at the end of the reference-integrated
    path; ``t_end``: end of the run for chattering, energy and the largest
    voltage [s] (the last row, the final state, is excluded from those: the
    voltage computed from it is never applied).
    """
    windows = PAPER_WINDOWS if windows is None else windows
    t = run["t"]
    t_end = float(t[-1]) if t_end is None else t_end
    res = {"windows": {name: window_metrics(run, a, b) for name, (a, b) in windows.items()},
           "whole_run": window_metrics(run, float(t[0]), t_end)}
    final = (float(run["x"][-1]), float(run["y"][-1]), float(run["theta"][-1]))
    res["final_pose"] = {"t": float(t[-1]), "x": final[0], "y": final[1], "theta": final[2]}
    true = _true_end(run)
    if true is not None:
        res["final_true_pose"] = {"t": true[0], "x": true[1], "y": true[2], "theta": true[3]}
        # where the odometry thinks the robot ended, against where it did (0 where the
        # odometry pose is the true one; wheel odometry on a physics plant drifts)
        res["final_odometry_drift"] = float(np.hypot(final[0] - true[1], final[1] - true[2]))
    res["errors_against"] = AGAINST["e"] + ("; " + AGAINST["e_true"] if true else "")
    if ideal_end is not None:
        res["ideal_end"] = {"x": ideal_end[0], "y": ideal_end[1], "theta": ideal_end[2]}
        end = final if true is None else true[1:]
        res["final_distance_to_ideal_end"] = float(np.hypot(end[0] - ideal_end[0],
                                                            end[1] - ideal_end[1]))
        res["final_distance_against"] = AGAINST["odometry_pose" if true is None else
                                                "true_pose"]
    res["rows"] = int(t.size)
    res["incomplete_rows"] = incomplete_rows(run)
    res["chattering_index"] = chattering_index(run, t_end)
    m = t < t_end - 1e-9
    dt = sample_periods(t)
    energy = []
    wheels = voltage_columns(wheel_count(run))
    for w in wheels:
        ok = m & np.isfinite(run[w])
        energy.append(float(np.sum(run[w][ok] ** 2 * dt[ok])))
    res["control_energy"] = energy
    res["control_energy_total"] = float(sum(energy))
    volts = np.stack([run[w][m] for w in wheels])     # the applied ones
    res["max_abs_voltage"] = (float(np.max(np.abs(volts[np.isfinite(volts)])))
                              if np.isfinite(volts).any() else None)
    if np.isfinite(run["a_hat_w"]).any():
        res["a_hat"] = {ch: {"initial": _finite_or_none(run["a_hat_" + ch][0]),
                             "final": _finite_or_none(run["a_hat_" + ch][-1]),
                             "max": _finite_or_none(np.nanmax(run["a_hat_" + ch]))}
                        for ch in CHANNELS}
    return res
