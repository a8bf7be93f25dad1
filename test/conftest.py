"""Shared fixtures.  DDS-using tests get LOCALHOST discovery and their own domain."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_CONFIG = ROOT / "config" / "paper_uturn.yaml"

# No rclpy process started by the tests may talk beyond this machine.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "57")


@pytest.fixture(scope="session")
def paper_scenario():
    from twomr_control.config import load_scenario
    return load_scenario(PAPER_CONFIG)


@pytest.fixture(scope="session")
def paper_runs(paper_scenario):
    """AISMC, ISMC and PID runs of the paper's U-turn with their metrics."""
    from twomr_sim.analysis import metrics
    from twomr_sim.engine.simulator import ideal_path
    from twomr_sim.engine.simulator import simulate
    _, _, end = ideal_path(paper_scenario)
    out = {}
    for name in ("aismc", "ismc", "pid"):
        run = simulate(paper_scenario, name)
        out[name] = (run, metrics.compute(run, end, t_end=50.0))
    return out
