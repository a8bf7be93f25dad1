"""Smoke test of the benchmark suite (bench/run_all.py --quick): every section runs.

Benchmarks are not tests: no wall time, rate or goal is asserted here, only
that each section ran, measured every case it lists and wrote both results
files.  The figures of a --quick run mean nothing (tiny sizes).
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from ros_helpers import next_domain

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_every_section_runs_at_a_tiny_size(tmp_path):
    # the domain is this test's alone: bring-up's look for another system can be short
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               ROS_DOMAIN_ID=str(next_domain()), TWOMR_FOREIGN_CHECK="0.5")
    out = tmp_path / "results"
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "run_all.py"), "--quick",
                        "--out", str(out)], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(out.with_suffix(".json").read_text())
    sections = res["sections"]
    assert set(sections) == {"sim", "mujoco", "sim_to_sim", "montecarlo", "latency",
                             "lockstep", "realtime", "recorder", "bags"}
    for name, sec in sections.items():
        assert sec["goals"] and all(isinstance(g["met"], bool) for g in sec["goals"]), name
        assert len(sec["table"]) >= 2, name
        assert "--quick" in sec["command"], name
    # the offline section compares twomr with both peers (installed by make venv)
    cases = [row[0] for row in sections["sim"]["table"][1:]]
    assert any(c.startswith("scipy") for c in cases) and any(
        c.startswith("python-control") for c in cases), cases
    # the errors against the fine-step reference are measured, and small even here
    assert all(r["error_m"] < 1e-4 for r in sections["sim"]["raw"])
    md = out.with_suffix(".md").read_text()
    for sec in sections.values():
        assert f"## {sec['title']}" in md
    # a quick run must not touch the repository's own results
    assert not (ROOT / "bench" / "montecarlo_quick.md").exists()
    # the MuJoCo plant beside the paper's, and the sim-to-sim rows on both plants
    assert [row[0] for row in sections["mujoco"]["table"][1:]] == ["paper", "mujoco"]
    assert [row[0] for row in sections["sim_to_sim"]["table"][1:]] == ["paper", "mujoco"]


def test_an_out_path_in_a_missing_folder_is_one_line_exit_2(tmp_path):
    """Checked before any section runs (it used to fail after all of them)."""
    r = subprocess.run([sys.executable, str(ROOT / "bench" / "run_all.py"), "--quick",
                        "--out", str(tmp_path / "missing" / "results")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "does not exist" in r.stderr and "[bench]" not in r.stdout
