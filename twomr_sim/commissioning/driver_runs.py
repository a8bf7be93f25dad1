"""The validation of ``twomr commission --driver``: the U-turn on a real base, stock and tuned.

Pure module (standard library only).  On a real base the comparison that
``commission --simulate`` makes over noise seeds is made once per setting and
law, through the base's driver, each run recorded: :func:`plan_runs` says
which runs, in which order, with which files and overrides;
:func:`summary` and :func:`summary_markdown` say what they measured, from the
metrics ``twomr report`` computes on the bags.  A real base has no ground
truth unless its driver publishes one (``ground_truth/odom``: a motion
capture system, say): the end error is then measured against the base's own
odometry, and the summary says so.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["SETTINGS", "DriverRun", "plan_runs", "summary", "summary_markdown", "table"]

#: The two settings compared, in the order they run.
SETTINGS = ("stock", "tuned")


class DriverRun(NamedTuple):
    """One U-turn through the driver."""

    label: str        # <setting>_<law>, also the bag's folder name
    setting: str      # stock or tuned
    law: str          # aismc, ismc or pid
    params: tuple     # the params files, in order (the tuned file last)


def plan_runs(files, tuned: str, laws) -> list:
    """Return the :class:`DriverRun` list: each setting (stock, tuned) with each law.

    ``files`` are the base's params files (its stock controller), ``tuned``
    the file ``twomr tune`` or ``commission --simulate`` wrote, read after
    them; every law runs with both settings, the stock ones first.
    """
    out = []
    for setting in SETTINGS:
        params = tuple(files) + ((tuned,) if setting == "tuned" else ())
        out += [DriverRun(f"{setting}_{law}", setting, law, params) for law in laws]
    return out


def summary(runs, metrics: dict) -> dict:
    """Return what each run measured, ``{label: {...}}``, from ``twomr report``'s ``metrics``.

    Per run: the end's distance from the ideal end [m] and what it was
    measured against, the largest wheel's chattering [V/s], the largest
    voltage [V], the RMS twist error over the whole run [m/s, m/s, rad/s]
    against the controller's estimate (``rms_e``: what the law saw) and, where
    the bag has ground truth, against the true twist (``rms_e_true``).
    """
    out = {}
    for r in runs:
        m = metrics[r.label]
        whole = m.get("whole_run", {})
        out[r.label] = {
            "setting": r.setting, "law": r.law, "params": list(r.params),
            "final_distance": m.get("final_distance_to_ideal_end"),
            "final_distance_against": m.get("final_distance_against"),
            "chattering_max": max(m["chattering_index"]) if m.get("chattering_index") else None,
            "max_abs_voltage": m.get("max_abs_voltage"),
            "rms_e": [whole.get(f"rms_e_{ch}") for ch in ("vx", "vy", "w")],
            "rms_e_true": [whole.get(f"rms_e_true_{ch}") for ch in ("vx", "vy", "w")],
            "profile_time_covered": m.get("profile_time_covered")}
    return out


def _cm(x) -> str:
    return "n/a" if x is None else f"{100 * x:.2f}"


def _num(x, fmt: str = ".1f") -> str:
    return "n/a" if x is None else format(x, fmt)


def table(rows: dict) -> list:
    """Return the summary as a Markdown table, one line per run."""
    lines = ["| run | settings | law | end from ideal end [cm] | measured against | "
             "chattering, largest wheel [V/s] | max abs voltage [V] | RMS error vx, vy [m/s], "
             "w [rad/s] against the estimate (against the true twist) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, s in rows.items():
        rms = ", ".join("n/a" if v is None else f"{v:.4f}" for v in s["rms_e"])
        if any(v is not None for v in s.get("rms_e_true", ())):
            rms += " (" + ", ".join("n/a" if v is None else f"{v:.4f}"
                                    for v in s["rms_e_true"]) + ")"
        lines.append(f"| {label} | {s['setting']} | {s['law']} | {_cm(s['final_distance'])} | "
                     f"{s['final_distance_against'] or 'n/a'} | "
                     f"{_num(s['chattering_max'])} | {_num(s['max_abs_voltage'], '.2f')} | "
                     f"{rms} |")
    return lines


def summary_markdown(rows: dict, label: str, duration: float) -> str:
    """Return ``summary.md`` of a driver validation: the table, what it measured, the files."""
    against = {s["final_distance_against"] for s in rows.values()}
    lines = [f"# twomr commission --driver: {label}", "",
             f"The U-turn ({duration:g} s each) through the base's driver, with the stock and "
             "with the tuned settings, one run each per law, in the table's order, each "
             "recorded (bags/) and reported (report/: every run overlaid).", "",
             *table(rows), ""]
    if any(a and "odometry" in a for a in against):
        lines += ["No ground truth was recorded (no ground_truth/odom): the end error is the "
                  "base's own odometry's, which a real base's wheel slip and encoder errors "
                  "do not show. A motion capture system publishing ground_truth/odom makes it "
                  "the true end error (twomr_msgs_docs/identification.md, \"Commissioning a "
                  "base\").", ""]
    lines += ["One run per row: a real base has one noise realisation per run, so a "
              "difference below the spread that commission --simulate reports over seeds "
              "is not a difference.", "",
              "Files: bags/<run>/ (each run's bag), report/ (twomr report of all of them), "
              "summary.json."]
    return "\n".join(lines) + "\n"
