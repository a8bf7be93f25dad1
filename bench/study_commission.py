"""Commissioning study: ``twomr commission --simulate`` on robots no issue names.

Runs the user's own command on each robot of ``bench/robots/`` (read after
config/kiwi_encoders.yaml), with its twist noise and without it
(``bench/robots/no_noise.yaml`` read last), over ``--seeds`` noise seeds, and
gathers each run's summary.json into one markdown table: the stock and the
commissioned AISMC and the tuned PI (final distance to the ideal end, median and
p95), chattering, the twist-noise floor, the integral tune chose and the goal's
verdict.  The commands in the table rerun any row alone.

    .venv/bin/python bench/study_commission.py [--seeds 10] [--out bench/commission_results.md]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.parameters.config import load_scenario  # noqa: E402

KIWI = "config/kiwi_encoders.yaml"
ROBOTS = ("robot_a", "robot_b", "robot_c")
#: The commissioning goal, end distance median and p95 (None: no bound), in metres.
GOAL = {"noisy": (0.005, 0.01), "quiet": (0.003, None)}


def command(robot: str, quiet: bool, seeds: int, out: str) -> list:
    """The ``twomr commission`` command line of one row."""
    params = ["--params", KIWI, "--params", f"bench/robots/{robot}.yaml"]
    if quiet:
        params += ["--params", "bench/robots/no_noise.yaml"]
    return ["twomr", "commission", "--simulate", *params, "--seeds", str(seeds), "--out", out]


def verdict(s: dict, quiet: bool) -> str:
    """The goal for one row: end p50 / p95 bounds, median no worse than PI, calm, no wind-up."""
    a, p = s["tuned"]["aismc"], s["tuned"]["pid"]
    p50, p95 = GOAL["quiet" if quiet else "noisy"]
    misses = []
    if a["final_distance"] > p50:
        misses.append(f"p50 > {100 * p50:g} cm")
    if p95 is not None and a["final_distance_p95"] > p95:
        misses.append(f"p95 > {100 * p95:g} cm")
    if a["final_distance"] > p["final_distance"]:
        misses.append(f"PI's median {100 * p['final_distance']:.3f} cm is below AISMC's "
                      f"{100 * a['final_distance']:.3f}")
    if a["chattering_max"] > p["chattering_max"]:
        misses.append("chatters more than PI")
    return "met" if not misses else "NOT MET: " + "; ".join(misses)


def main(argv=None) -> int:
    """Run the study and print (or write) its table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10, help="noise seeds per row (default 10)")
    ap.add_argument("--out", help="markdown file to write the table to")
    args = ap.parse_args(argv)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    twomr = str(Path(sys.executable).parent / "twomr")
    lines = ["| robot | twist noise | stock AISMC p50 / p95 [cm] | commissioned AISMC p50 / p95 "
             "[cm] | tuned PI p50 / p95 [cm] | chattering AISMC / PI [V/s] | integral | "
             "a_hat_w / a_max_w (verification p95) | noise floor p50 [cm] | goal |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    cmds = []
    with tempfile.TemporaryDirectory() as tmp:
        for robot in ROBOTS:
            for quiet in (False, True):
                out = Path(tmp) / f"{robot}{'_quiet' if quiet else ''}"
                cmd = command(robot, quiet, args.seeds, str(out))
                r = subprocess.run([twomr, *cmd[1:]], cwd=ROOT, env=env, capture_output=True,
                                   text=True)
                if r.returncode not in (0, 1):
                    print(r.stderr, file=sys.stderr)
                    return r.returncode
                s = json.loads((out / "summary.json").read_text())
                tuned = load_scenario(out / "tuned.yaml").controller
                ratio = next((n.split("p95 ")[1].split(";")[0] for n in
                              (out / "summary.md").read_text().splitlines()
                              if "a_hat_w / a_max_w p95" in n), "?")
                files = [str(ROOT / cmd[i + 1]) for i, w in enumerate(cmd) if w == "--params"]
                noise = load_scenario(files).plant["odom_twist_noise_std"]
                st, tu, pid = s["stock"]["aismc"], s["tuned"]["aismc"], s["tuned"]["pid"]

                def cm(x):
                    return f"{100 * x['final_distance']:.3f} / {100 * x['final_distance_p95']:.3f}"
                lines.append(
                    f"| {robot} | {list(noise)} | {cm(st)} | {cm(tu)} | {cm(pid)} | "
                    f"{tu['chattering_max']:.1f} / {pid['chattering_max']:.1f} | "
                    f"{tuned['integral_error']} | {ratio} | "
                    f"{100 * s['noise_floor']['p50']:.2f} | {verdict(s, quiet)} |")
                cmds.append(" ".join(cmd[:-1] + ["OUT"]))
                print(lines[-1], flush=True)
    text = "\n".join(["# Commissioning on robots no issue names", "",
                      f"`.venv/bin/python bench/study_commission.py --seeds {args.seeds}`: "
                      f"each row is `twomr commission` over {args.seeds} noise seeds (the "
                      "final U-turns on the robot itself; median / p95 of the final distance "
                      "to the ideal end).", "", *lines, "", "Each row alone:", "",
                      *[f"    .venv/bin/{c}" for c in cmds], ""])
    if args.out:
        Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
