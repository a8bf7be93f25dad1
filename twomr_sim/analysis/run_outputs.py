"""The files of a simulated run: timeseries.csv, metrics.json, report.md and the figures.

What ``twomr sim`` writes, as a library function with a test of its own:
one run writes its ``timeseries.csv`` and ``metrics.json`` at the top of the
folder, several write one subfolder each and share the overlay report.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..engine.timeseries import write_csv
from . import metrics as run_metrics
from .run_report import write_report


def write_run_outputs(out, runs: dict, walls: dict, ideal, t_end: float, source: str,
                      title: str, guides: dict | None = None) -> tuple:
    """Metrics and files of closed-loop ``runs`` (``{controller: run}``) into ``out``.

    ``walls``: wall time of each run [s]; ``ideal``: ``(xs, ys, end)`` of the
    ideal path; ``t_end`` [s] the simulated time.  Returns ``(metrics,
    report_path)``.
    """
    out = Path(out)
    xs, ys, end = ideal
    metrics, sources = {}, {}
    for name, run in runs.items():
        wall = walls[name]
        metrics[name] = run_metrics.compute(run, end, t_end=t_end)
        metrics[name]["wall_time_s"] = wall
        metrics[name]["real_time_factor"] = t_end / wall
        sources[name] = f"{source}, {wall:.2f} s wall ({t_end / wall:.0f}x real time)"
    names = list(runs)
    if len(names) == 1:
        write_csv(runs[names[0]], out / "timeseries.csv", closed_loop=True)
    else:
        for name in names:
            (out / name).mkdir(exist_ok=True)
            write_csv(runs[name], out / name / "timeseries.csv", closed_loop=True)
            _write_json(out / name / "metrics.json", metrics[name])
    report = write_report(runs, metrics, out, title, (xs, ys), sources, guides=guides)
    if len(names) == 1:  # single run: metrics.json holds that run's metrics
        _write_json(out / "metrics.json", metrics[names[0]])
    return metrics, report


def write_open_loop_outputs(out, run: dict, wall: float, source: str, title: str) -> Path:
    """Files of an open-loop run (voltages from a file, no controller) into ``out``."""
    out = Path(out)
    write_csv(run, out / "timeseries.csv")
    m = run_metrics.compute(run, None, t_end=float(run["t"][-1]))
    m["wall_time_s"] = wall
    return write_report({"open-loop": run}, {"open-loop": m}, out, title, None,
                        {"open-loop": source})


def _write_json(path: Path, data) -> None:
    path.write_text(json.dumps(data, indent=2) + "\n")


__all__ = ["write_open_loop_outputs", "write_run_outputs"]
