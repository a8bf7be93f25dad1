"""Verifying tuned settings: a Monte-Carlo over the identified intervals and the noise.

Pure module (numpy and the standard library's multiprocessing).  Each run is
the base robot (its sensor, delay, disturbance) with every identified
constant drawn uniformly within its 95 % interval, every constant identify
did not fix over a wide range (:func:`ranges`), and its own noise seed,
simulated offline: in one compiled batch when numba is installed
(:func:`twomr_sim.engine.batch.simulate_batch`, equal to single runs), else
run by run (:func:`twomr_sim.engine.simulator.simulate`, what the nodes do in
lockstep); the figures are the final distance to the ideal end
[m], the largest wheel's chattering [V/s] and, for AISMC, each gain's largest
``a_hat / a_max`` [-] per axis (``a_hat_ratio_vx``, ``_vy``, ``_w``) and over the
three (``a_hat_ratio``): a gain at its clamp has no room left to adapt, on
whichever axis it is (the disturbance bound sizes the yaw's; in translation a
noisy twist can wind the ``abs`` law's gain up as far).
A spec bounds their percentiles (:func:`parse_spec`, the grammar of
:mod:`~twomr_sim.analysis.spec`).
"""

from __future__ import annotations

import math
from multiprocessing import get_context

import numpy as np

from ..analysis import metrics
from ..analysis import spec as spec_grammar
from ..analysis.study_plan import draw_table
from ..engine import batch_jit
from ..engine.batch import PERTURBABLE, run_metrics, simulate_batch
from ..engine.simulator import ideal_path, simulate
from .identified_params import ORDER

#: Figures a spec can bound, with their unit.
FIGURES = {"final_distance": "m", "chattering": "V/s", "a_hat_ratio": "-",
           "a_hat_ratio_vx": "-", "a_hat_ratio_vy": "-", "a_hat_ratio_w": "-"}
#: The axes of the gains, in the order of ``a_max``.
AXES = ("vx", "vy", "w")
#: The default spec: the paper's final-distance goal at the 95th percentile.
DEFAULT_SPEC = "final_distance_p95<=0.02"


def parse_spec(text: str) -> spec_grammar.Spec:
    """``"final_distance_p95<=0.01,chattering_p95<=20"``: bounds on the percentiles.

    The grammar is :mod:`~twomr_sim.analysis.spec`'s, with the figures of
    :data:`FIGURES` and the percentiles 50 and 95; SpecError (a ValueError)
    names a bad item.
    """
    return spec_grammar.parse(text, FIGURES, percentiles=(50, 95))


#: A constant identify did not fix is drawn uniformly in [v / f, f v] around the
#: base file's value v in the verification [-].
UNIDENTIFIED_FACTOR = 2.0


def ranges(ident, base_plant: dict) -> dict:
    """``{plant constant: (low, high)}`` the verification draws from.

    Each identified constant over its 95 % interval; each of identify's
    constants that it did not fix (and the user did not write in) over
    :data:`UNIDENTIFIED_FACTOR` either way of ``base_plant``'s value: the
    robot is not known there, so the settings must hold over a wide range.
    The mass (given) is not drawn.
    """
    out = {k: v for k, v in ident.intervals.items() if k != "mass"}
    f = UNIDENTIFIED_FACTOR
    for name in ORDER:
        if name not in ident.values and name in base_plant:
            v = float(base_plant[name])
            out[name] = (min(v / f, v * f), max(v / f, v * f))
    return out


def draw_plants(intervals: dict, runs: int, seed: int) -> list:
    """Draw plant overrides: each constant uniform in its interval, and a noise seed per run.

    The sampler is the Monte-Carlo study's (:func:`~twomr_sim.analysis.study_plan.draw_table`,
    one column per constant in name order, then the seeds); this returns its
    rows, as ``{constant: value, "noise_seed": seed}`` per run.
    """
    table = draw_table({k: ("uniform", {"low": lo, "high": hi})
                        for k, (lo, hi) in sorted(intervals.items())}, runs, seed)
    return [dict({k: float(table[k][i]) for k in sorted(intervals)},
                 noise_seed=int(table["noise_seed"][i])) for i in range(runs)]


def _one(job) -> dict:
    scenario, law, plant = job
    sc = scenario.with_values(plant=plant)
    _, _, end = ideal_path(sc)
    run = simulate(sc, law)
    m = metrics.compute(run, ideal_end=end)
    return _figures(law, m, lambda: [float(np.nanmax(run["a_hat_" + a])) for a in AXES],
                    sc.controller["a_max"])


def _figures(law, m: dict, a_hat_max, a_max) -> dict:
    """One run's row: final distance, the largest wheel's chattering, a_hat / a_max.

    ``a_hat_max()`` gives the run's largest gain per axis (asked only for AISMC);
    ``a_max``: the clamps, per axis.
    """
    ratios = [math.nan] * 3
    if law == "aismc":
        ratios = [g / c if c > 0.0 else math.nan for g, c in zip(a_hat_max(), a_max)]
    row = {"final_distance": m["final_distance_to_ideal_end"],
           "chattering": max(m["chattering_index"]),
           "a_hat_ratio": max((x for x in ratios if x == x), default=math.nan),
           "metrics": m}
    row.update({f"a_hat_ratio_{a}": r for a, r in zip(AXES, ratios)})
    return row


def _batch(scenario, law, plants: list, workers: int) -> list:
    """Run the plants of one law in one batch (:func:`~twomr_sim.engine.batch.simulate_batch`).

    The batch equals single runs to 1e-9 m (test_montecarlo, test_batch_jit; with
    encoder counts and the pose integral, by a count's micrometres where an ulp flips
    one: test_pose_integral); its metrics are those the paper's claims read
    (:func:`~twomr_sim.engine.batch.run_metrics`).
    """
    _, _, end = ideal_path(scenario)
    table = {k: np.array([p[k] for p in plants]) for k in plants[0]}
    batch_jit.set_threads(workers)
    b = simulate_batch(scenario, law, table, len(plants), ideal_end=end)
    a_max = scenario.controller["a_max"]
    return [_figures(law, run_metrics(b, r), lambda r=r: [float(v) for v in b["a_hat_max"][r]],
                     a_max) for r in range(len(plants))]


def run_laws(scenario, laws, plants: list, workers: int = 1) -> dict:
    """``{law: [figures per run]}`` for the plants of :func:`draw_plants` (checked scenario).

    Many plants of the paper's physics that differ only in constants a batch can
    vary go through the compiled batch (numba installed); otherwise (MuJoCo
    among them) single runs, in ``workers`` processes.
    """
    if (len(plants) > 1 and batch_jit.engine() == "numba" and scenario.plant["physics"] == "paper"
            and all(set(p) == set(plants[0]) <= set(PERTURBABLE) for p in plants)):
        return {law: _batch(scenario, law, plants, workers) for law in laws}
    jobs = [(scenario, law, p) for law in laws for p in plants]
    if workers > 1 and len(jobs) > 1:
        with get_context("spawn").Pool(min(workers, len(jobs))) as pool:
            rows = pool.map(_one, jobs)
    else:
        rows = [_one(j) for j in jobs]
    n = len(plants)
    return {law: rows[i * n:(i + 1) * n] for i, law in enumerate(laws)}


def percentiles(rows: list) -> dict:
    """``{figure: {50: p50, 95: p95}}`` over the runs (NaN-free figures only)."""
    out = {}
    for f in FIGURES:
        x = np.array([r[f] for r in rows], dtype=float)
        x = x[np.isfinite(x)]
        if x.size:
            out[f] = {50: float(np.percentile(x, 50)), 95: float(np.percentile(x, 95))}
    return out


def misses(stats: dict, spec: spec_grammar.Spec) -> list:
    """Return the bounds of ``spec`` that AISMC's percentiles ``stats`` break, as text."""
    return [f"{b.text()} (got {stats[b.figure][b.percentile]:.4g} {FIGURES[b.figure]})"
            for b in spec.bounds
            if b.figure in stats and stats[b.figure][b.percentile] > b.limit]


__all__ = ["AXES", "DEFAULT_SPEC", "FIGURES", "UNIDENTIFIED_FACTOR", "draw_plants", "misses",
           "parse_spec", "percentiles", "ranges", "run_laws"]
