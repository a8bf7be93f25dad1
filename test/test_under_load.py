"""Guarantees that must hold on a busy machine, with the races forced on purpose.

Each test makes its race happen (resends at the shortest
``lockstep_resend_period``, the controller SIGSTOPped at seeded random
moments, CPU hogs on both cores) and asserts only what must hold whatever
the timing: equality with the offline run, a consistency ratio, exit
statuses.  No wall-clock threshold: how fast things run is bench/'s.
"""

import signal
import subprocess
import sys

import numpy as np
import pytest

from twomr_sim.bags.reader import read_run
from twomr_sim.engine.simulator import simulate
from twomr_sim.system.processes import NodeProcesses

from conftest import PAPER_CONFIG
from ros_helpers import (BIN, Pauser, child_processes, cpu_hog, next_domain, ros_env,
                         ros_node, stop_bringup, wait_for, wait_until_controlling)

TWOMR = str(BIN / "twomr")
RESEND = "plant_node.lockstep_resend_period:=0.01"       # the shortest the table allows


def _pid_of(bringup, node: str) -> int:
    assert wait_for(lambda: any(node in c for c in child_processes(bringup.pid).values()),
                    60.0), f"{node} never started"
    return next(p for p, c in child_processes(bringup.pid).items() if node in c)


def _lockstep_with_pauses(tmp_path, extra=(), hog=0, duration=3.0, seed=1,
                          params=(PAPER_CONFIG,)):
    """A recorded lockstep run whose controller is paused 8 times for 60 ms each.

    60 ms is six resend periods: every pause that falls on a step makes the
    plant publish that odometry again, and the controller answers each copy.
    ``params``: the params files, in order.  Returns ``(bag, log text, pauses made)``.
    """
    d = next_domain()
    bag, log = tmp_path / "bag", tmp_path / "bringup.log"
    files = [a for f in params for a in ("--params", str(f))]
    argv = [TWOMR, "bringup", "--lockstep", "--duration", str(duration), *files,
            "--record", str(bag), "-p", RESEND, *extra]
    with cpu_hog(hog), open(log, "w") as fh:
        b = subprocess.Popen(argv, env=ros_env(d), stdout=fh, stderr=subprocess.STDOUT)
        try:
            assert wait_until_controlling(log, b), log.read_text()[-3000:]
            pauser = Pauser(_pid_of(b, "controller_node"), count=8, pause=0.06, seed=seed,
                            gaps=(0.02, 0.15))
            pauser.start()
            pauser.join(60.0)
            rc = b.wait(600)
        finally:
            stop_bringup(b)
    text = log.read_text()
    assert rc == 0, text[-3000:]
    return bag, text, pauser.done


@pytest.mark.slow
def test_lockstep_with_forced_resends_and_a_hog_equals_offline(tmp_path, paper_scenario):
    """Resends at 10 ms, the controller paused at random, both cores busy: every step
    is the offline run's, and the stale answers were dropped, not applied."""
    bag, text, pauses = _lockstep_with_pauses(tmp_path, hog=2)
    assert pauses >= 1
    assert "publishing that odometry again" in text        # the race did happen ...
    assert "dropping a stale answer" in text               # ... and was answered
    dds, info = read_run(bag)                               # (pairing checked there)
    off = simulate(paper_scenario, "aismc", duration=3.0)
    assert dds["t"].size == off["t"].size == 601
    for col in ("x", "y", "theta"):
        assert np.max(np.abs(dds[col] - off[col])) <= 1e-9, col
    for col in ("u1", "u2", "u3"):
        assert np.max(np.abs(dds[col][:-1] - off[col][:-1])) <= 1e-9, col
    assert "applied_voltages" in info["source"]


@pytest.mark.slow
def test_unstamped_answers_under_resends_are_refused_by_the_bag_tools(tmp_path):
    """The old pairing (first unstamped answer after each odometry) misapplies a resend's
    answer to the next step; the plant's applied_voltages show it, and rerun, report and
    identify refuse the bag with exit 1 naming the step.  Ctrl-C stops replay with 130."""
    bag, text, pauses = _lockstep_with_pauses(
        tmp_path, extra=("-p", "plant_node.lockstep_answers:=unstamped"), seed=2)
    assert pauses >= 1 and "publishing that odometry again" in text
    env = ros_env(next_domain())
    for argv in ([TWOMR, "rerun", str(bag)],
                 [TWOMR, "report", str(bag), "--out", str(tmp_path / "report")],
                 [TWOMR, "identify", str(bag), "--mass", "10", "--out",
                  str(tmp_path / "id.yaml")]):
        r = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
        assert r.returncode == 1, (argv[1], r.stdout, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and "do not pair one-to-one: step t = " in lines[0], r.stderr
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "report").exists() and not (tmp_path / "id.yaml").exists()
    # Ctrl-C mid-replay: 130, once the replay has stopped publishing
    d = next_domain()
    with ros_node(d) as (node, spin):
        p = subprocess.Popen([TWOMR, "replay", str(bag), "--rate", "0.05", "--wait", "0"],
                             env=ros_env(d), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
        try:
            assert spin(60.0, until=lambda: node.count_publishers("/odom") > 0)
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=60)
        finally:
            if p.poll() is None:
                p.kill()
    assert p.returncode == 130, out + err
    assert "stopped by SIGINT" in out and "Traceback" not in err


def _path_consistency(run) -> float:
    """Distance between the end pose and the twist integrated over the stamps, per metre."""
    t, th = run["t"], run["theta"]
    vx = run["vx"] * np.cos(th) - run["vy"] * np.sin(th)
    vy = run["vx"] * np.sin(th) + run["vy"] * np.cos(th)
    dt = np.diff(t)
    x = run["x"][0] + np.sum(0.5 * dt * (vx[1:] + vx[:-1]))
    y = run["y"][0] + np.sum(0.5 * dt * (vy[1:] + vy[:-1]))
    path = np.sum(np.hypot(np.diff(run["x"]), np.diff(run["y"])))
    return float(np.hypot(x - run["x"][-1], y - run["y"][-1]) / path)


@pytest.mark.slow
def test_real_time_under_a_hog_keeps_pose_and_twist_consistent(tmp_path):
    """Both cores busy: however late the plant's ticks, the pose it publishes and its
    own twist integrated over its own stamps agree within 2 % of the path."""
    d = next_domain()
    bag, log = tmp_path / "bag", tmp_path / "bringup.log"
    with cpu_hog(3), open(log, "w") as fh:
        r = subprocess.run([TWOMR, "bringup", "--duration", "12", "--params",
                            str(PAPER_CONFIG), "--record", str(bag)], env=ros_env(d),
                           stdout=fh, stderr=subprocess.STDOUT, timeout=600)
    assert r.returncode == 0, log.read_text()[-3000:]
    run, _ = read_run(bag)
    assert run["t"][-1] > 10.0 and np.hypot(run["x"][-1], run["y"][-1]) > 0.2
    assert np.all(np.diff(run["t"]) > 0)
    ratio = _path_consistency(run)
    print(f"real time beside 3 busy loops: end pose and integrated twist {ratio:.2%} "
          "of the path apart")
    assert ratio <= 0.02


def test_a_node_that_fails_as_the_run_stops_is_a_failure(tmp_path):
    """After the stop, a node that exited non-zero (crashed as the run ended, or needed
    SIGTERM) is a death; one that stopped cleanly on SIGINT is not."""
    def script(status, name):
        ready = tmp_path / name
        return ("import pathlib, signal, sys, time\n"
                f"signal.signal(signal.SIGINT, lambda *a: sys.exit({status}))\n"
                f"pathlib.Path({str(ready)!r}).touch()\ntime.sleep(60)")
    procs = NodeProcesses({}, quiet=True)
    procs.start({"plant_node": [sys.executable, "-c", script(0, "plant")],
                 "controller_node": [sys.executable, "-c", script(3, "controller")]})
    # both have set their handlers
    assert wait_for(lambda: (tmp_path / "plant").exists() and
                    (tmp_path / "controller").exists(), 120.0)
    assert procs.deaths() == []
    procs.stop()
    assert procs.deaths(failed_only=True) == ["controller_node exited with status 3"]
    assert len(procs.deaths()) == 2
