"""Benchmark: one offline paper run at 1 kHz, twomr beside scipy and python-control.

Goals (the project's speed goals): twomr at least 20x faster than the faster peer, and
at least 100x real time (a 50-s run in at most 0.5 s), plant and controller at
1 kHz.  Every closed loop here is the same (twomr's control law and reference,
the model of model.md), and each peer runs at a tolerance that ends within
1e-4 m of a fine-step reference (twomr with 10-us RK4 sub-steps); the errors are
measured and printed, not assumed.  twomr runs pure Python and, when numba is
installed, with the compiled plant stepper (``TWOMR_JIT=1``, the same numbers).
The machine is noisy: every case runs ``--repeat`` times, interleaved, and the
medians and ranges are compared within this run.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from twomr_control.parameters.config import load_scenario  # noqa: E402
from twomr_sim.engine import jit  # noqa: E402
from twomr_sim.engine.simulator import simulate  # noqa: E402

TOLERANCE = 1e-4            # [m] final position of every case against the reference
#: (label, function name in peers, keyword arguments): tolerances found by trying
#: looser ones first; LSODA at rtol 1e-4 ends 2.7e-4 m off, RK45 at 1e-3 1.8e-5 m
PEERS = [("scipy solve_ivp LSODA, rtol 1e-5", "run_scipy", dict(method="LSODA", rtol=1e-5)),
         ("scipy solve_ivp RK45, rtol 1e-3", "run_scipy", dict(method="RK45", rtol=1e-3)),
         ("python-control nlsys LSODA, rtol 1e-5", "run_control",
          dict(method="LSODA", rtol=1e-5))]


def at_rate(scenario, period, step, duration=None):
    """The scenario with plant, controller and reference at ``period`` [s], RK4 ``step``."""
    traj = {"publish_period": period}
    if duration is not None:
        traj["duration"] = duration
    return scenario.with_values(plant={"step_period": period, "integration_step": step},
                                trajectory=traj)


def _twomr(scenario, jit_mode):
    os.environ[jit.ENV] = jit_mode
    try:
        run = simulate(scenario)
    finally:
        os.environ.pop(jit.ENV, None)
    return float(run["x"][-1]), float(run["y"][-1])


def measure(config=None, repeat=3, peer_repeat=2, duration=None):
    """Run every case; return the section dict of bench/run_all.py."""
    import peers
    base = load_scenario(config or ROOT / "config" / "paper_uturn.yaml")
    sc = at_rate(base, 0.001, 0.001, duration)
    T_sim = sc.trajectory["duration"]
    have_numba = importlib.util.find_spec("numba") is not None
    cases = [("twomr, pure Python", lambda: _twomr(sc, "0"), repeat)]
    if have_numba:
        _twomr(at_rate(base, 0.001, 0.001, 0.01), "1")          # compile / load the cache
        cases.append(("twomr, TWOMR_JIT=1 (numba)", lambda: _twomr(sc, "1"), repeat))
    missing = []
    for label, fn, kw in PEERS:
        mod = "scipy" if fn == "run_scipy" else "control"
        if importlib.util.find_spec(mod) is None:
            missing.append(mod)
            continue
        cases.append((label, (lambda fn=fn, kw=kw: getattr(peers, fn)(sc, **kw)), peer_repeat))
    fine = at_rate(base, 0.001, 1e-5, duration)
    ref = _twomr(fine, "1" if have_numba else "0")
    walls = {label: [] for label, _, _ in cases}
    ends = {}
    for i in range(max(r for _, _, r in cases)):                # interleaved rounds
        for label, fn, r in cases:
            if i < r:
                t0 = time.perf_counter()
                ends[label] = fn()
                walls[label].append(time.perf_counter() - t0)
    rows = []
    for label, _, _ in cases:
        w = walls[label]
        err = math.hypot(ends[label][0] - ref[0], ends[label][1] - ref[1])
        rows.append({"case": label, "median_s": statistics.median(w), "min_s": min(w),
                     "max_s": max(w), "runs": len(w), "real_time_x": T_sim / statistics.median(w),
                     "error_m": err})
    by = {r["case"]: r for r in rows}
    twomr_best = min(r["median_s"] for r in rows if r["case"].startswith("twomr"))
    peer_rows = [r for r in rows if not r["case"].startswith("twomr")]
    goals = [{"goal": "twomr >= 100x real time at 1 kHz (50-s run <= 0.5 s)",
              "value": f"{T_sim / twomr_best:.0f}x", "met": T_sim / twomr_best >= 100.0}]
    if peer_rows:
        fastest = min(peer_rows, key=lambda r: r["median_s"])
        ratio = fastest["median_s"] / twomr_best
        goals.append({"goal": "twomr >= 20x faster than the faster peer",
                      "value": f"{ratio:.1f}x ({fastest['case']})", "met": ratio >= 20.0})
        pure = by["twomr, pure Python"]["median_s"]
        goals.append({"goal": "(pure Python alone, for reference) >= 20x the faster peer",
                      "value": f"{fastest['median_s'] / pure:.1f}x",
                      "met": fastest["median_s"] / pure >= 20.0})
    goals.append({"goal": f"every case within {TOLERANCE:g} m of the fine-step reference",
                  "value": f"max {max(r['error_m'] for r in rows):.1e} m",
                  "met": all(r["error_m"] <= TOLERANCE for r in rows)})
    table = [["case", "median [s]", "range [s]", "runs", "x real time", "end error [m]"]]
    for r in rows:
        table.append([r["case"], f"{r['median_s']:.3f}", f"{r['min_s']:.3f}-{r['max_s']:.3f}",
                      str(r["runs"]), f"{r['real_time_x']:.0f}", f"{r['error_m']:.1e}"])
    notes = [f"{T_sim:g}-s paper U-turn (AISMC, disturbance on), plant and controller at 1 kHz; "
             "reference: twomr with 10-us RK4 sub-steps, final position "
             f"({ref[0]:.6f}, {ref[1]:.6f}) m."]
    if not have_numba:
        notes.append("numba is not installed: no compiled case (pip install numba).")
    if missing:
        notes.append("not installed, peer skipped: " + ", ".join(sorted(set(missing)))
                     + " (pip install -r requirements/bench.txt)")
    return {"title": "Offline paper run at 1 kHz against peers", "table": table,
            "goals": goals, "notes": notes, "raw": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "paper_uturn.yaml"))
    ap.add_argument("--repeat", type=int, default=3, help="runs of each twomr case")
    ap.add_argument("--peer-repeat", type=int, default=2, help="runs of each peer")
    ap.add_argument("--duration", type=float, help="shorter run [s] (smoke test)")
    args = ap.parse_args(argv)
    from sections import print_section
    sec = measure(args.config, args.repeat, args.peer_repeat, args.duration)
    print_section(sec)
    return 0 if all(g["met"] for g in sec["goals"]) else 1


if __name__ == "__main__":
    sys.exit(main())
