"""Paper-style figures (Figs. 2-8) and ``report.md`` for one or more runs.

Runs come as ``{label: run}`` dicts (see :mod:`twomr_sim.engine.timeseries`),
whatever made them: the offline simulator, or a recorded bag.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from . import claims as paper_claims
from .plotting import pyplot
from ..engine.timeseries import CHANNELS, voltage_columns, wheel_count

DISTURBANCE_WINDOW = (15.0, 25.0)
FIGURES = {
    "fig2_linear_velocity_error.png": "Fig. 2: linear velocity errors e_vx, e_vy",
    "fig3_angular_velocity_error.png": "Fig. 3: angular velocity error e_w",
    "fig4_sliding_surface_linear.png": "Fig. 4: sliding variables sigma_vx, sigma_vy",
    "fig5_sliding_surface_angular.png": "Fig. 5: sliding variable sigma_w",
    "fig6_wheel_voltages.png": "Fig. 6: wheel voltages u1, u2, u3",
    "fig7_adaptive_gains.png": "Fig. 7: adaptive gains a_hat",
    "fig8_xy_path.png": "Fig. 8: the robot's path in the odom frame",
}


def _has(run, col) -> bool:
    return col in run and np.isfinite(run[col]).any()


def _shade(ax, window, first: bool):
    if window is not None:
        ax.axvspan(*window, color="0.9", zorder=0,
                   label="disturbance on" if first else "_disturbance")


def guides_from(controller: dict) -> dict:
    """Return the lines the figures draw from ``controller_node``'s parameters.

    ``delta`` (the boundary layer, on the sigma plots), ``dead_zone`` (AISMC's
    adaptation dead zone, on them too), ``a_max`` (the gain clamp) and
    ``ismc_gain`` (ISMC's fixed G, on the gain plot), each per channel.
    """
    return {"delta": tuple(controller["delta"]),
            "dead_zone": tuple(controller["adaptation_dead_zone"]),
            "a_max": tuple(controller["a_max"]), "ismc_gain": tuple(controller["ismc_gain"])}


#: Per figure column: ``[(guide key, line style, legend label, drawn if this law ran)]``.
_GUIDES = {"sigma": [("delta", "--", "+-delta (boundary layer)", None),
                     ("dead_zone", ":", "+-eps (AISMC dead zone)", "aismc")],
           "a_hat": [("a_max", "--", "a_max (clamp)", "aismc"),
                     ("ismc_gain", "-.", "ISMC G", "ismc")]}


def _draw_guides(ax, col, guides, runs) -> None:
    kind = col.rsplit("_", 1)[0]
    if not guides or kind not in _GUIDES:
        return
    i = ("vx", "vy", "w").index(col.rsplit("_", 1)[1])
    for key, style, label, law in _GUIDES[kind]:
        if law is not None and law not in runs:
            continue
        v = guides[key][i]
        ax.axhline(v, color="0.35", ls=style, lw=0.8, label=label)
        if kind == "sigma":
            ax.axhline(-v, color="0.35", ls=style, lw=0.8, label="_" + label)


#: Rows per line drawn at most (4 per bin of :func:`shown_rows`), far more than pixels.
SHOWN_BINS = 2500


def shown_rows(series, bins: int = SHOWN_BINS) -> np.ndarray:
    """Return the rows a line needs to look the same at a figure's resolution.

    ``series``: equal-length arrays drawn against each other or against row
    order (``t`` and a column, or ``x`` and ``y``).  Up to ``4 * bins`` rows
    every row is kept.  Beyond, the rows are cut into ``bins`` runs of equal
    length and each keeps its first and last row, and for every series its
    smallest and largest value and its first NaN (where the line breaks): the
    line's envelope per bin, which a bin far narrower than a pixel draws as the
    full line does (an hour at 200 Hz: 720,000 rows, 10,000 to 25,000 drawn).
    """
    series = [np.asarray(v, dtype=float) for v in series]
    n = len(series[0])
    if n <= 4 * bins:
        return np.arange(n)
    edges = np.linspace(0, n, bins + 1).astype(np.int64)
    keep = [edges[:-1], edges[1:] - 1]
    rank = np.repeat(np.arange(bins), np.diff(edges))        # each row's bin
    for v in series:
        nan = np.isnan(v)
        low = np.minimum.reduceat(np.where(nan, np.inf, v), edges[:-1])
        high = np.maximum.reduceat(np.where(nan, -np.inf, v), edges[:-1])
        for hit in (v == low[rank], v == high[rank], nan):
            first = np.flatnonzero(hit)
            if len(first):
                b = rank[first]
                keep.append(first[np.r_[True, b[1:] != b[:-1]]])   # the bin's first hit
    return np.unique(np.concatenate(keep))


def _time_figure(plt, runs, cols, ylabels, title, path, window, guides=None):
    height = 2.6 * len(cols)
    fig, axes = plt.subplots(len(cols), 1, sharex=True, figsize=(8, height), squeeze=False)
    for k, (ax, col, yl) in enumerate(zip(axes[:, 0], cols, ylabels)):
        _shade(ax, window, k == 0)
        for label, run in runs.items():
            if _has(run, col):
                rows = shown_rows((run["t"], run[col]))
                ax.plot(run["t"][rows], run[col][rows], lw=1.0, label=label)
        _draw_guides(ax, col, guides, runs)
        ax.set_ylabel(yl)
        ax.grid(True, lw=0.3)
    axes[0, 0].set_title(title)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[-1, 0].set_xlabel("t [s]")
    # fixed margins [in] (tight_layout measured every artist: 0.4 s a figure)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.5 / height, top=1 - 0.35 / height,
                        hspace=0.12)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_figures(runs: dict, out: Path, ideal_path=None, window=DISTURBANCE_WINDOW,
                 guides: dict | None = None) -> dict:
    """Write the Figs. 2-8 PNGs into ``out``; returns ``{file: note}``.

    A figure whose columns no run has is skipped, and its note says why.
    ``guides`` (:func:`guides_from`) adds the boundary layer and dead zone to
    the sigma plots and the gain clamp and ISMC's G to the gain plot.
    """
    plt = pyplot()
    out = Path(out)
    notes = {}

    def want(name, cols):
        ok = any(_has(r, c) for r in runs.values() for c in cols)
        if not ok:
            notes[name] = "skipped: no run has " + ", ".join(cols)
        return ok

    volts = voltage_columns(max((wheel_count(r) for r in runs.values()), default=3))
    specs = [
        ("fig2_linear_velocity_error.png", ["e_vx", "e_vy"], ["e_vx [m/s]", "e_vy [m/s]"]),
        ("fig3_angular_velocity_error.png", ["e_w"], ["e_w [rad/s]"]),
        ("fig4_sliding_surface_linear.png", ["sigma_vx", "sigma_vy"],
         ["sigma_vx [m/s]", "sigma_vy [m/s]"]),
        ("fig5_sliding_surface_angular.png", ["sigma_w"], ["sigma_w [rad/s]"]),
        ("fig6_wheel_voltages.png", list(volts), [f"{u} [V]" for u in volts]),
        ("fig7_adaptive_gains.png", ["a_hat_vx", "a_hat_vy", "a_hat_w"],
         ["a_hat_vx [m/s^2]", "a_hat_vy [m/s^2]", "a_hat_w [rad/s^2]"]),
    ]
    # the last row is the final state: the voltage computed from it is never applied
    # (metrics leave it out of chattering, energy and max |u| too)
    applied = {label: {k: v[:-1] for k, v in run.items()} for label, run in runs.items()}
    for name, cols, ylabels in specs:
        if want(name, cols):
            _time_figure(plt, applied if cols[0] == "u1" else runs, cols, ylabels,
                         FIGURES[name], out / name, window, guides)
            notes[name] = FIGURES[name]
    name = "fig8_xy_path.png"
    if want(name, ["x", "y"]):
        fig, ax = plt.subplots(figsize=(6.5, 6.5))
        if ideal_path is not None:
            ax.plot(ideal_path[0], ideal_path[1], "k--", lw=1.0, label="ideal (reference)")
            ax.plot(ideal_path[0][-1], ideal_path[1][-1], "kx", ms=9, label="ideal end")
        for label, run in runs.items():
            rows = shown_rows((run["x"], run["y"]))
            line, = ax.plot(run["x"][rows], run["y"][rows], lw=1.2, label=label)
            if "x_true" in run and np.isfinite(run["x_true"]).any():
                rows = shown_rows((run["x_true"], run["y_true"]))
                ax.plot(run["x_true"][rows], run["y_true"][rows], ":", color=line.get_color(),
                        lw=1.2, label=f"{label} true (ground truth)")
            ax.plot(run["x"][0], run["y"][0], "o", color=line.get_color(), ms=6)
            ax.plot(run["x"][-1], run["y"][-1], "s", color=line.get_color(), ms=6,
                    label=f"{label} stop")
            if window is not None and label == next(iter(runs)):
                # (the first run's times only: the runs pass close by, labels would overlap)
                for tw in window:
                    i = int(np.searchsorted(run["t"], tw))
                    if i < run["t"].size:
                        ax.annotate(f"t={tw:g}", (run["x"][i], run["y"][i]), fontsize=7)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=8)
        ax.set_title(FIGURES[name] + " (circle: start, square: stop)")
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        notes[name] = FIGURES[name]
    return notes


def _f(x, fmt="{:.4g}"):
    if isinstance(x, str):
        return x
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def metrics_table(metrics: dict) -> str:
    """Markdown table: one row per run, the key figures per window."""
    labels = list(metrics)
    rows = []

    def add(name, get, window=None):
        def cell(m):
            # a window the run does not span all of (a shorter run) is marked so
            part = window is not None and not m["windows"][window].get("covered", True)
            return _f(get(m)) + (" (partial window)" if part else "")
        rows.append("| " + name + " | " + " | ".join(cell(metrics[lb]) for lb in labels)
                    + " |")

    rate = {"vx": "m/s", "vy": "m/s", "w": "rad/s"}
    dist = {"vx": "m", "vy": "m", "w": "rad"}
    for wname in ("friction", "disturbance", "late_disturbance", "after"):
        for ch in CHANNELS:
            add(f"{wname}: RMS e_{ch} [{rate[ch]}]",
                lambda m, w=wname, c=ch: m["windows"][w]["rms_e_" + c], wname)
        add(f"{wname}: max e_w [rad/s]", lambda m, w=wname: m["windows"][w]["max_e_w"], wname)
        add(f"{wname}: max sigma_w [rad/s]",
            lambda m, w=wname: m["windows"][w]["max_sigma_w"], wname)
    for ch in CHANNELS:
        add(f"whole run: IAE e_{ch} [{dist[ch]}]", lambda m, c=ch: m["whole_run"]["iae_" + c])
    add("final distance to ideal end [m]", lambda m: m.get("final_distance_to_ideal_end"))
    add("odometry's end from the true end [m]", lambda m: m.get("final_odometry_drift"))
    for i in range(3):
        add(f"chattering index u{i + 1} [V/s]", lambda m, i=i: m["chattering_index"][i])
    add("control energy [V^2 s]", lambda m: m["control_energy_total"])
    add("max |u| [V]", lambda m: m["max_abs_voltage"])
    add("rows / without a controller answer", lambda m: f"{m['rows']} / {m['incomplete_rows']}")
    head = "| metric | " + " | ".join(labels) + " |\n|---|" + "---|" * len(labels) + "\n"
    return head + "\n".join(rows) + "\n"


def write_report(runs: dict, metrics: dict, out, title: str, ideal_path=None,
                 sources: dict | None = None, notes: list | None = None,
                 guides: dict | None = None) -> Path:
    """Figures, ``metrics.json`` and ``report.md`` for ``runs`` into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    fig_notes = draw_figures(runs, out, ideal_path, guides=guides)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    lines = [f"# {title}", ""]
    if sources:
        lines += ["Runs:", ""] + [f"- **{k}**: {v}" for k, v in sources.items()] + [""]
    for n in notes or []:
        lines += [f"> {n}", ""]
    for label, m in metrics.items():
        if m.get("incomplete_rows"):
            lines += [f"> {label}: {m['incomplete_rows']} of {m['rows']} rows have no recorded "
                      "controller answer (e.g. the last odometry, recorded before its answer "
                      "arrived); every metric uses the rows that have its data.", ""]
    lines += ["## Metrics", "", "Windows are half-open [a, b) s: friction [2, 15), "
              "disturbance [15, 25), late_disturbance [20, 25), after [25, 50).", "",
              metrics_table(metrics)]
    if "aismc" in runs and "ismc" in metrics and "aismc" in metrics:
        lines += ["## The paper's claims", "", "| claim | statement | value | bound | holds |",
                  "|---|---|---|---|---|"]
        for c in paper_claims.evaluate(metrics["aismc"], metrics["ismc"]):
            value = "n/a" if c.value is None else f"{c.value:.4g}"
            bound = "n/a" if c.bound is None else f"{c.bound:.4g}"
            holds = c.note if c.holds is None else "yes" if c.holds else "**no**"
            lines.append(f"| {c.name} | {c.statement} | {value} | {bound} | {holds} |")
        lines.append("")
    lines += ["## Figures", ""]
    for name, note in fig_notes.items():
        if note.startswith("skipped"):
            lines.append(f"- `{name}`: {note}")
        else:
            lines.append(f"- {note}: ![{name}]({name})")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return out / "report.md"
