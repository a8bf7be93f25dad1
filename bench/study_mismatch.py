"""Model-mismatch and sensor study: AISMC, ISMC and PI when the nominal model is wrong.

Runs the paper's U-turn offline (twomr_sim.engine.simulator, the code the nodes run) with
the plant's constants changed while the controller keeps its nominal model, with
sensor noise, encoders and delay, and with the nominal model replaced by what
``twomr identify`` finds for the changed plant; for the paper's settings and the
noise-robust ones (config/kiwi_encoders.yaml's controller); and the commissioning goal's
robot (the combined case on the encoders with twist noise) with the stock, the
identified and the tuned controller of ``twomr commission``'s loop.  Prints a markdown table
(and with --out writes it) for twomr_msgs_docs/mismatch_study.md.

    .venv/bin/python bench/study_mismatch.py [--out FILE] [--workers 2]
"""

from __future__ import annotations

import argparse
import sys
from multiprocessing import Pool
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.parameters.config import load_scenario  # noqa: E402
from twomr_sim.analysis import claims, metrics  # noqa: E402
from twomr_sim.engine.simulator import ideal_path, simulate  # noqa: E402

PAPER, KIWI = ROOT / "config" / "paper_uturn.yaml", ROOT / "config" / "kiwi_encoders.yaml"
HEAVY = ROOT / "config" / "kiwi_heavy.yaml"
NO_ENC = {"encoder_counts_per_rev": 0}
#: (label, plant overrides) on top of a config's plant (kiwi: encoders off unless said)
CASES = [
    ("nominal = plant", {}),
    ("mass +30 %", {"mass": 12.35}), ("mass -30 %", {"mass": 6.65}),
    ("inertia +30 %", {"inertia": 0.221}), ("inertia -30 %", {"inertia": 0.119}),
    ("alpha +30 %", {"alpha": 1.3}), ("alpha -30 %", {"alpha": 0.7}),
    ("friction x2 (mu_max 0.52)", {"mu_max": 0.52}),
    ("twist noise [0.003, 0.003, 0.03]", {"odom_twist_noise_std": [0.003, 0.003, 0.03]}),
    ("encoders (3200 counts/rev)", {"encoder_counts_per_rev": 64, "gear_ratio": 50.0,
                                    "wheel_radius": 0.05}),
    ("delay 2 periods", {"odom_delay_steps": 2}),
    ("mass +30 %, inertia -30 %, alpha +30 %, friction x2",
     {"mass": 12.35, "inertia": 0.119, "alpha": 1.3, "mu_max": 0.52}),
]
COMBINED = CASES[-1][1]


def identified_nominal() -> dict:
    """``nominal_*`` from twomr identify on the combined-mismatch plant's excitation.

    What a user does: ``twomr excite``'s default excitation (sized for 0.7 m/s on the
    fastest wheel, 120 s) with the kiwi encoders and noise [0.003, 0.003, 0.03], fitted
    on the first 75 % (identify's default holdout); every constant it identifies.
    """
    from twomr_control.robot.kinematics import layout_jacobian
    from twomr_sim.commissioning.excitation import size_for
    from twomr_sim.commissioning.identify import identify
    plant = dict(COMBINED, disturbance_amplitude=0.0,
                 odom_twist_noise_std=[0.003, 0.003, 0.03])
    amp = size_for(load_scenario(KIWI, overrides={"plant_node": plant}), 0.7, 120.0)
    sc = load_scenario(KIWI, overrides={
        "plant_node": plant,
        "trajectory_node": {"profile": "excitation", "duration": 120.0,
                            "excitation_amplitude": list(amp)}})
    r = simulate(sc, "aismc")
    n = int(0.75 * (len(r["t"]) - 1))
    z = np.column_stack([r["vx"], r["vy"], r["w"]])[:n]
    u = np.column_stack([r["u1"], r["u2"], r["u3"]])[:n]
    res = identify(r["t"][:n], z, u, layout_jacobian(sc.plant), COMBINED["mass"], 9.8)
    out = {"nominal_mass": COMBINED["mass"]}
    for k in ("alpha", "inertia", "beta", "mu_max", "k_friction"):
        if res.estimates[k].identifiable:
            out["nominal_" + k] = float(res.estimates[k].value)
    return out


#: The commissioning goal's robot: the combined mismatch on the kiwi encoders with twist
#: noise (config/kiwi_heavy.yaml over kiwi_encoders.yaml), and the same at higher noise.
GOAL_NOISE = {"low": [0.003, 0.003, 0.03], "high": [0.008, 0.008, 0.07]}


def tuned_controller(noise) -> dict:
    """The controller block ``twomr commission --simulate`` tunes for the goal robot."""
    import tempfile
    from twomr_sim.commissioning import loop, tuner, verification
    with tempfile.TemporaryDirectory() as d:
        extra = Path(d) / "noise.yaml"
        extra.write_text("plant_node:\n  ros__parameters:\n    odom_twist_noise_std: "
                         f"{list(noise)}\n")
        files = [str(KIWI), str(HEAVY), str(extra)]
        sc, run = loop.excite(files)
        res, val = loop.identify_run(sc, run, sc.plant["mass"])
        ident = loop.as_identified(res, val, "study")
        result = tuner.tune(ident, files, 5.0, 8, 1,
                            verification.parse_spec(verification.DEFAULT_SPEC), 2,
                            log=lambda *a: None)
        return dict(tuner.checked(files, result.choices).controller)


def one(job):
    cfg, label, plant, ctrl = job
    base = {} if cfg == PAPER or label.startswith("goal") else NO_ENC
    sc = load_scenario(cfg, overrides={"plant_node": {**base, **plant},
                                       "controller_node": ctrl})
    _, _, end = ideal_path(sc)
    runs, ms = {}, {}
    for law in ("aismc", "ismc", "pid"):
        runs[law] = simulate(sc, controller=law)
        ms[law] = metrics.compute(runs[law], ideal_end=end, t_end=50.0)
    cl = claims.evaluate(ms["aismc"], ms["ismc"])
    row = {"config": cfg.stem, "case": label,
           "claims": sum(c.holds for c in cl), "failed": [c.name for c in cl if not c.holds]}
    for law in ("aismc", "ismc", "pid"):
        m = ms[law]
        row[law] = (100 * m["final_distance_to_ideal_end"],
                    m["windows"]["disturbance"]["rms_e_w"], max(m["chattering_index"]))
    return row


def table(rows) -> str:
    out = ["| settings | case | AISMC end [cm] | ISMC end [cm] | PI end [cm] | "
           "RMS e_w in disturbance A / I / P [rad/s] | chattering A / P [V/s] | claims |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        a, i, p = r["aismc"], r["ismc"], r["pid"]
        best = min(a[0], p[0])
        mark = (lambda v: f"**{v:.2f}**" if v == best else f"{v:.2f}")
        out.append(f"| {r['config']} | {r['case']} | {mark(a[0])} | {i[0]:.2f} | {mark(p[0])} "
                   f"| {a[1]:.3f} / {i[1]:.3f} / {p[1]:.3f} | {a[2]:.1f} / {p[2]:.1f} | "
                   f"{r['claims']}/9" + (f" (fail {', '.join(r['failed'])})" if r["failed"]
                                         else "") + " |")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", help="also write the table to this markdown file")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    ident = identified_nominal()
    jobs = [(cfg, label, plant, {}) for cfg in (PAPER, KIWI) for label, plant in CASES]
    jobs += [(cfg, "same, nominal from twomr identify", COMBINED, ident)
             for cfg in (PAPER, KIWI)]
    jobs += [(cfg, "same, identified + friction compensation (reference)", COMBINED,
              dict(ident, friction_compensation="reference")) for cfg in (PAPER, KIWI)]
    for level, noise in GOAL_NOISE.items():
        goal = dict(COMBINED, odom_twist_noise_std=noise)
        tag = f"goal: combined, kiwi encoders, noise {noise}"
        jobs += [(KIWI, f"{tag}, stock", goal, {}),
                 (KIWI, f"{tag}, identified + friction compensation", goal,
                  dict(ident, friction_compensation="reference")),
                 (KIWI, f"{tag}, tuned (twomr commission loop)", goal,
                  tuned_controller(noise))]
    with Pool(args.workers) as pool:
        rows = pool.map(one, jobs)
    rows.sort(key=lambda r: (r["config"] != "paper_uturn",))
    text = table(rows)
    text += ("\n\nIdentified nominal values used in the last two rows of each half: "
             + ", ".join(f"{k} {v:.4g}" for k, v in ident.items()) + "\n")
    print(text)
    if args.out:
        Path(args.out).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
