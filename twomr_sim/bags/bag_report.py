"""``twomr report``: metrics and the paper's figures from recorded bags.

Pure of ROS (rosbags reads the bags): each bag becomes a run in profile time
(:func:`twomr_sim.bags.reader.read_run`), each run is compared with the ideal path
over the profile time it covered, from its first pose, and the report, figures
and one ``timeseries.csv`` per run are written into the output folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twomr_control.parameters.config import ConfigError

from ..analysis import metrics as run_metrics
from ..analysis.run_report import guides_from, write_report
from ..engine.simulator import ideal_path
from ..engine.timeseries import write_csv
from .bag_source import stored_scenario
from .reader import read_run


def safe_label(text: str) -> str:
    """Make a run label usable as one folder name inside the output folder.

    Labels can come from a bag (the recorded controller kind), so nothing in
    them may lead a write outside the output folder: only letters, digits,
    ``-``, ``_`` and ``.`` are kept, and no label is ``.`` or ``..``.
    """
    keep = "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in str(text))[:64]
    return keep if keep.strip(".") else "run"


def looked_for(info: dict) -> str:
    """Which topics a bag was searched for, and which it has (for a message)."""
    n = info["topics_looked_for"]
    return (f"looked for cmd_vel {n['cmd_vel']!r}, wheel_voltages {n['wheel_voltages']!r}, "
            f"controller state {n['state'].rstrip('/')}/...; the bag has "
            + ", ".join(info["topics_present"]))


#: A pose step counts as set (``~/set_pose``, ``~/reset_odometry``) beyond this many times
#: what the twist moves in the step, plus a floor [m] / [rad].
JUMP_FACTOR, JUMP_FLOOR_M, JUMP_FLOOR_RAD = 5.0, 0.01, 0.05
#: ... and beyond this many standard deviations of the steps' scatter [-].
JUMP_SIGMAS = 10.0


def pose_jumps(run) -> list:
    """Return the rows where the odometry's pose was set, not moved.

    A step the twist does not explain: beyond :data:`JUMP_FACTOR` times its
    motion, plus a floor and :data:`JUMP_SIGMAS` times the steps' own scatter (a
    robust estimate: pose noise makes every step jitter, and is no set).
    """
    t, x, y, th = run["t"], run["x"], run["y"], run["theta"]
    if len(t) < 3:
        return []
    dt = np.abs(np.diff(t))
    speed = np.nan_to_num(np.hypot(run["vx"][:-1], run["vy"][:-1]))
    step = np.nan_to_num(np.hypot(np.diff(x), np.diff(y)))
    turn = np.nan_to_num(np.abs(np.remainder(np.diff(th) + np.pi, 2 * np.pi) - np.pi))
    spin = np.abs(np.nan_to_num(run["w"][:-1]))

    def scatter(r):                      # 1.4826 MAD: a standard deviation, outliers aside
        return 1.4826 * float(np.median(np.abs(r - np.median(r))))
    moved = step > JUMP_FACTOR * speed * dt + JUMP_FLOOR_M + \
        JUMP_SIGMAS * scatter(step - speed * dt)
    turned = turn > JUMP_FACTOR * spin * dt + JUMP_FLOOR_RAD + \
        JUMP_SIGMAS * scatter(turn - spin * dt)
    return [int(i) + 1 for i in np.flatnonzero(moved | turned)]


def truth_metrics(run, scenario, t_a: float, t_b: float) -> dict | None:
    """Odometry error and control error from a run's ground-truth columns (or None).

    ``final_odometry_error`` / ``max_odometry_error``: distance [m] of the
    measured pose from the true one at the end and at worst;
    ``final_distance_to_ideal_end``: the true end's distance [m] from the
    ideal end integrated over ``[t_a, t_b]`` from the true first pose.
    Where the odometry's pose was set mid-run (:func:`pose_jumps`,
    ``pose_set_at`` [s]), the odometry is judged from the last such row on: how
    far it drifted from the truth since then, in its new frame.
    """
    ok = np.isfinite(run["x_true"])
    if not ok.any():
        return None
    jumps = pose_jumps(run)
    if jumps:
        k = jumps[-1]
        rot = float(run["theta"][k] - run["theta_true"][k])   # the new frame's heading offset
        c, s = np.cos(rot), np.sin(rot)
        dxt, dyt = run["x_true"] - run["x_true"][k], run["y_true"] - run["y_true"][k]
        ex = (run["x"] - run["x"][k]) - (c * dxt - s * dyt)
        ey = (run["y"] - run["y"][k]) - (s * dxt + c * dyt)
        since = ok & (np.arange(len(ok)) >= k)
        gap = np.hypot(ex[since], ey[since])
    else:
        gap = np.hypot(run["x"][ok] - run["x_true"][ok], run["y"][ok] - run["y_true"][ok])
    i0, i1 = np.flatnonzero(ok)[[0, -1]]
    end = ideal_path(scenario, t_b, t_a, (float(run["x_true"][i0]), float(run["y_true"][i0]),
                                          float(run["theta_true"][i0])))[2]
    return {"final_odometry_error": float(gap[-1]), "max_odometry_error": float(gap.max()),
            "final_distance_to_ideal_end": float(np.hypot(run["x_true"][i1] - end[0],
                                                          run["y_true"][i1] - end[1])),
            "pose_set_at": [float(run["t"][j]) for j in jumps]}


def until_reference_ends(run: dict) -> tuple:
    """``(run, rows cut)``: ``run`` without the odometry after its last reference sample.

    When a run is stopped mid-profile (``commission --driver --run-duration``,
    a Ctrl-C), the nodes stop and the base's odometry goes on a while: the
    ideal path of those rows would run on along the profile while no one
    commands the base, so the end error would grow with how long the
    shutdown took, not with how well the base tracked.  The run's end is
    therefore its last row with a reference (``vx_d``); a run without a
    reference column is kept whole.
    """
    have = np.flatnonzero(np.isfinite(run["vx_d"]))
    n = len(run["t"]) if not len(have) else int(have[-1]) + 1
    if n == len(run["t"]):
        return run, 0
    return {k: v[:n] for k, v in run.items()}, len(run["t"]) - n


def report_bags(bags, out, topics=None, labels=None, scenario=None) -> tuple:
    """Write the report of ``bags`` into ``out``; return ``(report.md path, metrics)``.

    ``labels`` name the runs (default: the recorded controller, else the
    folder name); ``scenario`` gives the ideal path (default: the one the
    first bag stored).  Raises :class:`twomr_sim.bags.bag_source.BagError`.
    """
    runs, metrics, sources, notes, loaded = {}, {}, {}, [], []
    stored = None
    for i, bag in enumerate(bags):
        run, info = read_run(bag, topics)
        try:
            stored = stored or stored_scenario(bag)
        except ConfigError as exc:
            notes.append(f"{bag}: its stored params are not usable ({exc})")
        if info["recovered"]:
            notes.append(f"{bag}: {info['storage']}")
        label = safe_label(labels[i] if labels else (info["controller"] or Path(bag).name))
        if label in runs:
            label = f"{label}-{i + 1}"
        run, cut = until_reference_ends(run)
        if cut:
            notes.append(f"{label}: the reference ends at {float(run['t'][-1]):.3f} s of "
                         f"profile time; the {cut} odometry rows after it (the nodes "
                         "stopping) are left out of the figures and the metrics")
        runs[label] = run
        loaded.append((label, bag, info))
    scenario = scenario or stored
    ideal = None
    if scenario is not None:
        ideal = ideal_path(scenario, max(float(r["t"][-1]) for r in runs.values()))
    else:
        notes.append("no scenario (params) in the bags and no --params: no ideal path")
    for label, bag, info in loaded:
        run = runs[label]
        # the ideal over the profile time this run covered, from where it was then
        t_a, t_b = max(float(run["t"][0]), 0.0), float(run["t"][-1])
        end = None if scenario is None else ideal_path(
            scenario, t_b, t_a, (float(run["x"][0]), float(run["y"][0]),
                                 float(run["theta"][0])))[2]
        metrics[label] = run_metrics.compute(run, end)
        metrics[label]["profile_time_covered"] = [t_a, t_b]
        if info["ground_truth"] and scenario is not None:
            truth = truth_metrics(run, scenario, t_a, t_b)
            if truth is not None and truth["pose_set_at"]:
                metrics[label]["ground_truth"] = truth
                at = ", ".join(f"{t:.3f}" for t in truth["pose_set_at"])
                notes.append(
                    f"{label}: the odometry's pose was set (set_pose, reset_odometry) at t = "
                    f"{at} s: from the last set on, the odometry drifted "
                    f"{100 * truth['final_odometry_error']:.2f} cm from the true motion (at "
                    f"most {100 * truth['max_odometry_error']:.2f} cm); its pose before and "
                    "after the set are in different frames, so its own distance from the "
                    "ideal end is no tracking figure: the true robot ends "
                    f"{100 * truth['final_distance_to_ideal_end']:.2f} cm from the ideal end")
            elif truth is not None:
                metrics[label]["ground_truth"] = truth
                notes.append(
                    f"{label}: ground truth in the bag: the odometry ends "
                    f"{100 * truth['final_odometry_error']:.2f} cm from the true pose (at most "
                    f"{100 * truth['max_odometry_error']:.2f} cm on the way); the true robot "
                    f"ends {100 * truth['final_distance_to_ideal_end']:.2f} cm from the ideal "
                    "end (control error), the odometry says "
                    f"{100 * float(np.hypot(run['x'][-1] - end[0], run['y'][-1] - end[1])):.2f}"
                    " cm")
        sources[label] = (f"bag {bag} ({info['rows']} steps over profile time "
                          f"[{t_a:.3f}, {t_b:.3f}] s; {info['source']}; "
                          f"{info['verified']})")
        missing = [c for c in ("vx_d", "e_vx", "sigma_vx", "u1")
                   if not np.isfinite(run[c]).any()]
        if missing:
            notes.append(f"{label}: no data for " + ", ".join(missing)
                         + "; the figures that need them are skipped (" + looked_for(info)
                         + ")")
            metrics[label]["missing_data"] = {"columns": missing, "topics": looked_for(info)}
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for label in runs:
        (out / label).mkdir(exist_ok=True)
        write_csv(runs[label], out / label / "timeseries.csv", closed_loop=True)
    report = write_report(runs, metrics, out, "twomr report from bags: " + ", ".join(runs),
                          (ideal[0], ideal[1]) if ideal else None, sources, notes,
                          guides=None if scenario is None else guides_from(scenario.controller))
    return report, metrics
