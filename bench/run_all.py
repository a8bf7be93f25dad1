"""The benchmark suite (``make bench``): every speed goal, one results file.

Runs the sections below (``--only`` / ``--skip`` pick some), each measuring its
cases in one run so that ratios compare like with like, and writes
``bench/results.md`` and ``bench/results.json``: machine, versions, the command,
and per section the date, the table (medians and ranges of repeated runs) and
each goal with its measured value.  Sections not run this time keep their
earlier entry (with its own date).  ``--quick`` runs every section at a tiny
size: a smoke test (CI runs it), whose figures mean nothing.

Benchmarks are not tests: nothing here fails on a slow machine.  The exit
status is 1 only when a section could not run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import traceback
from pathlib import Path

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(BENCH))
# DDS stays on this machine: loopback only, a domain of the suite's own
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "78")

from sections import print_section  # noqa: E402  (bench/, on the path above)

SECTIONS = ("sim", "mujoco", "sim_to_sim", "montecarlo", "latency", "lockstep", "realtime",
            "recorder", "bags")


def _section(name: str, quick: bool, scratch: Path) -> dict:
    """Run one section; ``quick`` sizes write their side files into ``scratch``."""
    if name == "sim":
        import bench_sim
        return bench_sim.measure(repeat=1 if quick else 3, peer_repeat=1 if quick else 2,
                                 duration=0.2 if quick else None)
    if name == "mujoco":
        import bench_mujoco
        return bench_mujoco.measure(repeat=1 if quick else 5, duration=1.0 if quick else None)
    if name == "sim_to_sim":
        import study_sim_to_sim
        return study_sim_to_sim.section(quick, scratch)
    if name == "montecarlo":
        import bench_montecarlo
        argv = (["--runs", "4", "--scaling", "1,4", "--duration", "0.2", "--margin-runs", "10",
                 "--margin-specs", "default",
                 "--out", str(scratch / "montecarlo_quick.md")] if quick else [])
        return bench_montecarlo.section(argv)
    if name == "latency":
        import bench_latency
        return bench_latency.measure(samples=100 if quick else 2000, blocks=1 if quick else 3)
    if name == "lockstep":
        import bench_lockstep
        return bench_lockstep.section(["--seconds", "1", "--duration", "2", "--repeat", "1",
                                       "--out", str(scratch / "lockstep_quick.md")]
                                      if quick else [])
    if name == "realtime":
        import bench_realtime
        return bench_realtime.measure(seconds=2.0 if quick else 60.0, first_only=quick)
    if name == "recorder":
        import bench_recorder
        return bench_recorder.measure(seconds=1.0 if quick else 60.0)
    if name == "bags":
        import bench_bags
        return bench_bags.section(["--quick"] if quick else [])
    raise ValueError(name)


def versions() -> dict:
    """Python and the libraries the figures depend on."""
    from importlib import metadata
    out = {"python": platform.python_version()}
    for dist in ("numpy", "numba", "scipy", "control", "ros-jazzy-rclpy", "rosbags"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def machine() -> str:
    """CPU model and count, as far as /proc tells."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{os.cpu_count()} cores, {model}, {platform.system()} {platform.release()}"


def to_markdown(results: dict) -> str:
    """``results.json``'s content as the Markdown of ``results.md``."""
    lines = ["# twomr benchmarks", "",
             "Written by `bench/run_all.py` (`make bench`); every figure comes from the run "
             "named in its section. Benchmarks, not tests: compare ratios within a section "
             "(one run, cases interleaved), not with figures of another day.", "",
             f"- machine of the latest run: {results['machine']} (each section names its "
             "own: sections not run again keep the machine they ran on)",
             "- versions: " + ", ".join(f"{k} {v}" for k, v in results["versions"].items()),
             ""]
    for name in SECTIONS:
        sec = results["sections"].get(name)
        if sec is None:
            continue
        lines += [f"## {sec['title']}", "",
                  f"{sec['date']}, `{sec['command']}`, on "
                  f"{sec.get('machine', results['machine'])}", ""]
        head, *body = sec["table"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(r) + " |" for r in body]
        lines += ["", "| goal | measured | |", "|---|---|---|"]
        lines += [f"| {g['goal']} | {g['value']} | {'met' if g['met'] else '**not met**'} |"
                  for g in sec["goals"]]
        if sec.get("notes"):
            lines += [""] + [f"- {n}" for n in sec["notes"]]
        lines.append("")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", help=f"comma-separated sections to run ({','.join(SECTIONS)})")
    ap.add_argument("--skip", default="", help="comma-separated sections not to run")
    ap.add_argument("--quick", action="store_true",
                    help="tiny sizes (smoke test); figures meaningless")
    ap.add_argument("--out", default=str(BENCH / "results"),
                    help="results path without suffix (default: bench/results)")
    args = ap.parse_args(argv)
    chosen = args.only.split(",") if args.only else list(SECTIONS)
    chosen = [s for s in chosen if s not in args.skip.split(",")]
    unknown = [s for s in chosen if s not in SECTIONS]
    if unknown:
        ap.error(f"unknown section(s) {','.join(unknown)}: use {','.join(SECTIONS)}")
    out = Path(args.out)
    if not out.parent.is_dir():
        print(f"run_all.py: --out {args.out}: folder {out.parent} does not exist (create it "
              "first)", file=sys.stderr)
        return 2
    old = {}
    if out.with_suffix(".json").exists() and not args.quick:
        before = json.loads(out.with_suffix(".json").read_text())
        old = before.get("sections", {})
        for sec in old.values():        # written before sections named their machine
            sec.setdefault("machine", before.get("machine", "unknown"))
    results = {"machine": machine(), "versions": versions(), "sections": dict(old)}
    command = " ".join([".venv/bin/python bench/run_all.py",
                        *(argv if argv is not None else sys.argv[1:])])
    failed = []
    for name in chosen:
        print(f"[bench] {name} ...", flush=True)
        t0 = time.monotonic()
        try:
            sec = _section(name, args.quick, out.parent)
        except Exception:       # noqa: BLE001 - report and go on with the other sections
            traceback.print_exc()
            failed.append(name)
            continue
        sec["date"] = time.strftime("%Y-%m-%d %H:%M")
        sec["machine"] = results["machine"]
        sec["command"] = command if args.only else f"{command} (section {name})"
        sec["wall_s"] = round(time.monotonic() - t0, 1)
        results["sections"][name] = sec
        print_section(sec)
        out.with_suffix(".json").write_text(json.dumps(results, indent=2) + "\n")
        out.with_suffix(".md").write_text(to_markdown(results))
    if failed:
        print(f"[bench] could not run: {', '.join(failed)}", file=sys.stderr)
        return 1
    print(f"[bench] wrote {out.with_suffix('.md')} and {out.with_suffix('.json')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
