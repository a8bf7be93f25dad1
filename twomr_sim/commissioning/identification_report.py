"""What ``twomr identify`` shows and writes: the estimates, the validation, their figures.

``summary_table`` is what it prints; ``report_markdown`` (``NAME.md``) and
``report_json`` (``NAME.json``, read by tools such as a tuner) are written
beside the params file; ``residual_plot`` and ``validation_plot`` are the
figures.  Numbers only come from the
:class:`~twomr_sim.commissioning.identify.Identification` and the
:class:`~twomr_sim.commissioning.validation.Validation` given.
"""

from __future__ import annotations

import json
import math

import numpy as np

from twomr_control.parameters.table import spec_map

from .identified_params import ORDER
from .identify import MAX_K_RATIO, MAX_REL_SE, MAX_REL_SE_BETA
from ..analysis.plotting import pyplot

CHANNELS = ("vx", "vy", "w")


def unit(name: str) -> str:
    """Return an estimate's unit: the parameter table's, or seconds for the twist lag."""
    return "s" if name == "twist_lag" else spec_map("plant_node")[name].unit


def _rows(res) -> list:
    return [k for k in ORDER + ("twist_lag",) if k in res.estimates]


def summary_table(res) -> str:
    """Tabulate an Identification's estimates in markdown (what ``twomr identify`` prints)."""
    lines = ["| constant | estimate | 95 % interval | identified |", "|---|---|---|---|"]
    for key in _rows(res):
        e = res.estimates[key]
        lines.append(f"| {key} [{unit(key)}] | {e.value:.4g} | [{e.ci95[0]:.4g}, "
                     f"{e.ci95[1]:.4g}] | {'yes' if e.identifiable else 'no'} |")
    noise = ", ".join(f"{s:.3g}" for s in res.twist_noise_std)
    lines.append(f"\nR^2 = {res.r2:.4f} over {res.rows} rows; condition number "
                 f"{res.condition:.3g}; speed resolution of the data "
                 f"{res.speed_resolution * 1e3:.2f} mm/s; twist noise [{noise}]")
    return "\n".join(lines)


#: A channel's held-out fit at least this is good enough for a nominal model [%].
FIT_OK = 90.0
#: Share of lags a residual-voltage cross-correlation may have outside the 99 % bound
#: before the voltages are said to explain the error (1 % by chance) [-].
CROSS_OK = 0.05


#: What an identified constant means on each physics: on MuJoCo the friction is a Coulomb
#: torque on each hinge plus the contacts, not the paper's atan law (mujoco.md).
MEANING = {
    "paper": {},
    "mujoco": {"mu_max": "the hinge's Coulomb torque as m g mu_max / 3 at the rim "
                         "(mujoco_rim_friction_fraction x mu_max), plus contact losses",
               "k_friction": "none: a Coulomb torque is infinitely sharp, so k runs to its "
                             "bound",
               "inertia": "the body's plus what the wheels and rollers add as they turn",
               "beta": "the back-EMF, plus the rollers' and contacts' losses"},
}


def against_robot(res, plant) -> list:
    """Return ``[(name, estimate, the robot's value, ratio, meaning)]`` for a simulated robot.

    ``plant``: the robot's ``plant_node`` parameters (known in simulation); the
    ratio is estimate / robot's value (NaN where the robot's is 0).
    """
    meaning = MEANING.get(plant["physics"], {})
    out = []
    for name in ("inertia", "alpha", "beta", "mu_max", "k_friction"):
        if name not in res.estimates:
            continue
        est, true = float(res.estimates[name].value), float(plant[name])
        if name == "mu_max" and plant["physics"] == "mujoco":
            true *= float(plant["mujoco_rim_friction_fraction"])
        out.append((name, est, true, est / true if true else math.nan,
                    meaning.get(name, "the paper's constant")))
    return out


def against_robot_table(rows) -> str:
    """Markdown table of :func:`against_robot`'s rows."""
    lines = ["| constant | identified | the robot's | ratio | what it is on this physics |",
             "|---|---|---|---|---|"]
    lines += [f"| {n} [{unit(n)}] | {e:.4g} | {t:.4g} | {r:.3f} | {m} |"
              for n, e, t, r, m in rows]
    return "\n".join(lines) + "\n"


def channel_verdict(v, c: int) -> str:
    """Return the held-out verdict of channel ``c``, in words: the fit, then the voltages.

    The fit is good at :data:`FIT_OK` or more.  A residual correlated with a
    voltage on more than :data:`CROSS_OK` of the lags is an effect of that
    voltage the model misses (a delay, a dead band, a slew limit), said with
    its size against the white bound.  The autocorrelation is reported, not
    judged: a simulation error adds up slowly and is rarely white even for a
    good model.
    """
    fit = v.fit_percent[c]
    out = f"good fit ({fit:.1f} %)" if fit >= FIT_OK else \
        f"poor fit ({fit:.1f} % < {FIT_OK:g} %)"
    bad = [i for i in range(v.outside_cross.shape[1]) if v.outside_cross[c, i] > CROSS_OK]
    if not bad:
        return out + "; residual uncorrelated with the voltages"
    worst = max(float(np.max(np.abs(v.crosscorr[c, i]))) for i in bad)
    return (out + "; residual correlated with " + ", ".join(f"u{i + 1}" for i in bad)
            + f" (|r| up to {worst:.3f}, white bound {v.bound:.3f}): an effect of "
            + ("that voltage" if len(bad) == 1 else "those voltages") + " the model misses")


def validation_table(v) -> str:
    """Tabulate the held-out fit and the residual tests per channel in markdown."""
    wheels = [f"u{i + 1}" for i in range(v.outside_cross.shape[1])]
    lines = ["| channel | fit [%] | autocorrelation outside 99 % bound (not judged) | "
             f"cross-correlation with {', '.join(wheels)} outside (max abs) | verdict |",
             "|---|---|---|---|---|"]
    for c, name in enumerate(CHANNELS):
        cross = ", ".join(f"{100 * v.outside_cross[c, i]:.0f} % "
                          f"({np.max(np.abs(v.crosscorr[c, i])):.3f})"
                          for i in range(len(wheels)))
        lines.append(f"| {name} | {v.fit_percent[c]:.1f} | {100 * v.outside_auto[c]:.0f} % "
                     f"| {cross} | {channel_verdict(v, c)} |")
    lines.append(f"\n{len(v.t)} held-out samples ({v.t[-1] - v.t[0]:.1f} s); 99 % bound of a "
                 f"white sequence {v.bound:.3f}; lags up to {v.autocorr.shape[1] - 1} samples")
    return "\n".join(lines)


def report_markdown(res, validation, source: str, files: dict) -> str:
    """``NAME.md``: the estimates, the fit's numbers, the validation and how to read them."""
    names = list(res.regressors)
    corr = ["| | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for i, n in enumerate(names):
        corr.append(f"| {n} | " + " | ".join(f"{res.correlation[i, j]:+.2f}"
                                             for j in range(len(names))) + " |")
    fixed = ", ".join(f"{k} {v:g}" for k, v in res.fixed.items())
    parts = [
        f"# twomr identify: {source}", "",
        f"Given: {fixed}. Files: " + ", ".join(f"{k} `{v}`" for k, v in files.items()) + ".",
        "", "## Estimates", "", summary_table(res), "",
        f"Identified: relative standard error at most {MAX_REL_SE:.0%} "
        f"(beta {MAX_REL_SE_BETA:.0%}, its interval taken over k's), k_friction's interval "
        f"narrower than a factor {MAX_K_RATIO:g}. A constant not identified is commented "
        "out in the params file, so your value stays in force.", "",
        "## Correlation of the estimates", "", *corr, "",
        f"Condition number of the scaled regressor: {res.condition:.3g}.", ""]
    if validation is None:
        parts += ["## Validation", "", "None: run with `--holdout FRACTION` (> 0) to check the "
                  "model on data it was not fitted to.", ""]
    else:
        parts += ["## Validation on held-out data", "",
                  "The identified model, driven by the recorded voltages from the measured "
                  "twist at the start of the held-out part, simulated over it:", "",
                  validation_table(validation), "",
                  "Fit: 100 (1 - |z - z_sim| / |z - mean z|). A simulation error is rarely "
                  "white (slow model errors add up); a fit near 100 % and cross-correlations "
                  "with the voltages inside the bound are what a nominal model needs.", ""]
    return "\n".join(parts)


def _finite(x):
    x = float(x)
    return x if math.isfinite(x) else None


def report_json(res, validation, source: str) -> str:
    """``NAME.json``: every number of the report, for tools (units from :func:`unit`)."""
    doc = {
        "source": source,
        "fixed": {k: float(v) for k, v in res.fixed.items()},
        "estimates": {k: {"value": _finite(e.value), "ci95": [_finite(x) for x in e.ci95],
                          "rel_se": _finite(e.rel_se), "identified": bool(e.identifiable),
                          "unit": unit(k)}
                      for k, e in res.estimates.items()},
        "fit": {"r2": _finite(res.r2), "rows": res.rows, "condition": _finite(res.condition),
                "regressors": list(res.regressors),
                "correlation": [[_finite(x) for x in row] for row in res.correlation]},
        "data": {"period": res.period, "speed_resolution": res.speed_resolution,
                 "twist_noise_std": list(res.twist_noise_std)},
        "validation": None if validation is None else {
            "samples": int(len(validation.t)), "fit_percent": list(validation.fit_percent),
            "bound99": validation.bound, "outside_auto": list(validation.outside_auto),
            "verdict": {name: channel_verdict(validation, c) for c, name in enumerate(CHANNELS)},
            "outside_cross": validation.outside_cross.tolist(),
            "max_abs_cross": np.max(np.abs(validation.crosscorr), axis=2).tolist()},
    }
    return json.dumps(doc, indent=2) + "\n"


def residual_plot(res, path) -> None:
    """Residuals against fitted values, and their histogram, into ``path`` (PNG)."""
    plt = pyplot()
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(res.fitted, res.residuals, ".", ms=2)
    a.axhline(0.0, color="k", lw=0.5)
    a.set_xlabel("fitted momentum change per wheel [N s]")
    a.set_ylabel("residual [N s]")
    a.set_title(f"twomr identify: R^2 = {res.r2:.4f}")
    n = len(res.residuals)
    b.hist(res.residuals, bins=int(min(50, max(5, n // 10))))
    b.set_xlabel("residual [N s]")
    b.set_ylabel("samples")
    fig.tight_layout()
    fig.savefig(path, dpi=110, format="png")
    plt.close(fig)


def validation_plot(v, path) -> None:
    """Measured against simulated twist, and the residual correlations, into ``path`` (PNG)."""
    plt = pyplot()
    fig, ax = plt.subplots(3, 3, figsize=(13, 8))
    lags = np.arange(v.autocorr.shape[1])
    both = np.arange(-lags[-1], lags[-1] + 1)
    for c, name in enumerate(CHANNELS):
        a = ax[c, 0]
        a.plot(v.t, v.z[:, c], lw=0.6, label="measured")
        a.plot(v.t, v.z_sim[:, c], lw=0.8, label="identified model")
        a.set_ylabel(f"{name} [{'rad/s' if name == 'w' else 'm/s'}]")
        a.set_title(f"{name}: fit {v.fit_percent[c]:.1f} %", fontsize=9)
        ax[c, 1].stem(lags, v.autocorr[c], basefmt=" ")
        ax[c, 1].set_title(f"residual autocorrelation ({name})", fontsize=9)
        for i in range(v.crosscorr.shape[1]):
            ax[c, 2].plot(both, v.crosscorr[c, i], lw=0.8, label=f"u{i + 1}")
        ax[c, 2].set_title(f"cross-correlation with the voltages ({name})", fontsize=9)
        for a in ax[c, 1:]:
            a.axhspan(-v.bound, v.bound, color="0.85", zorder=0)
    ax[0, 0].legend(fontsize=8)
    ax[0, 2].legend(fontsize=8)
    ax[2, 0].set_xlabel("t [s]")
    ax[2, 1].set_xlabel("lag [samples]")
    ax[2, 2].set_xlabel("lag [samples] (positive: the voltage leads)")
    fig.tight_layout()
    fig.savefig(path, dpi=100, format="png")
    plt.close(fig)


__all__ = ["CHANNELS", "CROSS_OK", "FIT_OK", "channel_verdict", "report_json", "report_markdown",
           "residual_plot",
           "summary_table", "unit", "validation_plot", "validation_table"]
