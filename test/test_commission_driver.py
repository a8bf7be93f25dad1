"""``twomr commission --driver``: the validation on a base, through its running driver.

plant_node in real time stands in for the driver of a real base (as in the
check-driver tests): the U-turn runs with the stock and the tuned settings,
each recorded and reported, and the summary says what each run measured.
"""

import json
import subprocess

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.bags.bag_report import until_reference_ends
from twomr_sim.bags.reader import read_run
from twomr_sim.commissioning.driver_runs import plan_runs, summary, summary_markdown, table
from twomr_sim.engine.simulator import ideal_path

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env, start_node, write_params


def test_the_runs_are_each_setting_with_each_law_stock_first():
    runs = plan_runs(["base.yaml"], "tuned.yaml", ["aismc", "pid"])
    assert [r.label for r in runs] == ["stock_aismc", "stock_pid", "tuned_aismc", "tuned_pid"]
    assert runs[0].params == ("base.yaml",) and runs[2].params == ("base.yaml", "tuned.yaml")


def test_the_summary_says_what_the_end_error_is_measured_against():
    runs = plan_runs([], "t.yaml", ["aismc"])
    metrics = {r.label: {"final_distance_to_ideal_end": 0.0123,
                         "final_distance_against": "the odometry pose (the run has no true "
                         "state)", "chattering_index": [3.0, 7.5, 2.0], "max_abs_voltage": 9.5,
                         "whole_run": {"rms_e_vx": 0.01, "rms_e_vy": 0.02, "rms_e_w": 0.03}}
               for r in runs}
    rows = summary(runs, metrics)
    assert rows["tuned_aismc"]["chattering_max"] == 7.5
    assert "| stock_aismc | stock | aismc | 1.23 | the odometry pose" in "\n".join(table(rows))
    assert "No ground truth was recorded" in summary_markdown(rows, "t.yaml", 50.0)


def _commission(tmp_path, *args, domain):
    return subprocess.run([str(BIN / "twomr"), "commission", *args], env=ros_env(domain),
                          capture_output=True, text=True, timeout=300)


def test_bad_input_is_refused_before_anything_runs(tmp_path):
    d = next_domain()
    r = _commission(tmp_path, "--driver", "--out", str(tmp_path / "o"), domain=d)
    assert r.returncode == 2 and "--tuned" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = _commission(tmp_path, "--simulate", "--tuned", str(PAPER_CONFIG), "--out",
                    str(tmp_path / "o"), domain=d)
    assert r.returncode == 2 and "--tuned is for --driver" in r.stderr, r.stderr
    r = _commission(tmp_path, "--simulate", "--between", "3", "--out", str(tmp_path / "o"),
                    domain=d)
    assert r.returncode == 2 and "--between is for --driver" in r.stderr, r.stderr
    r = _commission(tmp_path, "--driver", "--tuned", str(tmp_path / "none.yaml"), "--out",
                    str(tmp_path / "o"), domain=d)
    assert r.returncode == 2 and "none.yaml: no such file" in r.stderr, r.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.dds
def test_the_uturn_through_a_running_driver_with_stock_and_tuned_settings(tmp_path):
    """Two runs of 4 s through a real-time plant: both recorded and reported, the
    summary's rows measured against the ground truth the plant publishes, the tuned
    file read last for the tuned run, nothing left behind but the output."""
    d = next_domain()
    tuned = write_params(tmp_path / "tuned.yaml", {"controller_node": {"rho": "[6.0, 6.0, 10.0]"}})
    plant = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    out = tmp_path / "val"
    try:
        r = _commission(tmp_path, "--driver", "--params", str(PAPER_CONFIG), "--tuned",
                        str(tuned), "--controllers", "aismc", "--run-duration", "4",
                        "--between", "0", "--out", str(out), domain=d)
    finally:
        plant.stop()
    assert r.returncode == 0, r.stdout + r.stderr
    rows = json.loads((out / "summary.json").read_text())
    assert list(rows) == ["stock_aismc", "tuned_aismc"]
    for label, row in rows.items():
        assert (out / "bags" / label / "metadata.yaml").is_file()
        assert row["final_distance_against"] == "the true pose", row
        t_a, t_b = row["profile_time_covered"]
        assert t_b > 3.0, row
        # the row is the ground truth's pose at the last reference sample against the
        # ideal path up to it, from the true first pose: the odometry recorded while the
        # nodes stop (longer on a busy machine) is not part of the run's end
        run, cut = until_reference_ends(read_run(out / "bags" / label)[0])
        assert cut > 0 and t_b == pytest.approx(run["t"][-1]), (cut, t_b)
        ok = np.flatnonzero(np.isfinite(run["x_true"]))
        i0, i1 = ok[0], ok[-1]
        end = ideal_path(load_scenario(row["params"]), t_b, t_a,
                         (run["x_true"][i0], run["y_true"][i0], run["theta_true"][i0]))[2]
        assert row["final_distance"] == pytest.approx(
            np.hypot(run["x_true"][i1] - end[0], run["y_true"][i1] - end[1]), abs=1e-12)
        # how well it tracked depends on the load in real time: bounded only by the robot
        # having followed the path (the ideal end is 0.2 m out at 4 s)
        assert row["final_distance"] < 0.5 * np.hypot(end[0] - run["x_true"][i0],
                                                      end[1] - run["y_true"][i0]), row
    assert rows["tuned_aismc"]["params"][-1] == str(tuned)
    assert all(v is not None for v in rows["stock_aismc"]["rms_e_true"])   # ground truth
    assert (out / "report" / "report.md").is_file()
    md = (out / "summary.md").read_text()
    assert "| tuned_aismc | tuned | aismc |" in md and "No ground truth" not in md
    assert "stock_aismc" in r.stdout and f"wrote {out}" in r.stdout
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]
    assert not leftovers, leftovers
