"""``twomr montecarlo``'s results: per-run figures, the claims, the worst case, files and plots.

Pure module (numpy; matplotlib for the plots).  Takes what
:func:`twomr_sim.analysis.study_run.run_study` returned for the table that
:func:`twomr_sim.analysis.study_plan.draw_table` drew, and writes ``runs.csv``,
``summary.md`` / ``summary.json`` and the plots.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from twomr_control.parameters.table import spec_map

from . import claims as paper_claims
from . import sobol
from . import study_analysis
from .plotting import draw, pyplot
from ..engine.batch import VECTOR

FIGURES = ("final_distance", "rms_e_w_disturbance", "max_sigma_w_late", "chattering_max",
           "a_hat_w_max")
#: Unit of each figure (summary.md, the plots).
FIGURE_UNITS = {"final_distance": "m", "rms_e_w_disturbance": "rad/s",
                "max_sigma_w_late": "rad/s", "chattering_max": "V/s", "a_hat_w_max": "rad/s^2"}
#: Figures the sensitivity ranking is computed for.
RANKED = ("final_distance", "rms_e_w_disturbance", "chattering_max")


def _row_figures(m: dict) -> dict:
    return {"final_distance": m.get("final_distance_to_ideal_end"),
            "rms_e_w_disturbance": m["windows"]["disturbance"]["rms_e_w"],
            "max_sigma_w_late": m["windows"]["late_disturbance"]["max_sigma_w"],
            "chattering_max": max(m["chattering_index"]),
            "a_hat_w_max": m.get("a_hat_w_max")}


def figures_of(rows: list) -> dict:
    """Return ``{figure: array over the runs}`` of one controller's result rows."""
    return {k: np.array([_row_figures(m)[k] for m in rows], dtype=float) for k in FIGURES}


def _param_text(key, value) -> str:
    if key in VECTOR:
        return "[" + ", ".join(repr(float(v)) for v in value) + "]"
    if key == "noise_seed":
        return str(int(value))
    return repr(float(value))


def evaluate_claims(results: dict) -> list | None:
    """Per run, the paper's claims (AISMC against ISMC on the same plant), or None."""
    if "aismc" not in results or "ismc" not in results:
        return None
    return [paper_claims.evaluate(a, i) for a, i in zip(results["aismc"], results["ismc"])]


def all_judged_hold(claims: list) -> bool:
    """Tell whether every claim that was judged holds (those not covered are left out)."""
    return all(c.holds for c in claims if c.holds is not None)


def _rate(verdicts: list) -> float | None:
    """Share of True among the judged verdicts (None where none was judged)."""
    judged = [v for v in verdicts if v is not None]
    return float(np.mean(judged)) if judged else None


def write_outputs(out: Path, results: dict, table: dict, runs: int, header: dict,
                  sobol_problem: dict | None = None, figures=None) -> dict:
    """``runs.csv``, ``summary.md``, ``study.json`` and the plots; returns the summary.

    ``sobol_problem``: the table is Saltelli's sample of this SALib problem
    (:func:`twomr_sim.analysis.sobol.sample_table`): the ranking is by Sobol'
    indices instead of rank regression.  ``figures``: a
    :class:`~twomr_sim.analysis.plotting.FigureWorkers` to draw the plots in
    (None: in this process).
    """
    out.mkdir(parents=True, exist_ok=True)
    per_run_claims = evaluate_claims(results)
    params = [k for k in table]                 # ranged parameters, then noise_seed
    with open(out / "runs.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["run", "controller", *[f"plant_node.{k}" for k in params],
                    *FIGURES, "claims_ok"])
        for c, rows in results.items():
            for r, m in enumerate(rows):
                f = _row_figures(m)
                ok = ""
                if per_run_claims is not None and c == "aismc":
                    ok = str(all_judged_hold(per_run_claims[r])).lower()
                w.writerow([r, c, *[_param_text(k, table[k][r]) for k in params],
                            *["" if f[k] is None else repr(f[k]) for k in FIGURES], ok])
    summary = {"header": header, "controllers": {}, "intervals": {}, "worst": {},
               "sensitivity": {}, "sensitivity_method": "rank" if sobol_problem is None
               else "sobol"}
    columns = study_analysis.parameter_columns(table) if sobol_problem is None else None
    per_law = {c: figures_of(rows) for c, rows in results.items()}
    for c, figs in per_law.items():
        boot = {k: study_analysis.bootstrap_percentiles(v, seed=header.get("seed", 0))
                for k, v in figs.items() if np.isfinite(v).any()}
        summary["controllers"][c] = {k: {p: e for p, (e, _, _) in b.items()}
                                     for k, b in boot.items()}
        summary["intervals"][c] = {k: {p: [lo, hi] for p, (_, lo, hi) in b.items()}
                                   for k, b in boot.items()}
        summary["worst"][c] = _worst(c, figs["final_distance"], table, header, r_claims=(
            None if per_run_claims is None or c != "aismc" else per_run_claims))
        summary["sensitivity"][c] = {
            k: study_analysis.rank_regression(columns, figs[k]) if sobol_problem is None else
            sobol.indices(sobol_problem, figs[k], seed=header.get("seed", 0)) for k in RANKED}
    if per_run_claims is not None:
        names = [x.name for x in per_run_claims[0]]
        summary["claims"] = {n: _rate([rc[i].holds for rc in per_run_claims])
                             for i, n in enumerate(names)}
        summary["claims_not_judged"] = {x.name: x.note for x in per_run_claims[0]
                                        if x.holds is None}
        summary["claims_all"] = float(np.mean([all_judged_hold(rc)
                                               for rc in per_run_claims]))
    (out / "study.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "summary.md").write_text(_summary_md(summary, runs))
    draw(figure_jobs(out, per_law, table, summary["sensitivity"]), figures)
    return summary


def _worst(controller, final_distance, table, header, r_claims=None) -> dict | None:
    """Return the run with the largest final distance (and the one breaking most claims)."""
    def row(r, why):
        values = {k: (table[k][r].tolist() if hasattr(table[k][r], "tolist") else table[k][r])
                  for k in table}
        return {"run": r, "why": why, "final_distance": float(final_distance[r]),
                "plant_node": values,
                "command": study_analysis.sim_command(
                    header.get("config_files") or [header.get("config", "PARAMS")],
                    controller, values, f"out/worst_{controller}_run{r}",
                    header.get("overrides") or ())}
    r = study_analysis.worst_run(final_distance)
    if r is None:
        return None
    out = {"final_distance": row(r, "largest final distance")}
    if r_claims is not None:
        broken = [sum(1 for x in rc if x.holds is False) for rc in r_claims]
        rb = int(np.argmax(broken))
        out["claims"] = dict(row(rb, f"breaks {broken[rb]} of the paper's claims"),
                             claims_broken=[x.name for x in r_claims[rb] if x.holds is False])
    return out


def _summary_md(s: dict, runs: int) -> str:
    h = s["header"]
    lines = [f"# twomr montecarlo: {runs} runs per controller", "",
             f"Config `{h['config']}`, ranges `{h['ranges']}`, seed {h['seed']}, "
             f"{h['wall_time_s']:.1f} s wall ({h.get('engine', 'numpy')} engine, "
             f"{h['workers']} workers"
             + (f", Dask {h['dask']}" if h.get("dask") else "") + "). Reproduce any row of "
             "`runs.csv` with `twomr sim --params PARAMS -p plant_node.NAME:=VALUE ...` "
             "(its plant_node columns): each run is integrated with the RK4 step its own "
             "friction needs, as `twomr sim` does.", "",
             "## Error figures (percentiles 5 / 50 / 95)", "",
             "The median's 95 % bootstrap interval in brackets (1,000 resamples of the runs): "
             "two studies differ where their intervals do not overlap.", "",
             "| controller | " + " | ".join(f"{k} [{FIGURE_UNITS[k]}]" for k in FIGURES) + " |",
             "|---|" + "---|" * len(FIGURES)]
    for c, figs in s["controllers"].items():
        cells = []
        for k in FIGURES:
            v = figs.get(k)
            ci = s.get("intervals", {}).get(c, {}).get(k, {}).get(50)
            cells.append("" if v is None else f"{v[5]:.4g} / {v[50]:.4g} / {v[95]:.4g}"
                         + ("" if not ci else " [no interval: one run]" if ci[0] is None
                            else f" [{ci[0]:.3g}, {ci[1]:.3g}]"))
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    if "claims" in s:
        lines += ["", "## The paper's claims: share of runs where each holds (AISMC vs ISMC "
                  "on the same plant)", "", "| claim | success rate |", "|---|---|"]
        lines += [f"| {n} | " + ("not judged: " + s["claims_not_judged"].get(n, "")
                                 if v is None else f"{100 * v:.1f} %") + " |"
                  for n, v in s["claims"].items()]
        lines += [f"| all | {100 * s['claims_all']:.1f} % |"]
        never = [n for n, v in s["claims"].items() if v == 0.0]
        if never:
            lines += ["", "Claim " + ", ".join(never) + " holds in no run, so all of them "
                      "together hold in none."
                      + (" The ranges add twist noise (`odom_twist_noise_std`), while the "
                         "paper's claims are for a perfect twist: on a noisy one the paper's "
                         "AISMC chatters (claim 4 bounds its chattering index at 20 V/s; "
                         "control_design.md section 1). Leave the noise out of the ranges, or "
                         "study a config with the noise-robust settings "
                         "(config/kiwi_encoders.yaml), to see the other claims together."
                         if "4" in never and s["header"].get("noisy") else "")]
    lines += _worst_md(s) + _sensitivity_md(s)
    lines += ["", "Figures: `final_distance_ecdf.png`, `rms_e_w_disturbance_ecdf.png` (share of "
              "runs at or below each value, log scale: laws an order of magnitude apart fit "
              "one plot), `final_distance_vs_parameters.png` (a panel per perturbed "
              "scalar), `sensitivity.png`.", ""]
    return "\n".join(lines)


def _worst_md(s: dict) -> list:
    lines = ["", "## Worst cases", "",
             "Per controller, the run with the largest final distance (and, for AISMC, the "
             "one that breaks most of the paper's claims); the command runs it alone.", ""]
    for c, w in s.get("worst", {}).items():
        if not w:
            continue
        for key, r in w.items():
            broken = r.get("claims_broken")
            lines += [f"- **{c}**, run {r['run']} ({r['why']}"
                      + (": " + ", ".join(broken) if broken else "") + "): final distance "
                      f"{100 * r['final_distance']:.2f} cm", "", "  ```sh",
                      f"  {r['command']}", "  ```"]
    return lines


def _sobol_md(s: dict) -> list:
    lines = ["", "## What matters most (Sobol' indices, SALib)", "",
             f"Saltelli's sample of the ranges ({s['header'].get('sobol_base')} base samples "
             "x (parameters + 2) plants, one noise sequence for all). ST, the total-order "
             "index: the share of the figure's variance that goes when the parameter alone is "
             "fixed (its own effect and every interaction); S1 the share it explains alone; "
             "ST much above S1 means interactions. In brackets: half the 95 % bootstrap "
             "interval. The three largest ST per figure:", "",
             "| controller | figure | largest ST (S1) |", "|---|---|---|"]
    return lines + _ranking_rows(
        s, "not computed: a run without this figure, or a figure that does not vary",
        lambda r: ", ".join(f"{n} {v:.2f} [{r['st_conf'][n]:.2f}] ({r['s1'][n]:.2f})"
                            for n, v in list(r["st"].items())[:3]))


def _ranking_rows(s: dict, missing: str, cells) -> list:
    """One table row per controller and ranked figure: ``cells(ranking)`` or ``missing``."""
    return [f"| {c} | {k} | " + (missing if r is None else cells(r)) + " |"
            for c, figs in s.get("sensitivity", {}).items() for k, r in figs.items()]


def _sensitivity_md(s: dict) -> list:
    if s.get("sensitivity_method") == "sobol":
        return _sobol_md(s)
    lines = ["", "## What matters most (rank regression)", "",
             "Standardized rank regression coefficients (SRRC) of each perturbed parameter: "
             "+1 / -1 when the figure's rank follows the parameter's alone, up or down; 0 "
             "when it does not move it. R^2 is the share of the figure's rank variation the "
             "parameters explain together (low: interactions or noise dominate). The three "
             "largest per figure:", "",
             "| controller | figure | R^2 | largest SRRC |", "|---|---|---|---|"]
    return lines + _ranking_rows(
        s, " | too few runs",
        lambda r: f"{r['r2']:.2f} | " + ", ".join(f"{n} {v:+.2f}"
                                                  for n, v in list(r["srrc"].items())[:3]))


def figure_jobs(out: Path, per_law: dict, table: dict, sensitivity: dict | None = None) -> list:
    """Return the study's figures as ``[(function, args)]`` on plain arrays (picklable).

    ``per_law``: ``{controller: figures_of(its rows)}``.  Each job writes one PNG
    into ``out``; :func:`twomr_sim.analysis.plotting.draw` runs them here or in
    :class:`~twomr_sim.analysis.plotting.FigureWorkers`.
    """
    jobs = []                       # the heaviest first: two workers then finish together
    names = [k for k in table if k != "noise_seed" and k not in VECTOR]
    if names:
        units = spec_map("plant_node")
        columns = {f"plant_node.{k}" + (f" [{units[k].unit}]" if k in units and units[k].unit
                                        else ""): np.asarray(table[k], float) for k in names}
        distance = {c: figs["final_distance"] for c, figs in per_law.items()}
        jobs.append((_parameter_grid, (out / "final_distance_vs_parameters.png", columns,
                                       distance)))
    for key, label in (("final_distance", "final distance to the ideal end [m]"),
                       ("rms_e_w_disturbance", "RMS e_w in the disturbance [rad/s]")):
        values = {c: figs[key] for c, figs in per_law.items()}
        jobs.append((_ecdf_figure, (out / f"{key}_ecdf.png", label, values)))
    ranked = {c: r["final_distance"] for c, r in (sensitivity or {}).items()
              if r.get("final_distance")}
    if ranked:
        jobs.append((_sensitivity_figure, (out / "sensitivity.png", ranked)))
    return jobs


def _ecdf_figure(path: Path, label: str, values: dict) -> None:
    """Draw the share of runs at or below each value, per controller, on a log x axis."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for c, v in values.items():
        v = np.sort(v[np.isfinite(v) & (v > 0)])
        if v.size:
            ax.step(v, np.arange(1, v.size + 1) / v.size, where="post", label=c)
    ax.set_xscale("log")
    ax.set_xlabel(label)
    ax.set_ylabel("share of runs at or below")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, which="both", lw=0.3)
    ax.set_title(label.split(" [")[0].capitalize() + ": distribution over the runs")
    ax.legend()
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.13, top=0.91)     # fixed margins:
    fig.savefig(path, dpi=100)                # fitting them to the labels costs 0.4 s
    plt.close(fig)


def _parameter_grid(path: Path, columns: dict, distance: dict) -> None:
    """Draw one panel per perturbed scalar (``{axis label: values}``), one log y axis."""
    plt = pyplot()
    from matplotlib.ticker import MaxNLocator, NullLocator
    cols = min(3, len(columns))
    nrows = math.ceil(len(columns) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(4.2 * cols, 2.6 * nrows + 0.9),
                             sharey=True, squeeze=False)
    axes[0, 0].set_yscale("log")           # the panels share the y axis: its scale and
    axes[0, 0].yaxis.set_minor_locator(NullLocator())    # ticks (decades suffice; a tick
    for ax, (label, x) in zip(axes.flat, columns.items()):           # costs ~1 ms)
        for c, d in distance.items():
            ax.plot(x, d, ".", ms=3, label=c)
        ax.set_xlabel(label, fontsize=9)
        ax.xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))  # narrow panels
        ax.grid(True, which="major", lw=0.3)
        ax.tick_params(labelsize=8)
    for ax in axes[:, 0]:
        ax.set_ylabel("final distance [m]", fontsize=9)
    for ax in axes.flat[len(columns):]:
        ax.set_visible(False)
    fig.legend(*axes.flat[0].get_legend_handles_labels(), loc="upper right",
               ncol=len(distance), fontsize=9, markerscale=3)
    fig.suptitle("Final distance against each perturbed parameter (all drawn at once)",
                 x=0.02, ha="left", fontsize=11)
    fig.subplots_adjust(left=0.07, right=0.98, bottom=0.55 / (2.6 * nrows + 0.9),
                        top=1.0 - 0.75 / (2.6 * nrows + 0.9), hspace=0.55, wspace=0.06)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _sensitivity_figure(path: Path, ranked: dict) -> None:
    """Draw each parameter's SRRC (or Sobol' ST) on the final distance, per controller."""
    plt = pyplot()
    sobol_indices = "st" in next(iter(ranked.values()))
    key = "st" if sobol_indices else "srrc"
    names = list(next(iter(ranked.values()))[key])
    fig, ax = plt.subplots(figsize=(7, 0.9 + 0.32 * len(names) * len(ranked)))
    h = 0.8 / len(ranked)
    for j, (c, r) in enumerate(ranked.items()):
        ax.barh(np.arange(len(names)) + j * h, [r[key].get(n, 0.0) for n in names],
                height=h, xerr=[r["st_conf"].get(n, 0.0) for n in names]
                if sobol_indices else None,
                label=c if sobol_indices else f"{c} (R^2 {r['r2']:.2f})")
    ax.set_yticks(np.arange(len(names)) + 0.4 - h / 2,
                  [study_analysis.readable_name(n) for n in names])
    ax.invert_yaxis()
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("Sobol' total-order index ST on the final distance (lines: 95 %)"
                  if sobol_indices else
                  "SRRC on the final distance (rank regression, -1 to 1)")
    ax.set_title("What moves the final distance most")
    ax.legend(fontsize=8)
    fig.subplots_adjust(left=0.3, right=0.97, bottom=0.6 / fig.get_figheight() + 0.02,
                        top=1.0 - 0.35 / fig.get_figheight())
    fig.savefig(path, dpi=100)
    plt.close(fig)
