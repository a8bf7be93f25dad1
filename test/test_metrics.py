"""Metrics on incomplete rows: a NaN never poisons a window (hand-computed values)."""

import math

import numpy as np
import pytest

from twomr_sim.analysis import metrics
from twomr_sim.engine.timeseries import COLUMNS


def _run(n=5, dt=0.5):
    """Rows at t = 0, 0.5, ... with e_vx = 0.1 k, u1 = k (k = row), others 0."""
    run = {c: np.zeros(n) for c in COLUMNS}
    run["t"] = np.arange(n) * dt
    run["e_vx"] = 0.1 * np.arange(n)
    run["u1"] = np.arange(n, dtype=float)
    for c in ("a_hat_vx", "a_hat_vy", "a_hat_w"):
        run[c][:] = math.nan
    return run


def test_a_last_row_without_answer_leaves_every_figure_defined():
    run = _run()
    for c in metrics.CONTROL_COLUMNS + ("sigma_vx", "sigma_vy", "sigma_w"):
        run[c][-1] = math.nan                       # odometry recorded, answer not
    m = metrics.compute(run)
    assert m["rows"] == 5 and m["incomplete_rows"] == 1
    w = m["whole_run"]
    # rows 0..3 count: e_vx = 0, .1, .2, .3 -> RMS sqrt((0 + .01 + .04 + .09) / 4)
    assert w["rms_e_vx"] == pytest.approx(math.sqrt(0.14 / 4))
    assert w["max_e_vx"] == pytest.approx(0.3)
    # IAE: each row stands for 0.5 s: 0.5 (0 + .1 + .2 + .3) = 0.3
    assert w["iae_vx"] == pytest.approx(0.3)
    assert w["max_sigma_vx"] == 0.0
    # u1 = 0, 1, 2, 3 over [0, 1.5] s: total variation 3 / 1.5 s = 2 V/s
    assert m["chattering_index"][0] == pytest.approx(2.0)
    assert m["max_abs_voltage"] == 3.0
    # energy: sum u^2 dt over finite rows with t < t_end = 2.0: (0 + 1 + 4 + 9) 0.5 = 7
    assert m["control_energy"][0] == pytest.approx(7.0)


def test_a_lost_answer_in_the_middle_is_skipped_not_a_jump():
    run = _run()
    run["u1"][2] = math.nan
    # u1 = 0, 1, -, 3 on t < t_end = 2: |1 - 0| + |3 - 1| = 3 over [0, 1.5] s
    assert metrics.chattering_index(run, t_end=2.0)[0] == pytest.approx(
        (1 + 2) / 1.5)
    assert metrics.compute(run)["incomplete_rows"] == 1


def test_a_window_without_rows_is_none_and_a_window_with_rows_is_not():
    run = _run()
    run["e_vx"][-1] = math.nan
    m = metrics.compute(run, windows={"data": (0.0, 3.0), "empty": (10.0, 20.0)})
    assert m["windows"]["data"]["rms_e_vx"] is not None
    assert m["windows"]["empty"]["rms_e_vx"] is None
    assert m["windows"]["empty"]["samples"] == 0


def test_the_final_distance_is_the_true_poses_and_says_so():
    """A run with the true state (a simulation) ends where the robot is, not where its
    noisy odometry says; the errors name the controller's estimate and the true twist."""
    from pathlib import Path
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.engine.simulator import ideal_path, simulate
    paper = Path(__file__).resolve().parents[1] / "config" / "paper_uturn.yaml"
    noise = {"odom_pose_noise_std": [0.02, 0.02, 0.0],
             "odom_twist_noise_std": [0.002, 0.002, 0.02]}
    sc = load_scenario(paper, overrides={"plant_node": noise,
                                         "trajectory_node": {"duration": 10.0}})
    run = simulate(sc, "aismc")
    end = ideal_path(sc)[2]
    m = metrics.compute(run, ideal_end=end)
    true = math.hypot(run["x_true"][-1] - end[0], run["y_true"][-1] - end[1])
    odom = math.hypot(run["x"][-1] - end[0], run["y"][-1] - end[1])
    assert m["final_distance_to_ideal_end"] == true and m["final_distance_against"] == \
        "the true pose" and abs(odom - true) > 1e-3          # 2 cm of pose noise apart
    assert m["final_true_pose"]["x"] == run["x_true"][-1]
    w = m["whole_run"]
    assert 0.0 < w["rms_e_true_vx"] < w["rms_e_vx"]    # the estimate's error holds the noise
    assert "true twist" in m["errors_against"]
    bare = {k: v for k, v in run.items() if not k.endswith("_true")}   # no ground truth
    m = metrics.compute(bare, ideal_end=end)
    assert m["final_distance_to_ideal_end"] == odom and "odometry" in \
        m["final_distance_against"] and "rms_e_true_vx" not in m["whole_run"]
