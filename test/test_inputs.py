"""Every input answered: bad arguments to every command exit 2 with one line, nothing written.

A table of odd but plausible inputs (NaN, inf, negative, huge, empty,
missing, unwritable, not UTF-8, the wrong kind of file) per command.  Each
case runs the command line in-process (``twomr_sim.cli.main``): an uncaught
exception (a traceback) fails the test as it is, the exit status must be 2,
stderr one line naming the bad value, and the folder the command was run in
must hold the same files afterwards.  None of these cases starts a node.
"""

import math
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings, strategies as st

from twomr_control.parameters.config import load_scenario
from twomr_sim.analysis import claims, metrics
from twomr_sim.bags.pairing import check_pairing, reference_rows, voltage_rows
from twomr_sim.cli import main
from twomr_sim.cli.outputs import MARKER, staged_folder

from conftest import PAPER_CONFIG


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*")}


@pytest.fixture
def workdir(tmp_path, monkeypatch):
    """A folder with a few input files, made the current directory."""
    (tmp_path / "latin1.yaml").write_bytes(
        b"plant_node:\n  ros__parameters:\n    mass: 9.5 # \xe9\n")
    (tmp_path / "latin1.csv").write_bytes(b"t,u1,u2,u3\n0,0,0,0 \xe9\n")
    (tmp_path / "volts100.csv").write_text("t,u1,u2,u3\n0,100,0,0\n1,0,0,0\n")
    (tmp_path / "a_file").write_text("not a folder\n")
    (tmp_path / "bag").mkdir()                   # exists; never read (checks come first)
    monkeypatch.chdir(tmp_path)
    return tmp_path


SIM = ["sim", "--duration", "0.2"]
#: (argv, fragments the one stderr line must hold)
CASES = [
    (SIM + ["--out", "o", "--duration", "nan"], ["--duration", "'nan' is not finite"]),
    (SIM + ["--out", "o", "--duration", "inf"], ["--duration", "'inf' is not finite"]),
    (SIM + ["--out", "o", "--duration", "-1"], ["--duration", "-1 is out of range"]),
    (["sim", "--out", "o", "--duration", "1e9"], ["duration 1e+09 s", "at most 2,000,000"]),
    (SIM + ["--out", ""], ["--out", "an empty path"]),
    (SIM + ["--out", "a_file"], ["--out a_file", "not a folder"]),
    (SIM + ["--out", "a_file/sub"], ["--out a_file/sub", "is a file"]),
    (SIM + ["--out", "o", "--params", "latin1.yaml"], ["latin1.yaml:3", "not a text (UTF-8)"]),
    (SIM + ["--out", "o", "--params", "nope.yaml"], ["nope.yaml", "cannot read"]),
    (SIM + ["--out", "o", "--controllers", "aismc,lqr"], ["unknown controller 'lqr'"]),
    (SIM + ["--out", "o", "--controllers", ""], ["--controllers ''", "expected a comma"]),
    (SIM + ["--out", "o", "-p", "plant_node.mass:=.nan"], ["plant_node.mass = nan"]),
    (SIM + ["--out", "o", "--open-loop", "latin1.csv"], ["latin1.csv:2", "not a text"]),
    (SIM + ["--out", "o", "--open-loop", "volts100.csv"], ["100 V", "voltage_limit (24 V)"]),
    (["montecarlo", "--out", "o", "--seed", "-1"], ["--seed", "-1 is out of range"]),
    (["montecarlo", "--out", "o", "--runs", "nan"], ["--runs", "'nan' is not an integer"]),
    (["montecarlo", "--out", "o", "--workers", "0"], ["--workers", "0 is out of range"]),
    (["rerun", "bag", "--tolerance", "nan"], ["--tolerance", "'nan' is not finite"]),
    (["rerun", "bag", "--tolerance", "-1"], ["--tolerance", "-1 is out of range"]),
    (["rerun", "missing_bag"], ["missing_bag: no such bag"]),
    (["replay", "bag", "--start", "3", "--end", "1"], ["--start 3 --end 1", "end after"]),
    (["replay", "bag", "--rate", "0"], ["--rate", "0 is out of range"]),
    (["identify", "bag", "--mass", "9.5", "--out", "i.yaml", "--window", "inf"],
     ["--window", "'inf' is not finite"]),
    (["identify", "bag", "--mass", "inf", "--out", "i.yaml"], ["--mass", "not finite"]),
    (["identify", "bag", "--mass", "0", "--out", "i.yaml"], ["--mass", "0 is out of range"]),
    (["identify", "bag", "--mass", "9.5", "--out", "i.txt"], ["i.txt", ".yaml"]),
    (["identify", "bag", "--mass", "9.5", "--out", "i.yaml", "--holdout", "0.9"],
     ["--holdout", "0.9 is out of range"]),
    (["report", "missing_bag", "--out", "o"], ["missing_bag: no such bag"]),
    (["report", "bag", "bag", "--out", "o", "--labels", "a"], ["--labels names 1 runs"]),
    (["bringup", "--namespace", "bad name"], ["--namespace", "not a ROS namespace"]),
    (["bringup", "--namespace", "/9lives"], ["--namespace", "not a ROS namespace"]),
    (["bringup", "--duration", "inf"], ["--duration", "not finite"]),
    (["bringup", "--stall-timeout", "0"], ["--stall-timeout", "0 is out of range"]),
    (["bringup", "--controllers", "aismc,ismc"], ["runs one controller"]),
    (["excite", "--record", "e", "--duration", "3"], ["--duration", "3 is out of range"]),
    (["excite", "--record", "e", "--wheel-speed", "0"], ["--wheel-speed", "0 is out of range"]),
    (["excite", "--record", "e", "--max-distance", "0.2"],
     ["goes 0.", "from its start, over --max-distance 0.2 m", "lower --wheel-speed"]),
    (["excite", "--record", "e", "-p", "trajectory_node.excitation_amplitude:=[0.0,0.0,0.0]"],
     ["excitation of zero amplitude"]),
    (["demo", "--controllers", "aismc,bogus", "--out", "d"], ["unknown controller 'bogus'"]),
    (["check-driver", "--volts", "nan"], ["--volts", "not finite"]),
    (["check-driver", "--volts", "30"], ["--volts 30.0", "voltage_limit"]),
]


@pytest.mark.parametrize("argv,fragments", CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(workdir, capsys, argv, fragments):
    before = _tree(workdir)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1, err
    for f in fragments:
        assert f in err, err
    assert _tree(workdir) == before


def test_an_existing_out_is_refused_and_replaced_only_with_force(workdir, capsys):
    args = ["sim", "--params", str(PAPER_CONFIG), "--duration", "0.2", "--out", "run"]
    assert main(args) == 0
    (workdir / "run" / "old_plot.png").write_text("from a previous study")
    assert main(args) == 2 and "exists; choose a new one, or --force" in capsys.readouterr().err
    assert main(args + ["--force"]) == 0
    assert not (workdir / "run" / "old_plot.png").exists()     # only the new results
    assert (workdir / "run" / "timeseries.csv").is_file()
    (workdir / "mine").mkdir()
    (workdir / "mine" / "thesis.tex").write_text("not ours")
    assert main(args[:-1] + ["mine", "--force"]) == 2
    assert "not a twomr output folder" in capsys.readouterr().err
    assert (workdir / "mine" / "thesis.tex").is_file()


def test_a_failed_write_leaves_neither_a_half_folder_nor_a_temporary_one(workdir):
    out = workdir / "study"
    with pytest.raises(RuntimeError):
        with staged_folder(out) as tmp:
            (tmp / "runs.csv").write_text("half")
            raise RuntimeError("disk full")
    assert not out.exists()
    assert [p.name for p in workdir.iterdir() if p.name.startswith(".study")] == []
    with staged_folder(out) as tmp:
        (tmp / "runs.csv").write_text("whole")
    assert (out / "runs.csv").read_text() == "whole" and (out / MARKER).is_file()


def test_several_params_files_merge_in_order_as_ros_does(tmp_path, capsys):
    """The identified-file workflow: the robot's file, then what identify wrote."""
    robot = tmp_path / "robot.yaml"
    robot.write_text(yaml.safe_dump({
        "plant_node": {"ros__parameters": {"mass": 12.0, "alpha": 1.1}},
        "controller_node": {"ros__parameters": {"controller": "pid"}}}))
    ident = tmp_path / "identified.yaml"
    ident.write_text(yaml.safe_dump({
        "plant_node": {"ros__parameters": {"alpha": 1.3}},
        "controller_node": {"ros__parameters": {"nominal_alpha": 1.3, "nominal_mass": 12.0}}}))
    sc = load_scenario([PAPER_CONFIG, robot, ident])
    assert sc.plant["mass"] == 12.0 and sc.plant["alpha"] == 1.3     # later file wins
    assert sc.controller["nominal_alpha"] == 1.3 and sc.controller["controller"] == "pid"
    assert sc.plant["r_o"] == load_scenario(PAPER_CONFIG).plant["r_o"]
    out = tmp_path / "sim"
    assert main(["sim", "--params", str(PAPER_CONFIG), "--params", str(robot), "--params",
                 str(ident), "--duration", "0.2", "--out", str(out)]) == 0
    assert "pid: final distance" in capsys.readouterr().out     # the robot file's controller
    from twomr_sim.system.plan import node_commands, plan
    argv = node_commands(plan([robot, ident]))["plant_node"]
    assert argv[argv.index("--params-file") + 1] == str(robot)
    assert argv.count("--params-file") == 2 and argv[-1] == str(ident)


def test_config_is_a_hidden_alias_of_params(tmp_path, capsys):
    out = tmp_path / "a"
    assert main(["sim", "--config", str(PAPER_CONFIG), "--duration", "0.2", "--out",
                 str(out)]) == 0
    assert main(["sim", "--help"]) == 0
    text = capsys.readouterr().out
    assert "--params" in text and "--config" not in text and "--compare" not in text


def test_a_short_run_reports_claims_it_cannot_judge_as_not_covered(tmp_path):
    """5 s covers the friction window's start but not the disturbance: no TypeError, no
    verdict on a window the run never reached, and the report is written."""
    out = tmp_path / "short"
    assert main(["sim", "--params", str(PAPER_CONFIG), "--controllers", "aismc,ismc",
                 "--duration", "5", "--out", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "not covered: the run does not span [15, 25) s" in text
    assert "not covered: the run does not span [2, 15) s" in text


def test_a_window_with_one_sample_is_not_judged():
    t = np.arange(0.0, 20.0 + 1e-9, 0.005)
    run = {c: np.zeros_like(t) for c in ("x", "y", "theta", "u1", "u2", "u3")}
    run["t"] = t
    for ch in ("vx", "vy", "w"):
        run["e_" + ch] = np.full_like(t, 0.01)
        run["sigma_" + ch] = np.full_like(t, 0.01)
        run["a_hat_" + ch] = np.ones_like(t)
    m = metrics.compute(run, (0.0, 0.0, 0.0))
    assert m["windows"]["late_disturbance"]["samples"] == 1         # t = 20 s only
    assert not m["windows"]["late_disturbance"]["covered"]
    verdicts = {c.name: c for c in claims.evaluate(m, m)}
    assert verdicts["3"].holds is None and "not covered" in verdicts["3"].verdict
    sparse = dict(m["windows"]["friction"], samples=3)
    assert "too few samples: 3" in claims._unjudged([sparse])


def test_max_voltage_leaves_out_the_answer_to_the_final_state():
    t = np.arange(0.0, 1.0 + 1e-9, 0.005)
    run = {c: np.zeros_like(t) for c in ("x", "y", "theta", "e_vx", "e_vy", "e_w", "sigma_vx",
                                         "sigma_vy", "sigma_w", "a_hat_vx", "a_hat_vy",
                                         "a_hat_w", "u1", "u2", "u3")}
    run["t"] = t
    run["u1"][:] = 2.0
    run["u1"][-1] = 22.0                  # computed from the last odometry, never applied
    assert metrics.compute(run)["max_abs_voltage"] == 2.0


def test_the_pairing_rule_on_a_hand_made_sequence():
    """odom at 0, 10, 20, 30; answers at 11 (late), 12 (second), none for 20, 31."""
    odom = [0, 10, 20, 30]
    idx, answers = voltage_rows(odom, [3, 11, 12, 31])
    assert list(idx) == [0, 2, 2, 3]
    assert list(answers) == [True, True, False, True]
    idx, answers = voltage_rows(odom, [])
    assert list(idx) == [-1, -1, -1, -1] and not answers.any()
    assert list(reference_rows(odom, [5, 10, 25])) == [-1, 1, 1, 2]


def test_pairing_rules():
    """One step, one answer; applied = the answer stamped with the step; never a step
    without one; no resend where voltages carry no stamps.  Lockstep bags only."""
    ms = 1_000_000
    odom = [0, 5 * ms, 10 * ms, 15 * ms]
    u = np.array([[1.0, 1, 1], [2, 2, 2], [3, 3, 3], [4, 4, 4]])
    answers = (np.array(odom), u)
    applied = (np.array(odom[:3]), u[:3])
    assert check_pairing(odom, answers, applied, lockstep=True) is None
    # a resend: odometry 5 twice, its answer twice (the same), still one-to-one
    resends = [0, 5 * ms, 5 * ms, 10 * ms, 15 * ms]
    resent = (np.array(resends), u[[0, 1, 1, 2, 3]])
    assert check_pairing(resends, resent, applied, lockstep=True) is None
    # the old plant: after the resend, the duplicate answer stepped the next period
    shifted = (np.array(odom[:3]), u[[0, 1, 1]])
    why = check_pairing(resends, resent, shifted, lockstep=True)
    assert why.startswith("step t = 0.010 s: the plant applied [2, 2, 2] V, but the "
                          "answer stamped with that step was [3, 3, 3] V"), why
    # two different answers stamped with one step
    two = (np.array([0, 5 * ms, 5 * ms]), np.array([[1.0, 1, 1], [2, 2, 2], [9, 9, 9]]))
    assert "two different answers" in check_pairing(odom, two, None, lockstep=True)
    # a step whose answer the bag lacks (the recording ended, or lost it): not judged
    orphan = (np.array([0, 5 * ms, 7 * ms]), np.array([[1.0, 1, 1], [2, 2, 2], [0, 0, 0]]))
    assert check_pairing(odom, answers, orphan, lockstep=True) is None
    # unstamped voltages: fine without resends, refused with one
    assert check_pairing(odom, None, None, lockstep=True) is None
    assert "carry no stamps" in check_pairing(resends, None, None, lockstep=True)
    # real time is never held to one-to-one
    assert check_pairing(resends, None, shifted, lockstep=False) is None


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(0, 100, allow_nan=False), min_size=1, max_size=20),
       st.lists(st.floats(0, 100, allow_nan=False), max_size=20))
def test_the_paired_voltage_is_the_last_before_the_next_odometry(odom, volts):
    odom, volts = sorted(set(odom)), sorted(volts)
    idx, answers = voltage_rows(odom, volts)
    for k, i in enumerate(idx):
        nxt = odom[k + 1] if k + 1 < len(odom) else math.inf
        before = [j for j, v in enumerate(volts) if v < nxt]
        assert i == (before[-1] if before else -1)
        assert answers[k] == (i >= 0 and volts[i] >= odom[k])


@settings(max_examples=40, deadline=None)
@given(st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8)))
def test_any_duration_text_is_accepted_or_refused_in_one_line(tmp_path_factory, value):
    """Property: ``--duration X`` never raises; a refusal is one line with status 2."""
    from twomr_sim.cli.common import Parser, positive
    p = Parser(prog="twomr sim")
    p.add_argument("--duration", type=positive("s"))
    text = str(value)
    try:
        ns = p.parse_args(["--duration", text])
    except SystemExit as exc:
        assert exc.code == 2
        return
    assert math.isfinite(ns.duration) and ns.duration > 0


def test_an_unwritable_out_is_refused_before_any_work(workdir, capsys):
    """The probe is a real write (access() says yes to root everywhere)."""
    if os.geteuid() == 0:
        target = "/proc/twomr-out"               # not writable, even for root
    else:
        (workdir / "ro").mkdir(mode=0o500)
        target = "ro/out"
    assert main(["sim", "--duration", "0.2", "--out", target]) == 2
    err = capsys.readouterr().err
    assert "cannot write in" in err and len(err.strip().splitlines()) == 1


def test_a_storage_error_in_the_middle_of_a_bag_becomes_one_bag_error(tmp_path):
    """rosbags raises ReaderError (or struct / overflow errors) on a record it cannot
    read mid-bag; every reader of BagSource.messages (replay included) gets a BagError."""
    from twomr_sim.bags.bag_source import BagError, BagSource

    class Conn:
        topic, msgtype = "/odom", "nav_msgs/msg/Odometry"

    def records():
        yield Conn, 1, b"\x00"
        raise OverflowError("cannot fit 'int' into an index-sized integer")
    src = BagSource.__new__(BagSource)
    src.path = tmp_path / "bag"
    it = src._checked(records())
    assert next(it)[0] == "/odom"
    with pytest.raises(BagError, match=r"bag: unreadable data after 1 messages .*index-sized"):
        next(it)


@pytest.mark.dds
@pytest.mark.parametrize("argv", [["excite", "--duration", "10"], ["bringup", "--driver"]])
def test_a_run_against_a_real_base_with_no_driver_exits_2_at_once(tmp_path, argv):
    """No driver publishes odom: one line, exit 2 (as check-driver), and no bag left."""
    import subprocess
    from ros_helpers import BIN, next_domain, ros_env
    bag = tmp_path / "bag"
    r = subprocess.run([str(BIN / "twomr"), *argv, "--record", str(bag)], capture_output=True,
                       text=True, timeout=120, env=ros_env(next_domain()))
    assert r.returncode == 2, r.stderr
    assert "no driver: nothing publishes /odom" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not bag.exists()


@pytest.mark.dds
@pytest.mark.slow
def test_bringup_driver_records_the_base_it_drives(tmp_path):
    """The driver contract's recipe: a driver up (here plant_node in real time), then
    twomr bringup --driver --record: trajectory and controller only, the driver's odometry
    and the controller's answers in one bag that twomr report reads."""
    import subprocess
    from ros_helpers import BIN, next_domain, ros_env, start_node
    from twomr_sim.bags.reader import read_run
    d = next_domain()
    driver = start_node("plant_node", d, tmp_path, params=PAPER_CONFIG)
    try:
        bag = tmp_path / "bag"
        r = subprocess.run([str(BIN / "twomr"), "bringup", "--driver", "--duration", "3",
                            "--record", str(bag)], capture_output=True, text=True,
                           timeout=180, env=ros_env(d))
        assert r.returncode == 0, r.stderr[-3000:]
        assert driver.alive(), driver.log()[-2000:]
    finally:
        driver.stop()
    run, info = read_run(bag)
    assert info["rows"] > 100 and info["controller"] == "aismc"
    # driven, as recorded: the controller's voltages and the base moving forward. How far
    # it got in 3 s is the machine's (0.14 m offline; 2 cm in a CI run whose CPUs were
    # busy, where the plant's dead-man cut the late answers), not the recording's
    u = np.abs(np.column_stack([run["u1"], run["u2"], run["u3"]]))
    assert np.isfinite(run["u1"]).sum() > 100 and np.nanmax(u) > 0.5
    assert run["x"][-1] > 0.005


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_ctrl_c_during_a_study_exits_130_in_one_line_and_writes_nothing(tmp_path, engine):
    """Ctrl-C reaches the whole process group, pool workers included (numpy) or the
    kernel's threads (numba), and the figure workers: no traceback from any of them,
    status 130, no --out folder (nor its temporary), and no process left."""
    import signal
    import subprocess
    import time
    from ros_helpers import BIN, wait_for
    from twomr_sim.engine import batch_jit
    if engine == "numba" and not batch_jit.available():
        pytest.skip("numba is not installed")
    out = tmp_path / "mc"
    log = tmp_path / "mc.log"
    with open(log, "w") as fh:
        p = subprocess.Popen([str(BIN / "twomr"), "montecarlo", "--runs",
                              "400" if engine == "numpy" else "3000", "--workers",
                              "2", "--engine", engine, "--out", str(out)], stdout=fh,
                             stderr=subprocess.STDOUT, start_new_session=True)
    try:
        from ros_helpers import child_processes
        if engine == "numpy":     # the pool is up once the command has its two worker
            # children beside the two figure workers (plotting.FigureWorkers)
            assert wait_for(lambda: len(child_processes(p.pid)) >= 4 or p.poll() is not None,
                            120.0)
        else:                     # the kernel is loaded and running (3 x 3000 runs: > 20 s)
            time.sleep(5.0)
        assert p.poll() is None, log.read_text()
        time.sleep(1.0)
        os.killpg(p.pid, signal.SIGINT)
        assert p.wait(60) == 130, log.read_text()
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    text = log.read_text()
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    lines = [t for t in text.strip().splitlines()       # progress lines aside
             if not (t.startswith("montecarlo: ") and t.endswith(")"))]
    assert len(lines) == 1 and "interrupted" in lines[0], text
    assert list(tmp_path.glob("*mc*")) == [log]
    from ros_helpers import orphans_of_this_session     # the workers went with the command
    assert wait_for(lambda: not orphans_of_this_session(), 10.0), orphans_of_this_session()


def test_an_unreachable_dask_scheduler_is_one_line_exit_1(tmp_path, capsys):
    pytest.importorskip("dask.distributed")
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "2", "--controllers", "pid", "--dask",
                 "tcp://127.0.0.1:1", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "--dask tcp://127.0.0.1:1: cannot reach the scheduler" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_timeseries_csv_is_what_csv_writer_writes_and_reads_back_exactly(tmp_path):
    """write_csv formats by blocks of columns; the text is csv.writer's, cell for cell."""
    import csv

    from twomr_sim.engine.timeseries import COLUMNS, read_csv, write_csv
    rng = np.random.default_rng(4)
    n = 2 * 700 + 3                             # blocks of 700 rows and a short one
    run = {c: rng.normal(size=n) * 10.0 ** rng.integers(-300, 300, n) for c in COLUMNS}
    run["a_hat_vx"][::3] = np.nan
    run["x"][:4] = (-0.0, np.inf, -np.inf, 5e-324)
    run["y"][:] = np.nan
    write_csv(run, tmp_path / "a.csv", rows_per_write=700)
    with open(tmp_path / "b.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for row in zip(*(run[c] for c in COLUMNS)):
            w.writerow(["" if math.isnan(v) else repr(float(v)) for v in row])
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    back = read_csv(tmp_path / "a.csv")
    for c in COLUMNS:
        assert np.array_equal(back[c], run[c], equal_nan=True), c


@pytest.mark.parametrize("env,message", [
    ({"ROS_DOMAIN_ID": "300"}, "ROS_DOMAIN_ID='300': expected an integer from 0 to 232"),
    ({"ROS_DOMAIN_ID": "robot"}, "ROS_DOMAIN_ID='robot': expected an integer"),
    ({"HOME": None}, "no folder for the ROS 2 logs: HOME is not set"),
])
def test_an_environment_rclpy_cannot_use_is_one_line_and_exit_2(tmp_path, env, message):
    """Checked before rclpy or Fast DDS start (they print a traceback or a screenful)."""
    import subprocess
    import sys
    base = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for k in ("ROS_LOG_DIR", "ROS_HOME"):
        base.pop(k, None)
    for k, v in env.items():
        if v is None:
            base.pop(k, None)
        else:
            base[k] = v
    bindir = Path(sys.executable).parent
    for argv in ([str(bindir / "twomr"), "bringup", "--duration", "1"],
                 [str(bindir / "plant_node")]):
        r = subprocess.run(argv, env=base, capture_output=True, text=True, timeout=60,
                           cwd=tmp_path)
        assert r.returncode == 2, (argv, r.stderr)
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], r.stderr
    assert list(tmp_path.iterdir()) == []


def test_ros_arguments_rcl_cannot_parse_are_one_line_and_exit_2():
    """A parameter list that mixes ints and floats: rcl refuses it; the node says how to fix."""
    import subprocess
    import sys
    r = subprocess.run([str(Path(sys.executable).parent / "controller_node"), "--ros-args",
                        "-p", "rho:=[1, 2.0, 3.0]"], capture_output=True, text=True,
                       timeout=60, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad --ros-args" in lines[0] and "all floats" in lines[0], lines


#: Files of each class a file argument may be given (made in the test's folder).
FILE_CLASSES = {"binary": b"\x00\x01\x02\xff\xfe", "empty": b"", "folder": None}
#: Each file argument of each command, as argv with FILE where the file goes.
FILE_ARGS = [
    ["sim", "--duration", "0.1", "--out", "o", "--params", "FILE"],
    ["urdf", "--params", "FILE"],
    ["montecarlo", "--runs", "2", "--out", "o", "--ranges", "FILE"],
    ["sim", "--duration", "0.1", "--out", "o", "--open-loop", "FILE"],
    ["rerun", "FILE"],
    ["report", "FILE", "--out", "o"],
    ["identify", "FILE", "--mass", "9.5", "--out", "i.yaml"],
    ["replay", "FILE", "--wait", "0"],
    ["tune", "--identified", "FILE", "--out", "t.yaml"],
]


@pytest.mark.parametrize("kind", sorted(FILE_CLASSES))
@pytest.mark.parametrize("argv", FILE_ARGS, ids=[" ".join(a[:2]) + "..." for a in FILE_ARGS])
def test_every_file_argument_of_every_class_is_one_line_and_exit_2(tmp_path, monkeypatch,
                                                                   capsys, argv, kind):
    """Binary, empty, a folder where a file is expected (and a file where a bag folder
    is): one line naming the file, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    name = "input.yaml"
    if FILE_CLASSES[kind] is None:
        (tmp_path / name).mkdir()
    else:
        (tmp_path / name).write_bytes(FILE_CLASSES[kind])
        if argv[0] == "tune":         # its JSON beside it, of the same class
            (tmp_path / "input.json").write_bytes(FILE_CLASSES[kind])
    before = _tree(tmp_path)
    assert main([name if a == "FILE" else a for a in argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and name.split(".")[0] in err[0], err
    assert _tree(tmp_path) == before
