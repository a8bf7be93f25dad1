"""Benchmark: wall time of the offline paper run (``make bench``).

Goal (core issue): one 50-s paper run with plant and controller at 1 kHz
in at most 0.5 s of wall time here, i.e. at least 100x real time.  The
machine is noisy, so each case is run several times and the best and the
median are printed; compare cases measured in the same run.
"""

import argparse
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.config import load_scenario  # noqa: E402
from twomr_sim.simulator import simulate  # noqa: E402


def case(scenario, period, step):
    plant = dict(scenario.plant, step_period=period, integration_step=step)
    traj = dict(scenario.trajectory, publish_period=period)
    return replace(scenario, plant=plant, trajectory=traj)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "config" / "paper_uturn.yaml"))
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    base = load_scenario(args.config)
    duration = base.trajectory["duration"]
    cases = [("1 kHz control, 1 kHz plant (goal: >= 100x)", case(base, 0.001, 0.001), "aismc"),
             ("1 kHz control, 1 kHz plant, ISMC", case(base, 0.001, 0.001), "ismc"),
             ("paper config: 200 Hz control, 1 kHz plant", base, "aismc")]
    worst_ok = True
    for label, sc, ctrl in cases:
        walls = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            simulate(sc, ctrl)
            walls.append(time.perf_counter() - t0)
        best, med = min(walls), statistics.median(walls)
        print(f"{label:48s} best {best:.3f} s ({duration / best:5.0f}x real time), "
              f"median {med:.3f} s ({duration / med:5.0f}x)")
        if label.startswith("1 kHz control, 1 kHz plant (goal"):
            worst_ok = best <= 0.5
    print("goal (best of runs <= 0.5 s at 1 kHz):", "met" if worst_ok else "NOT met")
    return 0 if worst_ok else 1


if __name__ == "__main__":
    sys.exit(main())
