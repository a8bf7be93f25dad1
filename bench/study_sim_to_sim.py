"""Sim-to-sim study: ``twomr commission --simulate`` on one robot, paper plant and MuJoCo.

The robot is ``config/kiwi_encoders.yaml`` with the twist noise a new user tried
([0.005, 0.005, 0.035]); on MuJoCo (``config/mujoco.yaml`` read last) its pose is
wheel odometry.  Each row is the user's own command (printed in the table, to rerun
it alone); its summary.json gives the stock and the commissioned AISMC and the tuned
PI (end error by ground truth, median and p95 over ``--seeds``), the AISMC's odometry
drift and the chattering.  On MuJoCo the commissioned AISMC also runs with each
integral forced (``--integral measurement``, ``pose``): what the pose integral is
worth when the pose is wheel odometry that slips.  The goal (issue: a plant nobody
here wrote) is judged on MuJoCo's ``auto`` row: AISMC p50 <= 0.5 cm, p95 <= 1 cm,
median no worse than PI's, chattering no more than PI's.

    .venv/bin/python bench/study_sim_to_sim.py [--seeds 10] [--out bench/sim_to_sim_results.md]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

KIWI = "config/kiwi_encoders.yaml"
MUJOCO = "config/mujoco.yaml"
NOISE = [0.005, 0.005, 0.035]
#: (physics, integral) per row; the goal is judged on ("mujoco", "auto")
ROWS = (("paper", "auto"), ("mujoco", "auto"), ("mujoco", "measurement"), ("mujoco", "pose"))
GOAL = (0.005, 0.01)            # [m] AISMC end p50, p95


def command(physics: str, integral: str, noise_file: str, seeds: int, out: str,
            quick: bool) -> list:
    """The ``twomr commission`` command line of one row."""
    params = ["--params", KIWI, "--params", noise_file]
    if physics == "mujoco":
        params += ["--params", MUJOCO]
    extra = ["--duration", "20", "--verify-runs", "4"] if quick else []
    return ["twomr", "commission", "--simulate", *params, "--integral", integral,
            "--seeds", str(seeds), *extra, "--out", out]


def verdict(s: dict) -> tuple:
    """``(met, text)`` of the goal on one row's summary."""
    a, p = s["tuned"]["aismc"], s["tuned"]["pid"]
    misses = []
    if a["final_distance"] > GOAL[0]:
        misses.append(f"p50 > {100 * GOAL[0]:g} cm")
    if a["final_distance_p95"] > GOAL[1]:
        misses.append(f"p95 > {100 * GOAL[1]:g} cm")
    if a["final_distance"] > p["final_distance"]:
        misses.append("median above PI's")
    if a["chattering_max"] > p["chattering_max"]:
        misses.append("chatters more than PI")
    return not misses, "met" if not misses else "NOT MET: " + "; ".join(misses)


def _cm(s: dict) -> str:
    return f"{100 * s['final_distance']:.3f} / {100 * s['final_distance_p95']:.3f}"


def run(seeds: int = 10, quick: bool = False, log=print) -> dict:
    """Run every row; return the section dict of bench/run_all.py (with the rows).

    ``quick``: the first two rows only, a short excitation and few verification runs.
    """
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}")
    table = [["physics", "integral", "stock AISMC p50 / p95 [cm]",
              "commissioned AISMC p50 / p95 [cm]", "tuned PI p50 / p95 [cm]",
              "AISMC odometry drift p50 [cm]", "chattering AISMC / PI [V/s]", "goal",
              "command"]]
    rows, goals = [], []
    with tempfile.TemporaryDirectory(prefix="twomr-s2s-") as tmp:
        noise = Path(tmp) / "noise.yaml"
        noise.write_text("plant_node:\n  ros__parameters:\n"
                         f"    odom_twist_noise_std: {NOISE}\n")
        for physics, integral in (ROWS[:2] if quick else ROWS):
            out = Path(tmp) / f"{physics}_{integral}"
            argv = command(physics, integral, str(noise), seeds, str(out), quick)
            log("running: " + " ".join(argv))
            r = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True)
            if r.returncode not in (0, 1) or not (out / "summary.json").is_file():
                raise RuntimeError(f"{' '.join(argv)} failed ({r.returncode}): "
                                   f"{r.stderr[-2000:]}")
            s = json.loads((out / "summary.json").read_text())
            met, text = verdict(s)
            a, p = s["tuned"]["aismc"], s["tuned"]["pid"]
            shown = " ".join(argv).replace(str(noise), "NOISE.yaml").replace(str(out), "OUT")
            table.append([physics, integral, _cm(s["stock"]["aismc"]), _cm(a), _cm(p),
                          f"{100 * a.get('odometry_drift', float('nan')):.3f}",
                          f"{a['chattering_max']:.1f} / {p['chattering_max']:.1f}",
                          text, f"`{shown}`"])
            rows.append({"physics": physics, "integral": integral, "summary": s,
                         "met": met, "command": shown})
            if (physics, integral) == ("mujoco", "auto"):
                goals.append({"goal": "MuJoCo: commissioned AISMC end p50 <= 0.5 cm, p95 <= "
                                      "1 cm, no worse than tuned PI, chattering <= PI's",
                              "value": f"{_cm(a)} cm (PI {_cm(p)}); chattering "
                                       f"{a['chattering_max']:.1f} / {p['chattering_max']:.1f}"
                                       " V/s", "met": met})
    notes = [f"robot: {KIWI} with twist noise {NOISE} (NOISE.yaml: plant_node."
             f"odom_twist_noise_std), on MuJoCo with {MUJOCO} read last; {seeds} noise seeds "
             "per row; end error by ground truth (the free joint's pose on MuJoCo)."]
    return {"title": "Sim to sim: commissioning on the paper plant and on MuJoCo",
            "table": table, "goals": goals, "notes": notes, "raw": rows}


def to_markdown(sec: dict) -> str:
    """The study's results file."""
    head = ["# Sim to sim: the same commissioning on the paper plant and on MuJoCo", "",
            f"Written by `bench/study_sim_to_sim.py` on {datetime.date.today()} "
            f"({os.cpu_count()} cores, {platform.machine()}); {sec['notes'][0]}", ""]
    rows = ["| " + " | ".join(sec["table"][0]) + " |",
            "|" + "---|" * len(sec["table"][0])]
    rows += ["| " + " | ".join(r) + " |" for r in sec["table"][1:]]
    return "\n".join(head + rows) + "\n"


def section(quick: bool, scratch: Path) -> dict:
    """The ``sim_to_sim`` section of ``make bench``: the study, its file written
    (``bench/sim_to_sim_results.md``; a ``--quick`` run's into ``scratch``)."""
    sec = run(1 if quick else 10, quick)
    out = (scratch if quick else ROOT / "bench") / "sim_to_sim_results.md"
    out.write_text(to_markdown(sec))
    sec["notes"].append(f"the table with each row's command: {out.name}")
    return sec


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="noise seeds per row (1-100)")
    ap.add_argument("--quick", action="store_true", help="short excitation, few verification "
                    "runs (a smoke test; its figures are not the study's)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "sim_to_sim_results.md"))
    args = ap.parse_args(argv)
    if not 1 <= args.seeds <= 100:
        ap.error("--seeds: expected 1 to 100")
    sec = run(args.seeds, args.quick)
    Path(args.out).write_text(to_markdown(sec))
    print(to_markdown(sec))
    return 0 if all(g["met"] for g in sec["goals"]) else 1


if __name__ == "__main__":
    sys.exit(main())
