"""Benchmark: ``twomr montecarlo``'s batch engines (``make bench-montecarlo``).

Goals: 1,000 paper runs for one controller in at most 5 s of wall
time here, the 3-controller study in at most 12 s, 10,000 runs in at most 40 s
(compiled engine); ``twomr montecarlo --runs 20`` finished, outputs written, in
at most 2 s once the compilation cache is filled; ``--margin`` for one
controller at 500 runs per level in at most 60 s; the numpy engine no slower
than before.  Measures, in one run: a single run (best of 3), the compiled
kernel's first call in a process (cache load), the 1,000-run study per
controller and for all three on both engines, the scaling with N and the
worker count (one worker up to N = 1,000), the CLI's wall time at 20 runs, and
``--margin`` at 500 runs per level, for a final-distance spec (AISMC's runs only)
and for the default spec (the claims compare with ISMC, so ISMC runs too); writes
``bench/montecarlo_results.md`` (and a plot) with the command that made them.
"""

from __future__ import annotations

import argparse
import io
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from twomr_control.parameters.config import load_scenario  # noqa: E402
from twomr_sim.analysis.study_plan import draw_table, load_ranges  # noqa: E402
from twomr_sim.analysis.study_run import run_study  # noqa: E402
from twomr_sim.engine import batch_jit  # noqa: E402
from twomr_sim.engine.simulator import simulate  # noqa: E402

LAWS = ("aismc", "ismc", "pid")


def timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def cli_wall(runs: int, duration: float) -> float:
    """Wall time of ``twomr montecarlo --runs N`` in a new process, outputs and plots written."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "twomr_sim.cli", "montecarlo", "--runs", str(runs),
               "--params", str(ROOT / "config" / "paper_uturn.yaml"),
               "-p", f"trajectory_node.duration:={duration!r}", "--out", str(Path(tmp) / "mc")]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        return time.perf_counter() - t0


def margin_wall(runs: int, duration: float, spec: str | None) -> tuple:
    """``(wall [s], levels)`` of ``twomr montecarlo --margin --controllers aismc``, new process."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "twomr_sim.cli", "montecarlo", "--margin", "--runs",
               str(runs), "--controllers", "aismc",
               "--params", str(ROOT / "config" / "paper_uturn.yaml"),
               "-p", f"trajectory_node.duration:={duration!r}", "--out", str(Path(tmp) / "mg")]
        cmd += ["--spec", spec] if spec else []
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        found = json.loads((Path(tmp) / "mg" / "margin.json").read_text())
        return wall, len(found["controllers"]["aismc"]["levels"])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--scaling", default="1,10,100,1000,10000",
                    help="N values of the scaling curve, compiled engine (comma-separated)")
    ap.add_argument("--duration", type=float, default=50.0,
                    help="profile length [s] (a smoke test uses a short one)")
    ap.add_argument("--cli-runs", type=int, default=20, help="runs of the CLI's timed study")
    ap.add_argument("--margin-runs", type=int, default=500,
                    help="runs per level of the timed --margin (0: not measured)")
    ap.add_argument("--margin-specs", default="final_distance<=0.02,default",
                    help="--spec values of the timed --margin, comma-separated ('default': "
                         "none given)")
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
           "date": time.strftime("%Y-%m-%d %H:%M"), "single_run_s": single,
           "compiled": batch_jit.available()}
    table = draw_table(ranges, args.runs, 0)
    engines = ("numba", "numpy") if res["compiled"] else ("numpy",)

    def study(laws, t, n, engine, workers=args.workers):
        return timed(lambda: run_study(sc, list(laws), t, n, workers, progress_stream=quiet,
                                       engine=engine))
    if res["compiled"]:
        res["first_call_s"] = study(["aismc"], draw_table(ranges, 1, 0), 1, "numba")
        print(f"compiled kernel, first call in this process (cache load or compile): "
              f"{res['first_call_s']:.1f} s", flush=True)
    res["per_controller_s"], res["study_3_s"] = {}, {}
    for e in engines:
        per = {}
        for c in (LAWS if e == engines[0] else ("aismc",)):
            per[c] = study([c], table, args.runs, e)
            print(f"{args.runs} runs, {c}, {e}, {args.workers} workers: {per[c]:.1f} s",
                  flush=True)
        res["per_controller_s"][e] = per
    res["study_3_s"][engines[0]] = study(LAWS, table, args.runs, engines[0])
    print(f"{args.runs} runs x 3 controllers, {engines[0]}: "
          f"{res['study_3_s'][engines[0]]:.1f} s", flush=True)
    scaling = []
    for n in (int(x) for x in args.scaling.split(",")):
        t = draw_table(ranges, n, 0)
        for w in sorted({1, args.workers}) if n <= 1000 else [args.workers]:
            s = study(["aismc"], t, n, engines[0], w)
            scaling.append((n, w, s))
            print(f"N = {n:5d}, {w} worker(s), {engines[0]}: {s:.1f} s", flush=True)
    res["scaling"], res["engine"] = scaling, engines[0]
    res["cli_runs"] = args.cli_runs
    res["cli_s"] = cli_wall(args.cli_runs, args.duration)
    print(f"twomr montecarlo --runs {args.cli_runs}: {res['cli_s']:.1f} s wall", flush=True)
    res["margin_runs"], res["margin"] = args.margin_runs, {}
    for name in args.margin_specs.split(","):
        spec = None if name == "default" else name
        if args.margin_runs > 0:
            res["margin"][name] = margin_wall(args.margin_runs, args.duration, spec)
            print(f"twomr montecarlo --margin --runs {args.margin_runs} --controllers aismc, "
                  f"spec {name}: {res['margin'][name][0]:.1f} s "
                  f"({res['margin'][name][1]} levels)", flush=True)
    res["runs"] = args.runs
    _write(res, args, Path(args.out))
    return res


def _goals(res) -> list:
    n, e = res["runs"], res["engine"]
    per = res["per_controller_s"][e]
    worst = max(per.values())
    big = [s for k, w, s in res["scaling"] if k == 10000 and w > 1]
    goals = [{"goal": f"{n} runs for one controller <= 5 s ({e})", "value": f"worst {worst:.1f} s",
              "met": worst <= 5.0},
             {"goal": f"{n} runs x 3 controllers <= 12 s ({e})",
              "value": f"{res['study_3_s'][e]:.1f} s", "met": res["study_3_s"][e] <= 12.0},
             {"goal": f"twomr montecarlo --runs {res['cli_runs']} <= 2 s wall (cache filled)",
              "value": f"{res['cli_s']:.1f} s", "met": res["cli_s"] <= 2.0}]
    mg = res.get("margin", {}).get("final_distance<=0.02")
    if mg:
        goals.append({"goal": f"--margin, one controller, {res['margin_runs']} runs per level "
                              "<= 60 s", "value": f"{mg[0]:.1f} s ({mg[1]} levels)",
                      "met": mg[0] <= 60.0})
    if big:
        goals.append({"goal": "10000 runs <= 40 s", "value": f"{big[0]:.1f} s",
                      "met": big[0] <= 40.0})
    if "numpy" in res["per_controller_s"] and e != "numpy":
        a, b = res["per_controller_s"]["numpy"]["aismc"], per["aismc"]
        goals.append({"goal": "compiled engine faster than numpy (same run)",
                      "value": f"{a / b:.1f}x ({b:.1f} s against {a:.1f} s)", "met": b < a})
    return goals


def section(argv=None) -> dict:
    """Run :func:`main` and return its figures as a section of bench/run_all.py."""
    res = main(argv)
    n, single = res["runs"], res["single_run_s"]
    table = [["case", "wall [s]", "x faster than single runs"],
             ["one offline paper run (AISMC, 200 Hz, best of 3)", f"{single:.3f}", ""]]
    if "first_call_s" in res:
        table.append(["compiled kernel: first call in a process", f"{res['first_call_s']:.1f}",
                      ""])
    for e, per in res["per_controller_s"].items():
        table += [[f"{n} runs, {c}, {e}", f"{s:.1f}", f"{n * single / s:.0f}"]
                  for c, s in per.items()]
    for e, s in res["study_3_s"].items():
        table.append([f"{n} runs x 3 controllers (one study), {e}", f"{s:.1f}", ""])
    table += [[f"scaling: N = {k}, {w} worker(s), {res['engine']}", f"{s:.1f}", ""]
              for k, w, s in res["scaling"]]
    table.append([f"twomr montecarlo --runs {res['cli_runs']} (new process, plots)",
                  f"{res['cli_s']:.1f}", ""])
    for name, (wall, levels) in res.get("margin", {}).items():
        laws = "aismc" if name != "default" else "aismc and ismc (the claims)"
        table.append([f"twomr montecarlo --margin, {res['margin_runs']} runs per level, "
                      f"spec {name}: {levels} levels of {laws}", f"{wall:.1f}", ""])
    out = Path(argv[argv.index("--out") + 1]) if argv and "--out" in argv else \
        ROOT / "bench" / "montecarlo_results.md"
    return {"title": "Monte-Carlo batch engines (twomr montecarlo)", "table": table,
            "goals": _goals(res), "raw": res,
            "notes": [f"scaling plot: {out.with_suffix('.png').name}; details in {out.name}"]}


def _write(res, args, out: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    n_runs = args.runs
    lines = [f"# twomr montecarlo benchmark ({res['date']})", "",
             f"`{res['command']}` on {res['machine']}.", "",
             f"- one offline paper run (AISMC, 200 Hz): {res['single_run_s']:.3f} s (best of 3)"]
    if "first_call_s" in res:
        lines.append(f"- compiled kernel, first call in a process: {res['first_call_s']:.1f} s")
    for e, per in res["per_controller_s"].items():
        lines += [f"- {n_runs} runs, {c}, {e}: {s:.1f} s" for c, s in per.items()]
    lines += [f"- {n_runs} runs x 3 controllers (one study), {e}: {s:.1f} s"
              for e, s in res["study_3_s"].items()]
    lines += [f"- `twomr montecarlo --runs {res['cli_runs']}` (new process, outputs and "
              f"plots): {res['cli_s']:.1f} s"]
    lines += [f"- `twomr montecarlo --margin --runs {res['margin_runs']} --controllers aismc`, "
              f"spec {name}: {wall:.1f} s ({levels} levels)"
              for name, (wall, levels) in res.get("margin", {}).items()]
    lines += ["", "Goals:", ""]
    lines += [f"- {g['goal']}: {'met' if g['met'] else 'missed'} ({g['value']})"
              for g in _goals(res)]
    lines += ["", f"| N | workers | wall [s] ({res['engine']}) | runs/s |", "|---|---|---|---|"]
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
    ax.set_title(f"twomr montecarlo ({res['engine']}): one controller, "
                 f"{args.duration:g}-s paper runs")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=100)
    plt.close(fig)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
    sys.exit(0)
