"""The robustness margin of a Monte-Carlo study: how far the ranges can grow.

The ranges are scaled about the nominal plant by a factor ``f`` (0: every
run is the params file's robot; 1: the ranges as written; 2: twice as wide,
clipped to each parameter's accepted range), always from the same draw, so
the runs at two factors are the same robots moved further out.  A run
passes the requirement (``--spec``) when every item holds for it; a factor
passes when at most :data:`MAX_FAIL_RATE` of its runs fail.  The margin is
where the factor first fails, found by bisection between the last passing
and the first failing factor, and given as that bracket together with the
failure rates measured at both ends and their 95 % Wilson intervals (the
Monte-Carlo error of a rate near 5 %).  :func:`margin_study` runs the whole
search for ``twomr montecarlo --margin``; the parsing, the pass rule, the
scaling and the bisection are the pure functions it calls.
"""

from __future__ import annotations

import math

import numpy as np

from ..engine.batch_plants import BatchPlants
from ..engine.simulator import ideal_path
from . import spec as spec_grammar
from .montecarlo import FIGURE_UNITS, all_judged_hold, evaluate_claims, figures_of
from .study_plan import param_limits
from .study_run import run_study

__all__ = ["MAX_FAIL_RATE", "MAX_SUBSTEPS", "DEFAULT_SPEC", "SpecError", "parse_spec",
           "run_passes", "scaled_table", "wilson_interval", "find_margin", "margin_study"]

#: A factor fails when more than this share of its runs fails the spec.
MAX_FAIL_RATE = 0.05
#: The paper's claims and a final distance of at most 2 cm.
DEFAULT_SPEC = "claims,final_distance<=0.02"
#: The per-run figures a spec may bound, with their units (the study's own table).
SPEC_FIGURES = FIGURE_UNITS
#: Largest factor tried when the ranges as written still pass.
MAX_FACTOR = 16.0
#: Most RK4 sub-steps per control period [1] a run is simulated with.  Far out,
#: the clipped ranges reach plants no robot is (a mass or inertia near its
#: lower limit); their friction is so stiff that the stable step needs
#: millions of sub-steps a period (the default ranges at factor 8: 1.2e6 on
#: average), hours per run.  Such a run is not simulated and counts as failing.
MAX_SUBSTEPS = 1000

SpecError = spec_grammar.SpecError


def parse_spec(text: str) -> spec_grammar.Spec:
    """``--margin``'s ``--spec``: ``claims`` and per-run ``FIGURE<=NUMBER`` bounds.

    The grammar is :mod:`~twomr_sim.analysis.spec`'s, with the figures of
    :data:`SPEC_FIGURES`; SpecError names a bad item.
    """
    return spec_grammar.parse(text, SPEC_FIGURES, claims=True)


def run_passes(figures: dict, spec: spec_grammar.Spec, claims_hold=None) -> np.ndarray:
    """Return one bool per run: every bound of ``spec`` holds (a NaN figure fails it).

    ``figures``: ``{figure: array per run}``; ``claims_hold``: per run, whether
    every judged claim holds (None: the spec's ``claims`` does not apply, as
    for ISMC and PI, or without ISMC to compare with).
    """
    n = len(next(iter(figures.values())))
    ok = np.ones(n, dtype=bool)
    for bound in spec.bounds:
        v = np.asarray(figures[bound.figure], dtype=float)
        ok &= np.isfinite(v) & (v <= bound.limit)
    if spec.claims and claims_hold is not None:
        ok &= np.asarray(claims_hold, dtype=bool)
    return ok


def scaled_table(table: dict, nominal: dict, factor: float, limits: dict) -> dict:
    """Return the draw ``table`` moved to ``nominal + factor (table - nominal)``.

    ``nominal``: the params file's value of each parameter; ``limits``:
    ``{name: (low, high)}`` the parameter's accepted range, to which the
    scaled values are clipped.  ``noise_seed`` is kept.
    """
    out = {}
    for k, v in table.items():
        if k == "noise_seed":
            out[k] = v
            continue
        nom = np.asarray(nominal[k], dtype=float)
        lo, hi = limits[k]
        out[k] = np.clip(nom + factor * (np.asarray(v, dtype=float) - nom), lo, hi)
    return out


def wilson_interval(failures: int, runs: int, z: float = 1.96) -> tuple:
    """Return the 95 % Wilson score interval of a failure rate ``failures / runs``."""
    if runs <= 0:
        return (0.0, 1.0)
    p = failures / runs
    d = 1.0 + z * z / runs
    c = (p + z * z / (2 * runs)) / d
    h = z * math.sqrt(p * (1.0 - p) / runs + z * z / (4 * runs * runs)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def find_margin(fail_rate_at, steps: int = 6, max_factor: float = MAX_FACTOR) -> dict:
    """Bisect the factor at which the failure rate first exceeds :data:`MAX_FAIL_RATE`.

    ``fail_rate_at(factor) -> (failures, runs)`` runs the study at one
    factor (a third item, a dict, is kept in that factor's level).  Returns
    ``{"margin": (low, high) | None, "levels": [...], "nominal_fails": bool,
    "beyond": bool}``: the bracket of passing / failing
    factors after ``steps`` bisections, every level tried, whether the nominal
    plant already fails (margin 0), and whether even ``max_factor`` passes.
    """
    levels = []

    def rate(f):
        got = fail_rate_at(f)
        failures, runs = got[:2]
        levels.append({"factor": f, "failures": failures, "runs": runs,
                       "fail_rate": failures / runs,
                       "interval": wilson_interval(failures, runs),
                       **(got[2] if len(got) > 2 else {})})
        return failures / runs > MAX_FAIL_RATE

    if rate(0.0):
        return {"margin": (0.0, 0.0), "levels": levels, "nominal_fails": True, "beyond": False}
    lo, hi = 0.0, 1.0
    while not rate(hi):
        lo = hi
        if hi >= max_factor:
            return {"margin": None, "levels": levels, "nominal_fails": False, "beyond": True}
        hi = min(2.0 * hi, max_factor)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if rate(mid):
            hi = mid
        else:
            lo = mid
    return {"margin": (lo, hi), "levels": levels, "nominal_fails": False, "beyond": False}


def margin_study(scenario, controllers, table: dict, spec: spec_grammar.Spec, spec_text: str,
                 runs: int, steps: int, workers: int = 1, dask_address: str | None = None,
                 engine: str | None = None, log=print) -> dict:
    """Return ``{controller: find_margin's result}``: each law's robustness margin.

    The draw ``table`` (``runs`` plants, as :func:`.study_plan.draw_table`
    makes it) is scaled about ``scenario``'s plant (:func:`scaled_table`,
    clipped to each parameter's accepted range) and bisected by
    :func:`find_margin` over ``steps`` levels.  A run fails when it misses a
    bound of ``spec`` (:func:`parse_spec` of ``spec_text``), or, with
    ``claims`` and AISMC, when a judged claim of the paper does not hold
    against ISMC on the same plant; a run too stiff to simulate
    (:data:`MAX_SUBSTEPS`) fails without being run.  ``log`` gets one line per
    level tried.
    """
    limits = param_limits()
    nominal = {k: scenario.plant[k] for k in table if k != "noise_seed"}
    limits = {k: limits[k] for k in nominal}
    end = ideal_path(scenario)[2]          # the same at every level
    found = {}
    for c in controllers:
        laws = [c] + (["ismc"] if spec.claims and c == "aismc" else [])

        def fail_rate_at(factor, c=c, laws=laws):
            t = scaled_table(table, nominal, factor, limits)
            stiff = BatchPlants(scenario.plant, t, runs).n_sub > MAX_SUBSTEPS
            keep = np.flatnonzero(~stiff)
            failures = int(stiff.sum())
            if len(keep):
                sub = {k: np.asarray(v)[keep] for k, v in t.items()}
                results = run_study(scenario, laws, sub, len(keep), workers, dask_address,
                                    engine=engine, ideal_end=end)
                claims = evaluate_claims(results) if c == "aismc" else None
                held = None if claims is None else [all_judged_hold(rc) for rc in claims]
                failures += int((~run_passes(figures_of(results[c]), spec, held)).sum())
            log(f"{c}: factor {factor:.4g}: {failures} of {runs} runs fail {spec_text}"
                + (f" ({int(stiff.sum())} of them not simulated: more than "
                   f"{MAX_SUBSTEPS} RK4 sub-steps a period)" if stiff.any() else ""))
            return failures, runs, {"not_simulated": int(stiff.sum())}
        found[c] = find_margin(fail_rate_at, steps)
    return found
