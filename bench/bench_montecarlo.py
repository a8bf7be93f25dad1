"""Benchmark: ``twomr montecarlo``'s batch engine (``make bench-montecarlo``).

Goal (the project's speed goal): 1,000 paper runs for one controller in at most 30 s
of wall time here, the 3-controller study in at most 90 s, and at least 16x
faster than 1,000 single runs one after another.  Measures, in one run:
single-run time (best of 3), the 1,000-run study per controller and for all
three, and the scaling of wall time with N and with the worker count; writes
``bench/montecarlo_results.md`` (and a plot) with the command that made them.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.config import load_scenario  # noqa: E402
from twomr_sim.analysis.montecarlo import draw_table, load_ranges, run_study  # noqa: E402
from twomr_sim.engine.simulator import simulate  # noqa: E402


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scaling", default="1,10,100,1000,10000",
                    help="N values of the scaling curve (comma-separated)")
    ap.add_argument("--duration", type=float, default=50.0,
                    help="profile length [s] (a smoke test uses a short one)")
    ap.add_argument("--out", default=str(ROOT / "bench" / "montecarlo_results.md"))
    args = ap.parse_args(argv)
    sc = load_scenario(ROOT / "config" / "paper_uturn.yaml",
                       overrides={"trajectory_node": {"duration": args.duration}})
    ranges = load_ranges(ROOT / "config" / "montecarlo.yaml")
    quiet = io.StringIO()
    single = min(timed(lambda: simulate(sc, "aismc")) for _ in range(3))
    res = {"machine": f"{platform.node()} {os.cpu_count()} cores, Python "
                      f"{platform.python_version()}",
           "command": " ".join([".venv/bin/python bench/bench_montecarlo.py",
                                *(argv if argv is not None else sys.argv[1:])]),
           "date": time.strftime("%Y-%m-%d %H:%M"), "single_run_s": single}
    table = draw_table(ranges, args.runs, 0)
    per = {}
    for c in ("aismc", "ismc", "pid"):
        per[c] = timed(lambda: run_study(sc, [c], table, args.runs, args.workers,
                                         progress_stream=quiet))
        print(f"{args.runs} runs, {c}, {args.workers} workers: {per[c]:.1f} s "
              f"({args.runs * single / per[c]:.0f}x faster than single runs)", flush=True)
    res["per_controller_s"] = per
    res["study_3_s"] = timed(lambda: run_study(sc, ["aismc", "ismc", "pid"], table, args.runs,
                                               args.workers, progress_stream=quiet))
    print(f"{args.runs} runs x 3 controllers: {res['study_3_s']:.1f} s", flush=True)
    scaling = []
    for n in (int(x) for x in args.scaling.split(",")):
        t = draw_table(ranges, n, 0)
        for w in sorted({1, args.workers}):
            s = timed(lambda: run_study(sc, ["aismc"], t, n, w, progress_stream=quiet))
            scaling.append((n, w, s))
            print(f"N = {n:5d}, {w} worker(s): {s:.1f} s", flush=True)
    res["scaling"] = scaling
    res["runs"] = args.runs
    _write(res, args, Path(args.out))
    return res


def section(argv=None) -> dict:
    """Run :func:`main` and return its figures as a section of bench/run_all.py."""
    res = main(argv)
    n, single = res["runs"], res["single_run_s"]
    table = [["case", "wall [s]", "x faster than single runs"],
             ["one offline paper run (AISMC, 200 Hz, best of 3)", f"{single:.3f}", ""]]
    table += [[f"{n} runs, {c}", f"{s:.1f}", f"{n * single / s:.0f}"]
              for c, s in res["per_controller_s"].items()]
    table.append([f"{n} runs x 3 controllers (one study)", f"{res['study_3_s']:.1f}", ""])
    table += [[f"scaling: N = {k}, {w} worker(s)", f"{s:.1f}", ""] for k, w, s in res["scaling"]]
    worst = max(res["per_controller_s"].values())
    speed = n * single / res["per_controller_s"]["aismc"]
    goals = [{"goal": f"{n} runs for one controller <= 30 s", "value": f"worst {worst:.1f} s",
              "met": worst <= 30.0},
             {"goal": f"{n} runs x 3 controllers <= 90 s", "value": f"{res['study_3_s']:.1f} s",
              "met": res["study_3_s"] <= 90.0},
             {"goal": ">= 16x faster than single runs one after another",
              "value": f"{speed:.0f}x", "met": speed >= 16.0}]
    out = Path(argv[argv.index("--out") + 1]) if argv and "--out" in argv else \
        ROOT / "bench" / "montecarlo_results.md"
    return {"title": "Monte-Carlo batch engine (twomr montecarlo)", "table": table,
            "goals": goals, "raw": res,
            "notes": [f"scaling plot: {out.with_suffix('.png').name}; details in {out.name}"]}


def _write(res, args, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n_runs = args.runs
    speed = n_runs * res["single_run_s"] / res["per_controller_s"]["aismc"]
    worst = max(res["per_controller_s"].values())
    lines = [f"# twomr montecarlo benchmark ({res['date']})", "",
             f"`{res['command']}` on {res['machine']}.", "",
             f"- one offline paper run (AISMC, 200 Hz): {res['single_run_s']:.3f} s (best of 3)",
             *[f"- {n_runs} runs, {c}: {s:.1f} s ({n_runs * res['single_run_s'] / s:.0f}x "
               "faster than one after another)" for c, s in res["per_controller_s"].items()],
             f"- {n_runs} runs x 3 controllers (one study): {res['study_3_s']:.1f} s",
             "",
             f"Goals: <= 30 s per controller: {'met' if worst <= 30 else 'missed'} (worst "
             f"{worst:.1f} s); <= 90 s for three: "
             f"{'met' if res['study_3_s'] <= 90 else 'missed'}; >= 16x faster than single "
             f"runs: {'met' if speed >= 16 else 'missed'} ({speed:.0f}x).", "",
             "| N | workers | wall [s] | runs/s |", "|---|---|---|---|"]
    lines += [f"| {n} | {w} | {s:.1f} | {n / s:.1f} |" for n, w, s in res["scaling"]]
    out.write_text("\n".join(lines) + "\n")
    out.with_suffix(".json").write_text(json.dumps(res, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    for w in sorted({w for _, w, _ in res["scaling"]}):
        pts = [(n, s) for n, ww, s in res["scaling"] if ww == w]
        ax.plot(*zip(*pts), "o-", label=f"{w} worker(s)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("runs N")
    ax.set_ylabel("wall time [s]")
    ax.set_title("twomr montecarlo: one controller, 50-s paper runs")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=100)
    plt.close(fig)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
    sys.exit(0)
