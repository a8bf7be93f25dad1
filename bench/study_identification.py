"""Identification study: how close ``twomr identify`` gets, per sensor, over noise seeds.

Runs ``twomr excite``'s default excitation (the fastest wheel at 0.7 m/s, 120 s) offline
(twomr_sim.engine.simulator, the code the nodes run; lockstep equals it) through
config/kiwi_encoders.yaml's controller on the commissioning study's robot (mass +30 %,
inertia -30 %, alpha +30 %, friction x2 against that file's model), fits the first
75 % and validates on the rest, for several sensors and seeds.  Prints a markdown
table (and with --out writes it) for twomr_msgs_docs/identification.md.

    .venv/bin/python bench/study_identification.py [--seeds 3] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.parameters.config import load_scenario  # noqa: E402
from twomr_sim.commissioning.excitation import size_for  # noqa: E402
from twomr_sim.commissioning.identify import NotIdentifiable, identify  # noqa: E402
from twomr_sim.commissioning.validation import identified_model, validate  # noqa: E402
from twomr_sim.engine.plant import robot_params  # noqa: E402
from twomr_sim.engine.simulator import simulate  # noqa: E402

KIWI = ROOT / "config" / "kiwi_encoders.yaml"
ROBOT = {"mass": 12.35, "inertia": 0.119, "alpha": 1.3, "mu_max": 0.52,
         "disturbance_amplitude": 0.0}
TRUE = {"alpha": 1.3, "beta": 1.0, "mu_max": 0.52, "inertia": 0.119, "k_friction": 1000.0}
NO_ENC = {"encoder_counts_per_rev": 0}
CASES = [
    ("perfect twist", dict(NO_ENC)),
    ("encoders (3200 counts/rev)", {}),
    ("encoders + noise [0.003, 0.003, 0.03]", {"odom_twist_noise_std": [0.003, 0.003, 0.03]}),
    ("encoders + noise [0.008, 0.008, 0.07]", {"odom_twist_noise_std": [0.008, 0.008, 0.07]}),
    ("encoders + noise [0.003, 0.003, 0.03], delay 2 periods",
     {"odom_twist_noise_std": [0.003, 0.003, 0.03], "odom_delay_steps": 2}),
]
HOLDOUT = 0.25


def one(plant: dict, seed: int) -> dict:
    """Excite, identify on the first 75 %, validate on the rest; errors in per cent."""
    sc = load_scenario(KIWI, overrides={"plant_node": dict(ROBOT, noise_seed=seed, **plant)})
    amp = size_for(sc, 0.7, 120.0)
    sc = load_scenario(KIWI, overrides={
        "plant_node": dict(ROBOT, noise_seed=seed, **plant),
        "trajectory_node": {"profile": "excitation", "duration": 120.0,
                            "excitation_amplitude": list(amp)}})
    r = simulate(sc, "aismc")
    t = r["t"][:-1]
    z = np.column_stack([r["vx"], r["vy"], r["w"]])[:-1]
    u = np.column_stack([r["u1"], r["u2"], r["u3"]])[:-1]
    n = int((1.0 - HOLDOUT) * len(t))
    base = robot_params(sc.plant)
    try:
        res = identify(t[:n], z[:n], u[:n], base.body_jacobian(), ROBOT["mass"], 9.8)
    except NotIdentifiable as exc:
        return {"error": str(exc)}
    out = {k: (100.0 * (res.estimates[k].value / v - 1.0), res.estimates[k].identifiable)
           for k, v in TRUE.items()}
    out["lag"] = res.estimates["twist_lag"].value / res.period
    v = validate(identified_model(res, base), t[n:], z[n:], u[n:],
                 res.estimates["twist_lag"].value)
    out["fit"] = min(v.fit_percent)
    return out


def table(rows) -> str:
    lines = ["| sensor | alpha | beta | mu_max | inertia | k_friction | lag [periods] | "
             "held-out fit (worst channel) |", "|---" * 8 + "|"]
    for label, runs in rows:
        cells = []
        for k in TRUE:
            vals = [r[k][0] for r in runs]
            flagged = sum(not r[k][1] for r in runs)
            cells.append(f"{min(vals):+.1f} .. {max(vals):+.1f} %"
                         + (f" ({flagged} not identified)" if flagged else ""))
        lags = sorted({round(r["lag"], 2) for r in runs})
        fit = min(r["fit"] for r in runs)
        lines.append(f"| {label} | " + " | ".join(cells)
                     + f" | {', '.join(f'{x:g}' for x in lags)} | {fit:.1f} % |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=3, help="noise seeds per case (default 3)")
    ap.add_argument("--out", help="write the table to this markdown file")
    args = ap.parse_args(argv)
    rows = []
    for label, plant in CASES:
        runs = [one(plant, seed) for seed in range(1, args.seeds + 1)]
        bad = [r["error"] for r in runs if "error" in r]
        if bad:
            print(f"{label}: {bad[0]}", file=sys.stderr)
            return 1
        rows.append((label, runs))
        print(f"[study] {label}: done", file=sys.stderr)
    text = table(rows)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
