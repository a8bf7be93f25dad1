"""The batch engine of ``twomr montecarlo``: many closed-loop runs of one scenario at once.

Pure module (numpy).  The front of the two engines: :func:`simulate_batch`
runs a batch on the compiled kernel (:mod:`twomr_sim.engine.batch_jit`) or on
numpy arrays (:mod:`twomr_sim.engine.batch_numpy`), which give the same numbers;
:func:`run_metrics` gives one run's metrics in the form
:func:`twomr_sim.analysis.claims.evaluate` reads.  The plants a batch may vary
are :data:`PERTURBABLE` (:mod:`twomr_sim.engine.batch_plants`).
"""

from __future__ import annotations

import numpy as np

from . import batch_jit
from .batch_numpy import simulate_batch_numpy
from .batch_plants import PERTURBABLE, VECTOR
from .windows import covers

__all__ = ["PERTURBABLE", "VECTOR", "run_metrics", "simulate_batch"]


def simulate_batch(scenario, controller: str, table: dict, n: int,
                   duration: float | None = None, ideal_end=None, t_end: float | None = None,
                   progress=None, engine: str | None = None) -> dict:
    """Run ``n`` closed loops of ``scenario`` with the plant constants of ``table``.

    ``table``: ``{plant parameter: (n,) or (n, 3) values}`` for names in
    :data:`PERTURBABLE` (others as in the scenario).  Returns per-run arrays:
    ``final_x``, ``final_y``, ``final_theta``, and the accumulated metrics
    (:func:`run_metrics` turns one run's into a metrics dict).
    ``progress(steps_done)`` is called every 500 steps (numpy) or every
    :data:`~twomr_sim.engine.batch_jit.SPAN` steps (numba).  ``engine``:
    ``numba`` (the compiled twin), ``numpy`` or None for
    :func:`twomr_sim.engine.batch_jit.engine`'s choice; both give the same numbers.
    A base of N != 3 wheels runs on numpy (the compiled kernel is written for three).
    """
    if scenario.wheel_mismatch():
        raise ValueError(scenario.wheel_mismatch())
    wheels = len(scenario.plant.wheel_angles)
    chosen = engine or batch_jit.engine()
    if wheels != 3:
        if engine == "numba":
            raise ValueError(f"the compiled batch runs three-wheel bases; this one has {wheels} "
                             "wheels: use the numpy engine")
        chosen = "numpy"            # N wheels: the numpy engine (the same numbers)
    run = batch_jit.simulate_batch_jit if chosen == "numba" else simulate_batch_numpy
    return run(scenario, controller, table, n, duration, ideal_end, t_end, progress)


def run_metrics(batch: dict, r: int) -> dict:
    """Run ``r``'s metrics in the form :func:`twomr_sim.analysis.claims.evaluate` reads."""
    chs = ("vx", "vy", "w")
    windows = {}
    t_first, t_last, period = batch["t_rows"]
    for name, w in batch["windows"].items():
        m = {"samples": w["count"], "covered": covers(t_first, t_last, period, *w["ab"])}
        for i, ch in enumerate(chs):
            m["rms_e_" + ch] = float(np.sqrt(w["sum2"][i][r] / w["count"])) if w["count"] \
                else None
            m["max_sigma_" + ch] = float(w["smax"][i][r]) if batch["controller"] != "pid" \
                else None
        m["a_hat_w_first"] = float(w["a_first"][r]) if w["a_first"] is not None else None
        m["a_hat_w_max"] = float(w["a_max"][r]) if w["a_max"] is not None else None
        windows[name] = m
    out = {"windows": windows, "chattering_index": [float(c[r]) for c in batch["chattering"]]}
    if "final_distance" in batch:
        out["final_distance_to_ideal_end"] = float(batch["final_distance"][r])
    if "true_final_x" in batch:          # the odometry's end from the true end, as metrics
        out["final_odometry_drift"] = float(np.hypot(
            batch["final_x"][r] - batch["true_final_x"][r],
            batch["final_y"][r] - batch["true_final_y"][r]))
    return out
