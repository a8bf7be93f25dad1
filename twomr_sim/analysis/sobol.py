"""Sobol' sensitivity indices of a Monte-Carlo study, by SALib (``--method sobol``).

Pure module (numpy; SALib, an optional dependency, imported when a Sobol'
study runs).  Where the default ranking (:func:`twomr_sim.analysis.study_analysis.
rank_regression`) fits one monotone trend per parameter on plain random draws,
Sobol' indices split the variance of a figure among the parameters without
assuming any shape: the total-order index ``ST`` of a parameter is the share of
the variance that goes when it alone is fixed (its own effect and all its
interactions), the first-order ``S1`` the share it explains alone.  They need
Saltelli's sample: ``base x (D + 2)`` plants for ``D`` varied parameters
(second-order indices are not computed), and one fixed noise sequence for
every run (the same ``noise_seed``), so that a figure is a function of the
parameters alone.
"""

from __future__ import annotations

import importlib.util
import math

import numpy as np

__all__ = ["available", "problem_of", "sample_table", "indices", "is_power_of_two",
           "NUM_RESAMPLES", "CONFIDENCE"]

#: Bootstrap resamples SALib draws for each index's confidence interval [-].
NUM_RESAMPLES = 200
#: Confidence level of those intervals [-].
CONFIDENCE = 0.95


def available() -> bool:
    """Tell whether SALib is installed (without importing it)."""
    return importlib.util.find_spec("SALib") is not None


def is_power_of_two(n: int) -> bool:
    """Tell whether ``n`` is 1, 2, 4, 8, ... (Sobol' sequences keep their balance then)."""
    return n >= 1 and n & (n - 1) == 0


def _components(key: str, dist: str, values: dict, vector: bool):
    """Yield ``(name, key, index, dist, (a, b))`` of each varied component of one entry."""
    first, second = ("low", "high") if dist == "uniform" else ("mean", "std")
    a = np.atleast_1d(values[first]).astype(float)
    b = np.atleast_1d(values[second]).astype(float)
    for i in range(a.size):
        varied = b[i] > a[i] if dist == "uniform" else b[i] > 0.0
        if varied:
            name = f"{key}[{i}]" if vector else key
            yield name, key, (i if vector else None), dist, (float(a[i]), float(b[i]))


def problem_of(ranges: dict, vector_keys) -> dict:
    """Build SALib's problem of the ranges: every varied scalar and vector component.

    ``ranges``: :func:`twomr_sim.analysis.study_plan.load_ranges`' result;
    ``vector_keys``: the names of 3-vector parameters.  A uniform entry gives
    bounds ``[low, high]`` (``unif``), a normal one ``[mean, std]`` (``norm``);
    a component with ``low == high`` or ``std == 0`` is constant and left out.
    The returned dict also carries ``"_where"``: ``(key, index)`` of each name
    and ``"_fixed"``: the constant parameters' values.
    """
    names, bounds, dists, where, fixed = [], [], [], [], {}
    for key, (dist, values) in ranges.items():
        vector = key in vector_keys
        comps = list(_components(key, dist, values, vector))
        for name, k, i, d, ab in comps:
            names.append(name)
            bounds.append(list(ab))
            dists.append("unif" if d == "uniform" else "norm")
            where.append((k, i))
        first = values["low"] if dist == "uniform" else values["mean"]
        fixed[key] = np.asarray(first, dtype=float)
    return {"num_vars": len(names), "names": names, "bounds": bounds, "dists": dists,
            "_where": where, "_fixed": fixed}


def _salib(prob: dict) -> dict:
    """Return the problem as SALib takes it: without this module's ``_`` keys."""
    return {k: v for k, v in prob.items() if not k.startswith("_")}


def sample_table(ranges: dict, base: int, seed: int, vector_keys, limits: dict) -> tuple:
    """Saltelli's sample as a study table: ``(table, problem, runs)``.

    ``base``: the base sample count (a power of two); ``runs = base x (D + 2)``.
    ``limits``: ``{key: (low, high)}`` each parameter's accepted range, where
    normal draws are clipped (as :func:`~twomr_sim.analysis.study_plan.draw_table`
    does).  Every run gets the same ``noise_seed`` (derived from ``seed``).
    Raises ValueError when no parameter varies.
    """
    from SALib.sample import sobol as saltelli
    prob = problem_of(ranges, vector_keys)
    if prob["num_vars"] == 0:
        raise ValueError("every range is a single value: nothing for Sobol' indices to rank")
    x = saltelli.sample(_salib(prob), base, calc_second_order=False, seed=seed)
    runs = x.shape[0]
    table = {}
    for key, value in prob["_fixed"].items():
        shape = (runs, 3) if key in vector_keys else (runs,)
        table[key] = np.broadcast_to(value, shape).astype(float).copy()
    for j, (key, i) in enumerate(prob["_where"]):
        if i is None:
            table[key][:] = x[:, j]
        else:
            table[key][:, i] = x[:, j]
    for key in table:
        lo, hi = limits.get(key, (-math.inf, math.inf))
        table[key] = np.clip(table[key], lo, hi)
    noise_seed = int(np.random.default_rng(seed).integers(0, 2**31 - 1))
    table["noise_seed"] = np.full(runs, noise_seed, dtype=np.int64)
    return table, prob, runs


def indices(prob: dict, y, seed: int = 0) -> dict | None:
    """Sobol' first- and total-order indices of the figure ``y`` (one value per run).

    ``{"st": {name: ST}, "st_conf": {...}, "s1": {...}, "s1_conf": {...},
    "runs": n}``, names sorted by ``ST``, largest first; the ``*_conf`` are
    the half-widths of SALib's bootstrap intervals at :data:`CONFIDENCE`.
    None when a run has no finite figure (SALib needs every run) or the
    figure does not vary (no variance to split).
    """
    from SALib.analyze import sobol as analyze
    y = np.asarray(y, dtype=float)
    if not np.all(np.isfinite(y)) or np.ptp(y) == 0.0:
        return None
    si = analyze.analyze(_salib(prob), y, calc_second_order=False, num_resamples=NUM_RESAMPLES,
                         conf_level=CONFIDENCE, print_to_console=False, seed=seed)
    names = prob["names"]
    order = np.argsort(-np.asarray(si["ST"]))
    pick = {key: {names[i]: float(si[key][i]) for i in order}
            for key in ("ST", "ST_conf", "S1", "S1_conf")}
    return {"st": pick["ST"], "st_conf": pick["ST_conf"], "s1": pick["S1"],
            "s1_conf": pick["S1_conf"], "runs": int(y.size)}
