"""What a Monte-Carlo study's runs say beyond percentiles: confidence, worst case, influence.

Pure module (numpy).

- :func:`bootstrap_percentiles`: each reported percentile with a bootstrap
  confidence interval, so two studies can be compared honestly;
- :func:`worst_run`: the run with the largest value of a figure, with its
  parameters and the ``twomr sim`` command line that reproduces it;
- :func:`rank_regression`: which perturbed parameter moves a figure most, by
  standardized rank regression coefficients (SRRC) on the plain Monte-Carlo
  sample: the ranks of the figure regressed on the ranks of every parameter
  (each vector component on its own); ``R^2`` says how much of the figure's
  rank variation that monotone, additive picture explains.
"""

from __future__ import annotations

import shlex

import numpy as np

__all__ = ["bootstrap_percentiles", "worst_run", "sim_command", "parameter_columns",
           "readable_name",
           "rank_regression"]

#: Bootstrap resamples and the confidence level of the intervals.
BOOTSTRAP_RESAMPLES = 1000
CONFIDENCE = 0.95
#: Fewest runs a bootstrap interval is computed from [-].
MIN_INTERVAL_RUNS = 2


def bootstrap_percentiles(values, percentiles=(5, 50, 95), resamples: int = BOOTSTRAP_RESAMPLES,
                          seed: int = 0) -> dict:
    """Return ``{p: (estimate, low, high)}``: percentile ``p`` and its bootstrap interval.

    The percentile interval of ``resamples`` resamples with replacement
    (level :data:`CONFIDENCE`); NaN values are left out.  Seeded, so a study
    reports the same intervals every time.  Fewer than :data:`MIN_INTERVAL_RUNS`
    values give no interval (``low``, ``high`` None): resampling one value
    would give a zero-width one.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {}
    if v.size < MIN_INTERVAL_RUNS:
        return {p: (float(np.percentile(v, p)), None, None) for p in percentiles}
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, v.size, size=(resamples, v.size))
    boot = np.percentile(v[idx], percentiles, axis=1)      # (len(percentiles), resamples)
    a = 100.0 * (1.0 - CONFIDENCE) / 2.0
    out = {}
    for p, b in zip(percentiles, boot):
        lo, hi = np.percentile(b, [a, 100.0 - a])
        out[p] = (float(np.percentile(v, p)), float(lo), float(hi))
    return out


def worst_run(values) -> int | None:
    """Return the index of the largest finite value (None if there is none)."""
    v = np.asarray(values, dtype=float)
    if not np.isfinite(v).any():
        return None
    return int(np.nanargmax(np.where(np.isfinite(v), v, -np.inf)))


def _value_text(value) -> str:
    a = np.atleast_1d(np.asarray(value, dtype=float))
    if a.size == 1 and np.ndim(value) == 0:
        return repr(float(a[0]))
    return "[" + ",".join(repr(float(x)) for x in a) + "]"


def sim_command(config_files, controller: str, plant_values: dict, out: str,
                overrides=()) -> str:
    """Return the ``twomr sim`` command line that runs one study row on its own.

    ``plant_values``: ``{plant_node parameter: value}`` of the row (the noise
    seed and a study's integration step included); ``overrides``: the study's
    own ``-p NODE.NAME:=VALUE`` items, which come first.
    """
    args = ["twomr", "sim"]
    for f in config_files:
        args += ["--params", str(f)]
    for item in overrides:
        args += ["-p", item]
    for k, v in plant_values.items():
        text = str(int(v)) if k == "noise_seed" else _value_text(v)
        args += ["-p", f"plant_node.{k}:={text}"]
    args += ["--controllers", controller, "--out", out]
    return " ".join(shlex.quote(a) for a in args)


def readable_name(column: str) -> str:
    """``odom_twist_noise_std[1]`` -> ``odom_twist_noise_std vy [m/s]``: a label with units.

    The unit is the plant parameter's (a vector's, per component); a vector's
    components are named as its meaning has them (twist vx, vy, w; pose x, y,
    theta; direction x, y, w; wheels 1, 2, 3).
    """
    from twomr_control.parameters.table import spec_map
    base, _, index = column.partition("[")
    spec = spec_map("plant_node").get(base)
    if spec is None:
        return column
    units = [u.strip() for u in spec.unit.split(",")] if spec.unit else []
    if not index:
        return f"{base} [{spec.unit}]" if spec.unit and spec.unit != "-" else base
    i = int(index.rstrip("]"))
    parts = ("vx", "vy", "w") if "twist" in base else ("x", "y", "theta") if "pose" in base \
        else ("x", "y", "w") if "direction" in base \
        else ("wheel 1", "wheel 2", "wheel 3") if base.startswith("wheel") else None
    part = parts[i] if parts and i < len(parts) else str(i)
    unit = units[i] if i < len(units) else (units[0] if units else "")
    return f"{base} {part}" + (f" [{unit}]" if unit and unit != "-" else "")


def parameter_columns(table: dict) -> dict:
    """Return ``{name: column}`` of the perturbed parameters, a vector's components apart.

    A vector parameter ``k`` (an ``(n, 3)`` column) gives ``k[0]``, ``k[1]``,
    ``k[2]``; ``noise_seed`` and constant columns are left out (no rank to
    regress on).
    """
    cols = {}
    for k, v in table.items():
        if k == "noise_seed":
            continue
        a = np.asarray(v, dtype=float)
        parts = {k: a} if a.ndim == 1 else {f"{k}[{i}]": a[:, i] for i in range(a.shape[1])}
        for name, c in parts.items():
            if np.ptp(c) > 0.0:
                cols[name] = c
    return cols


def _ranks(x: np.ndarray) -> np.ndarray:
    """Return the ranks of ``x`` (0..n-1; ties in draw order: continuous draws have none)."""
    r = np.empty(x.size)
    r[np.argsort(x, kind="stable")] = np.arange(x.size)
    return r


def rank_regression(columns: dict, y) -> dict | None:
    """Return the SRRC of each column for the figure ``y``, and the regression's ``R^2``.

    ``{"srrc": {name: coefficient}, "r2": float, "runs": n}`` with the names
    sorted by ``|coefficient|``, largest first; None when fewer runs than
    parameters + 2 are finite (the regression is not determined).
    """
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    names = list(columns)
    if ok.sum() < len(names) + 2 or not names:
        return None
    Y = _ranks(y[ok])
    X = np.column_stack([_ranks(np.asarray(columns[n], dtype=float)[ok]) for n in names])
    Y = (Y - Y.mean()) / Y.std()
    X = (X - X.mean(axis=0)) / X.std(axis=0)
    coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
    resid = Y - X @ coef
    r2 = float(1.0 - resid @ resid / (Y @ Y))
    order = np.argsort(-np.abs(coef))
    return {"srrc": {names[i]: float(coef[i]) for i in order}, "r2": r2,
            "runs": int(ok.sum())}
