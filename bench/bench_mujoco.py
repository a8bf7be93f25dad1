"""Benchmark: the 50-s paper U-turn offline on the MuJoCo plant beside the paper plant.

Goal (issue: a plant nobody here wrote): ``twomr sim`` on ``physics: mujoco`` takes at
most 3x the paper plant's time, the same scenario (control at 5 ms, plant steps of
1 ms), the same process, the cases interleaved ``--repeat`` times and compared by
their medians in this run.  Also printed: each case's end error by ground truth and
the MuJoCo run's wheel-odometry drift, so the speed is never read without what it
bought.

    .venv/bin/python bench/bench_mujoco.py [--repeat 5] [--duration 50]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from twomr_control.parameters.config import load_scenario  # noqa: E402
from twomr_sim.analysis import metrics  # noqa: E402
from twomr_sim.engine.simulator import ideal_path, simulate  # noqa: E402

#: The goal: MuJoCo's median wall time over the paper plant's, at most this.
GOAL_RATIO = 3.0


def measure(config=None, repeat: int = 5, duration: float | None = None) -> dict:
    """Run both cases interleaved; return the section dict of bench/run_all.py."""
    import mujoco
    path = config or ROOT / "config" / "paper_uturn.yaml"
    cases = {"paper": load_scenario(path),
             "mujoco": load_scenario(path, overrides={"plant_node": {"physics": "mujoco"}})}
    T = duration or cases["paper"].trajectory["duration"]
    walls = {k: [] for k in cases}
    runs = {}
    simulate(cases["mujoco"], duration=0.05)        # MuJoCo's import and first compile
    for _ in range(repeat):
        for name, sc in cases.items():
            t0 = time.perf_counter()
            runs[name] = simulate(sc, duration=T)
            walls[name].append(time.perf_counter() - t0)
    _, _, end = ideal_path(cases["paper"], T)
    table = [["plant", "median [s]", "range [s]", "runs", "x real time",
              "end error by ground truth [cm]", "odometry's end from the true end [cm]"]]
    raw = []
    for name in cases:
        m = metrics.compute(runs[name], ideal_end=end)
        w = walls[name]
        raw.append({"plant": name, "median_s": statistics.median(w), "min_s": min(w),
                    "max_s": max(w), "runs": len(w),
                    "final_distance_m": m["final_distance_to_ideal_end"],
                    "odometry_drift_m": m["final_odometry_drift"]})
        table.append([name, f"{statistics.median(w):.3f}", f"{min(w):.3f}-{max(w):.3f}",
                      str(len(w)), f"{T / statistics.median(w):.0f}",
                      f"{100 * m['final_distance_to_ideal_end']:.3f}",
                      f"{100 * m['final_odometry_drift']:.3f}"])
    ratio = raw[1]["median_s"] / raw[0]["median_s"]
    goals = [{"goal": f"MuJoCo plant <= {GOAL_RATIO:g}x the paper plant's time ({T:g}-s "
                      "U-turn, twomr sim)",
              "value": f"{ratio:.2f}x", "met": ratio <= GOAL_RATIO}]
    sc = cases["mujoco"].plant
    notes = [f"{T:g}-s paper U-turn with AISMC (config/paper_uturn.yaml), control at "
             f"{1000 * sc['step_period']:g} ms, plant steps of {1000 * sc['integration_step']:g}"
             f" ms; MuJoCo {mujoco.__version__}, {sc['mujoco_rollers']} rollers per wheel."]
    return {"title": "The MuJoCo plant beside the paper plant, offline", "table": table,
            "goals": goals, "notes": notes, "raw": raw}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "paper_uturn.yaml"))
    ap.add_argument("--repeat", type=int, default=5, help="runs of each case")
    ap.add_argument("--duration", type=float, help="shorter run [s] (smoke test)")
    args = ap.parse_args(argv)
    from sections import print_section
    sec = measure(args.config, args.repeat, args.duration)
    print_section(sec)
    return 0 if all(g["met"] for g in sec["goals"]) else 1


if __name__ == "__main__":
    sys.exit(main())
