"""Shared fixtures.  DDS-using tests get LOCALHOST discovery and their own domain."""

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER_CONFIG = ROOT / "config" / "paper_uturn.yaml"

# No rclpy process started by the tests may talk beyond this machine.
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", "57")
if "PYTEST_XDIST_WORKER" in os.environ:      # each worker's own default (ros_helpers)
    from ros_helpers import worker_domains
    os.environ["ROS_DOMAIN_ID"] = str(worker_domains()[0])
# every process the session starts carries its pid, to find one left running
os.environ["TWOMR_TEST_SESSION"] = str(os.getpid())

_LEAKED = []


@pytest.fixture(autouse=True)
def _no_orphaned_processes(request):
    """Stop what a test left running without a parent, and say so at the end.

    A node orphaned by a killed bring-up once spun a core for the rest of the
    run, slowing every later test.  Reading /proc costs about a millisecond.
    """
    yield
    from ros_helpers import orphans_of_this_session, stop_processes
    left = orphans_of_this_session()
    if left:
        killed = stop_processes(list(left))
        _LEAKED.extend((request.node.nodeid, pid, args, pid in killed)
                       for pid, args in left.items())


def pytest_terminal_summary(terminalreporter):
    if _LEAKED:
        terminalreporter.section("processes left running by tests (stopped)")
        for test, pid, args, killed in _LEAKED:
            terminalreporter.line(f"{test}: pid {pid} {args[:160]}"
                                  + (" (needed SIGKILL)" if killed else ""))


@pytest.fixture(scope="session")
def paper_scenario():
    from twomr_control.parameters.config import load_scenario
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
