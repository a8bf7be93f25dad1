"""A Monte-Carlo study's plan: the perturbation ranges, and the table of plants drawn from them.

Pure module (numpy, PyYAML).  Reads the ranges file (``config/montecarlo.yaml``,
``twomr_msgs_docs/montecarlo.md``) and draws one table of plant constants per
study: the same plants for every controller, so the controllers are compared
on the same robots.  :mod:`twomr_sim.analysis.study_run` simulates the table,
:mod:`twomr_sim.analysis.montecarlo` writes what it says.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from twomr_control.parameters.table import ParamError, spec_map

from ..engine.batch import PERTURBABLE, VECTOR

__all__ = ["DISTRIBUTIONS", "RANGED", "RangesError", "draw_table", "load_ranges", "param_limits"]

#: Parameters the ranges file may name (noise_seed is drawn per run, not ranged).
RANGED = tuple(p for p in PERTURBABLE if p != "noise_seed")
DISTRIBUTIONS = ("uniform", "normal")


class RangesError(ValueError):
    """A bad entry in the ranges file; ``str()`` names the file and the entry."""


def _entry_values(spec, entry: dict, key: str, where: str):
    """Check one ranges entry against the parameter's own range; return it normalised."""
    dist = entry.get("distribution", "uniform")
    if dist not in DISTRIBUTIONS:
        raise RangesError(f"{where}: distribution {dist!r}: accepted uniform or normal")
    need = ("low", "high") if dist == "uniform" else ("mean", "std")
    extra = set(entry) - {"distribution", *need}
    if extra or any(k not in entry for k in need):
        raise RangesError(f"{where}: a {dist} entry has exactly {need[0]} and {need[1]} "
                          f"(got {sorted(entry)})")
    vec = key in VECTOR
    vals = {}
    for k in need:
        v = entry[k]
        v = [v] * 3 if vec and isinstance(v, (int, float)) else v
        if vec and not (isinstance(v, list) and len(v) == 3):
            raise RangesError(f"{where}.{k}: a number or a list of 3 numbers")
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise RangesError(f"{where}.{k} = {v!r}: not a number") from None
        if not np.all(np.isfinite(arr)):
            raise RangesError(f"{where}.{k} = {v!r}: not finite")
        vals[k] = arr
    if dist == "uniform":
        lo, hi = vals["low"], vals["high"]
        if np.any(lo > hi):
            raise RangesError(f"{where}: low {lo.tolist()} > high {hi.tolist()}")
        ends = (lo, hi)
    else:
        if np.any(vals["std"] < 0):
            raise RangesError(f"{where}: std must be >= 0")
        ends = (vals["mean"] - 3 * vals["std"], vals["mean"] + 3 * vals["std"])
    for end in ends:                  # inside the parameter's own accepted range
        try:
            spec.validate(end.tolist() if vec else float(end), "plant_node")
        except ParamError as exc:
            what = "low/high" if dist == "uniform" else "mean +- 3 std"
            raise RangesError(f"{where}: {what} leaves the parameter's range: "
                              f"{exc.accepted}") from None
    return dist, vals


def load_ranges(path) -> dict:
    """``{name: (distribution, {low, high} | {mean, std})}`` from a ranges YAML file."""
    from twomr_control.parameters.config import TextFileError, read_utf8
    path = Path(path)
    try:
        doc = yaml.safe_load(read_utf8(path))
    except TextFileError as exc:
        raise RangesError(f"{path}:{exc.line}: {exc.reason}" if exc.line else
                          f"{path}: {exc.reason}") from None
    except yaml.YAMLError as exc:
        raise RangesError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(doc, dict) or set(doc) != {"plant_node"} or \
            not isinstance(doc["plant_node"], dict):
        raise RangesError(f"{path}: expected one block 'plant_node:' of entries "
                          "'NAME: {distribution: uniform, low: L, high: H}'")
    specs = spec_map("plant_node")
    out = {}
    for key, entry in doc["plant_node"].items():
        where = f"{path}: plant_node.{key}"
        if key not in RANGED:
            raise RangesError(f"{where}: not a parameter the study can vary (accepted: "
                              + ", ".join(RANGED) + ")")
        if not isinstance(entry, dict):
            raise RangesError(f"{where}: expected {{distribution, low, high}} or "
                              "{distribution: normal, mean, std}")
        out[key] = _entry_values(specs[key], entry, key, where)
    return out


def draw_table(ranges: dict, runs: int, seed: int) -> dict:
    """Draw one value per run and ranged parameter, and a ``noise_seed`` per run.

    Normal draws are clipped to the parameter's range; deterministic in ``seed``.
    """
    rng = np.random.default_rng(seed)
    limits = param_limits()
    table = {}
    for key, (dist, v) in ranges.items():
        shape = (runs, 3) if key in VECTOR else (runs,)
        if dist == "uniform":
            x = rng.uniform(v["low"], v["high"], size=shape)
        else:
            x = rng.normal(v["mean"], v["std"], size=shape)
        table[key] = np.clip(x, *limits[key])
    table["noise_seed"] = rng.integers(0, 2**31 - 1, size=runs)
    return table


def param_limits() -> dict:
    """Return ``{name: (low, high)}``: each perturbable parameter's accepted range."""
    specs = spec_map("plant_node")
    return {k: (-math.inf if specs[k].low is None else specs[k].low,
                math.inf if specs[k].high is None else specs[k].high) for k in RANGED}
