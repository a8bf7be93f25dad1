"""``twomr montecarlo`` and its batch engine: equal to twomr sim run by run, ranges checked,
workers and Dask give the same table."""

import csv
import io
import json
import os
import shlex
import subprocess

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.analysis import metrics, sobol
from twomr_sim.engine import batch_jit
from twomr_sim.engine.batch import run_metrics, simulate_batch
from twomr_sim.analysis.study_plan import RangesError, draw_table, load_ranges
from twomr_sim.analysis.study_run import run_study
from twomr_sim.engine.simulator import ideal_path, simulate

from conftest import PAPER_CONFIG
from ros_helpers import BIN

DURATION = 26.0                    # covers the disturbance window [15, 25) s
# run 1's friction needs a shorter RK4 step than the paper's (model.stable_step): 9
# sub-steps per period against 5, in the batch as simulate() chooses them
TABLE = {"mass": np.array([9.5, 11.0, 8.2]), "alpha": np.array([1.0, 1.25, 0.85]),
         "mu_max": np.array([0.26, 0.34, 0.21]), "inertia": np.array([0.17, 0.21, 0.14]),
         "k_friction": np.array([1000.0, 1500.0, 1000.0]),
         "disturbance_amplitude": np.array([5.0, 7.0, 3.5]),
         "odom_twist_noise_std": np.array([[0.0, 0.0, 0.0], [0.001, 0.001, 0.01],
                                           [0.0005, 0.0, 0.002]]),
         "noise_seed": np.array([0, 11, 12345])}


def _single(r, controller):
    """Run ``r`` of TABLE alone (simulate() picks its RK4 step as the batch does)."""
    over = {k: (v[r].tolist() if v.ndim > 1 else v[r].item()) for k, v in TABLE.items()}
    sc = load_scenario(PAPER_CONFIG, overrides={"plant_node": over,
                                                "trajectory_node": {"duration": DURATION}})
    run = simulate(sc, controller)
    _, _, end = ideal_path(sc)
    return run, metrics.compute(run, ideal_end=end, t_end=DURATION)


NUMBA = pytest.mark.skipif(not batch_jit.available(), reason="numba is not installed")


@pytest.mark.parametrize("controller,engine", [
    pytest.param(c, "numba", marks=NUMBA) for c in ("aismc", "ismc", "pid")])
def test_batch_equals_single_runs(controller, engine):
    """Three perturbed plants (one with no noise, two with different noise, each with its
    own RK4 step) at once, then each alone through simulate(): the same final pose within
    1e-9 m, the same metrics; on the compiled twin (test_batch_jit holds the numpy
    batch equal to it option by option; the tests below hold the numpy batch against
    single runs with estimators and the real base's sensors)."""
    sc = load_scenario(PAPER_CONFIG, overrides={"trajectory_node": {"duration": DURATION}})
    _, _, end = ideal_path(sc)
    b = simulate_batch(sc, controller, TABLE, 3, ideal_end=end, t_end=DURATION,
                       engine=engine)
    for r in range(3):
        run, m = _single(r, controller)
        assert abs(run["x"][-1] - b["final_x"][r]) < 1e-9
        assert abs(run["y"][-1] - b["final_y"][r]) < 1e-9
        bm = run_metrics(b, r)
        assert bm["final_distance_to_ideal_end"] == pytest.approx(
            m["final_distance_to_ideal_end"], abs=1e-9)
        np.testing.assert_allclose(bm["chattering_index"], m["chattering_index"], rtol=1e-9)
        if b["a_hat_max"] is not None:      # every axis' largest gain, as the run's own
            # (the gain used at each step: the last row's update is never used)
            used = [np.nanmax(run["a_hat_" + a][:-1]) for a in ("vx", "vy", "w")]
            np.testing.assert_allclose(b["a_hat_max"][r], used, rtol=1e-9)
        for w in ("friction", "disturbance", "late_disturbance"):
            for key in ("rms_e_vx", "rms_e_w", "max_sigma_w", "a_hat_w_first", "a_hat_w_max"):
                a, e = bm["windows"][w][key], m["windows"][w][key]
                assert (a is None) == (e is None), (w, key)
                if a is not None:
                    assert a == pytest.approx(e, rel=1e-9, abs=1e-12), (w, key)


@pytest.mark.parametrize("controller,estimator", [
    ("aismc", {"twist_filter": "observer", "twist_delay_steps": 2}),
    ("aismc", {"twist_filter": "observer", "integral_error": "measurement",
               "disturbance_compensation": "observer", "friction_compensation": "reference"}),
    ("ismc", {"twist_filter": "lowpass", "integral_error": "measurement"}),
    ("pid", {"twist_filter": "observer", "integral_error": "measurement"}),
    ("aismc", {"twist_filter": "observer", "twist_delay_steps": 2, "integral_error": "pose",
               "disturbance_compensation": "observer"}),
    ("pid", {"twist_filter": "lowpass", "integral_error": "pose", "voltage_limit": 6.0,
             "controller": "pid"})])
def test_batch_with_a_twist_estimator_equals_single_runs(controller, estimator):
    """The estimator objects run on the batch's arrays: each run as simulate() gives it
    (the numpy batch here; test_batch_jit holds the compiled one equal to it)."""
    cov = dict(estimator, twist_filter_bandwidth=[10.0, 10.0, 10.0])
    over = {"controller_node": cov, "trajectory_node": {"duration": 8.0}}
    sc = load_scenario(PAPER_CONFIG, overrides=over)
    table = {k: TABLE[k] for k in ("mass", "odom_twist_noise_std", "noise_seed")}
    b = simulate_batch(sc, controller, table, 3, engine="numpy")
    for r in range(3):
        plant = {k: (v[r].tolist() if v.ndim > 1 else v[r].item()) for k, v in table.items()}
        run = simulate(load_scenario(PAPER_CONFIG, overrides=dict(over, plant_node=plant)),
                       controller)
        assert abs(run["x"][-1] - b["final_x"][r]) < 1e-9
        assert abs(run["y"][-1] - b["final_y"][r]) < 1e-9
        assert abs(run["theta"][-1] - b["final_theta"][r]) < 1e-9


@pytest.mark.parametrize("controller", ["aismc", "pid"])
def test_batch_with_encoders_delay_and_motor_driver_equals_single_runs(controller):
    """The shipped real-base config (encoders, observer) plus a 2-period odometry delay,
    slew limit and dead band: each run of the batch as simulate() gives it (AISMC with
    the pose integral, lagged by the delay)."""
    kiwi = PAPER_CONFIG.parent / "kiwi_encoders.yaml"
    plant = {"odom_delay_steps": 2, "voltage_slew_rate": 200.0, "voltage_dead_band": 0.3,
             "odom_twist_noise_std": [0.002, 0.002, 0.01]}
    cov = {"twist_delay_steps": 2}
    if controller == "aismc":
        cov.update(integral_error="pose", disturbance_compensation="observer")
    over = {"plant_node": plant, "controller_node": cov,
            "trajectory_node": {"duration": 8.0}}
    table = {"mass": np.array([9.5, 8.0, 11.0]), "noise_seed": np.array([4, 5, 6])}
    sc = load_scenario(kiwi, overrides=over)
    b = simulate_batch(sc, controller, table, 3, engine="numpy")
    assert np.min(np.abs(b["final_x"])) > 0.3            # they drove: not a vacuous equality
    for r in range(3):
        one = dict(over, plant_node=dict(plant, mass=float(table["mass"][r]),
                                         noise_seed=int(table["noise_seed"][r])))
        run = simulate(load_scenario(kiwi, overrides=one), controller)
        assert abs(run["x"][-1] - b["final_x"][r]) < 1e-9
        assert abs(run["y"][-1] - b["final_y"][r]) < 1e-9
        assert abs(run["theta"][-1] - b["final_theta"][r]) < 1e-9


def _ranges(tmp_path, text):
    f = tmp_path / "r.yaml"
    f.write_text(text)
    return f


@pytest.mark.parametrize("text,message", [
    ("plant_node:\n  wheel_radius: {low: 0.04, high: 0.06}\n", "not a parameter the study"),
    ("plant_node:\n  mass: {low: 11.0, high: 8.0}\n", "low 11.0 > high 8.0"),
    ("plant_node:\n  mass: {low: -1.0, high: 8.0}\n", "leaves the parameter's range"),
    ("plant_node:\n  alpha: {distribution: normal, mean: 0.1, std: 0.1}\n", "mean +- 3 std"),
    ("plant_node:\n  mass: {distribution: lognormal, low: 1.0, high: 2.0}\n", "distribution"),
    ("controller_node:\n  rho: {low: 1.0, high: 2.0}\n", "one block 'plant_node:'"),
    ("plant_node:\n  odom_twist_noise_std: {low: 0.0, high: [0.1, 0.1]}\n", "list of 3"),
])
def test_bad_ranges_are_refused_naming_the_entry(tmp_path, text, message):
    with pytest.raises(RangesError, match=None) as exc:
        load_ranges(_ranges(tmp_path, text))
    assert message in str(exc.value) and str(tmp_path / "r.yaml") in str(exc.value)


def test_the_draw_is_deterministic_and_inside_the_ranges():
    ranges = load_ranges(PAPER_CONFIG.parent / "montecarlo.yaml")
    a, b = draw_table(ranges, 200, 7), draw_table(ranges, 200, 7)
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert 8.0 <= a["mass"].min() and a["mass"].max() <= 11.0
    assert np.all(a["odom_twist_noise_std"] <= [0.001, 0.001, 0.01])
    assert len(set(a["noise_seed"].tolist())) == 200


@pytest.mark.parametrize("engine", ["numpy", pytest.param("numba", marks=NUMBA)])
def test_workers_and_one_process_give_the_same_results(engine):
    """Two worker processes (numpy) or threads (numba) against one: the same table."""
    sc = load_scenario(PAPER_CONFIG, overrides={"trajectory_node": {"duration": 6.0}})
    table = {k: v for k, v in TABLE.items()}
    one = run_study(sc, ["aismc"], table, 3, workers=1, progress_stream=io.StringIO(),
                    engine=engine)
    two = run_study(sc, ["aismc"], table, 3, workers=2, progress_stream=io.StringIO(),
                    engine=engine)
    assert [m["final_pose"] for m in one["aismc"]] == [m["final_pose"] for m in two["aismc"]]


def test_dask_local_cluster_gives_the_same_results():
    distributed = pytest.importorskip("dask.distributed")
    sc = load_scenario(PAPER_CONFIG, overrides={"trajectory_node": {"duration": 6.0}})
    local = run_study(sc, ["pid"], TABLE, 3, workers=2, progress_stream=io.StringIO())
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_study(sc, ["pid"], TABLE, 3, workers=2,
                           dask_address=cluster.scheduler_address,
                           progress_stream=io.StringIO())
    assert [m["final_pose"] for m in remote["pid"]] == [m["final_pose"] for m in local["pid"]]


def test_progress_is_a_bar_on_a_terminal_and_lines_otherwise():
    pytest.importorskip("tqdm")
    from twomr_sim.analysis.study_run import _Progress

    class Tty(io.StringIO):
        def isatty(self):
            return True
    plain, tty = io.StringIO(), Tty()
    for stream in (plain, tty):
        p = _Progress(10, stream)
        p.update(4, "aismc")
        p.update(6, "aismc")
        p.close()
    assert "montecarlo: 10/10 runs done" in plain.getvalue()
    assert "10/10" in tty.getvalue() and "runs done" not in tty.getvalue()


def test_one_run_reproduces_with_twomr_sim(tmp_path):
    """twomr montecarlo --runs 1, then twomr sim with that row's plant_node columns.

    12 s of the U-turn (through the first turn): the row's plumbing is what is
    tested here; the batch engine's equality over whole runs is tested above.
    """
    out = tmp_path / "mc"
    short = ["-p", "trajectory_node.duration:=12.0"]
    r = subprocess.run([str(BIN / "twomr"), "montecarlo", "--runs", "1", "--controllers",
                        "aismc", "--seed", "3", "--workers", "1", *short, "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    row = next(csv.DictReader(open(out / "runs.csv")))
    args = [a for k, v in row.items() if k.startswith("plant_node.")
            for a in ("-p", f"{k}:={v}")]
    r = subprocess.run([str(BIN / "twomr"), "sim", "--controller", "aismc", *args, *short,
                        "--out", str(tmp_path / "sim")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "sim" / "metrics.json").read_text())
    assert float(row["final_distance"]) == pytest.approx(m["final_distance_to_ideal_end"],
                                                         abs=1e-9)
    assert float(row["chattering_max"]) == pytest.approx(max(m["chattering_index"]), rel=1e-9)
    assert (out / "summary.md").exists() and (out / "final_distance_ecdf.png").exists()
    # the worst case's command (run 0 of 1) is such a row too, written out whole
    study = json.loads((out / "study.json").read_text())
    worst = study["worst"]["aismc"]["final_distance"]
    argv = shlex.split(worst["command"])
    assert argv[:2] == ["twomr", "sim"] and "trajectory_node.duration:=12.0" in argv
    argv[argv.index("--out") + 1] = str(tmp_path / "worst")
    r = subprocess.run([str(BIN / "twomr"), *argv[1:]], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "worst" / "metrics.json").read_text())
    assert worst["final_distance"] == pytest.approx(m["final_distance_to_ideal_end"], abs=1e-9)
    assert "## Worst cases" in (out / "summary.md").read_text()


@pytest.mark.parametrize("args,message", [
    (["--ranges", "RANGES"], "low 2.0 > high 1.0"),
    (["--controllers", "aismc,lqr"], "unknown controller 'lqr'"),
    (["--runs", "0"], "--runs: 0 is out of range; expected an integer >= 1"),
])
def test_bad_arguments_exit_2_with_one_line(tmp_path, args, message):
    bad = _ranges(tmp_path, "plant_node:\n  alpha: {low: 2.0, high: 1.0}\n")
    args = [str(bad) if a == "RANGES" else a for a in args]
    r = subprocess.run([str(BIN / "twomr"), "montecarlo", *args, "--out", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and r.stderr.strip().count("\n") == 0
    assert not (tmp_path / "o").exists()


def test_margin_brackets_the_factor_and_says_when_the_nominal_plant_fails(tmp_path):
    """A small study (PI, mass and alpha ranges, 6 s of the U-turn): the margin is a
    bracket of factors with the failure rates at both ends; an impossible spec is 0."""
    ranges = _ranges(tmp_path, "plant_node:\n  mass: {low: 6.0, high: 13.0}\n"
                               "  alpha: {low: 0.6, high: 1.4}\n")
    common = ["montecarlo", "--margin", "--runs", "12", "--workers", "1", "--controllers",
              "pid", "--ranges", str(ranges), "-p", "trajectory_node.duration:=6.0",
              "--margin-steps", "1"]
    r = subprocess.run([str(BIN / "twomr"), *common, "--spec", "final_distance<=0.03",
                        "--out", str(tmp_path / "m")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "m" / "margin.json").read_text())["controllers"]["pid"]
    levels = {lv["factor"]: lv for lv in m["levels"]}
    assert not m["nominal_fails"] and levels[0.0]["failures"] == 0
    if m["margin"] is not None:        # the bracket: passes at its low end, fails at its high
        lo, hi = m["margin"]
        assert levels[lo]["fail_rate"] <= 0.05 < levels[hi]["fail_rate"]
    assert "margin" in (tmp_path / "m" / "margin.md").read_text()
    r = subprocess.run([str(BIN / "twomr"), *common, "--spec", "final_distance<=0.00001",
                        "--out", str(tmp_path / "z")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert "margin 0: the nominal plant already fails" in r.stdout
    r = subprocess.run([str(BIN / "twomr"), *common, "--spec", "distance<=1",
                        "--out", str(tmp_path / "bad")], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and not (tmp_path / "bad").exists()


def test_margin_does_not_simulate_plants_too_stiff_to_integrate(tmp_path):
    """Far out the default ranges reach plants of near-zero mass or inertia, whose
    stable step needs millions of RK4 sub-steps a period (hours a run); those runs
    fail without being simulated, and margin.md says how many at each factor."""
    from twomr_control.parameters.table import spec_map
    from twomr_sim.analysis import margin
    from twomr_sim.engine.batch_plants import BatchPlants
    r = subprocess.run([str(BIN / "twomr"), "montecarlo", "--margin", "--runs", "10",
                        "--controllers", "aismc", "-p", "trajectory_node.duration:=0.2",
                        "--spec", "final_distance<=0.02", "--out", str(tmp_path / "m")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "m" / "margin.json").read_text())["controllers"]["aismc"]
    stiff = [lv for lv in m["levels"] if lv["not_simulated"]]
    assert stiff and all(lv["failures"] >= lv["not_simulated"] for lv in stiff)
    assert "not simulated: more than 1000 RK4 sub-steps" in r.stdout
    assert "Not simulated: runs whose plant needs more than" in \
        (tmp_path / "m" / "margin.md").read_text()
    # the count is the plants' own rule (BatchPlants.n_sub), at the factor reported
    sc = load_scenario(PAPER_CONFIG)
    table = draw_table(load_ranges(PAPER_CONFIG.parent / "montecarlo.yaml"), 10, 0)
    specs = spec_map("plant_node")
    nominal = {k: sc.plant[k] for k in table if k != "noise_seed"}
    limits = {k: (-np.inf if specs[k].low is None else specs[k].low,
                  np.inf if specs[k].high is None else specs[k].high) for k in nominal}
    lv = stiff[0]
    n_sub = BatchPlants(sc.plant, margin.scaled_table(table, nominal, lv["factor"], limits),
                        10).n_sub
    assert int((n_sub > margin.MAX_SUBSTEPS).sum()) == lv["not_simulated"]


def test_the_numpy_batch_builds_its_subsets_of_stepping_runs_when_needed_once_each():
    """Past the shortest run's sub-steps the numpy batch steps the other runs alone;
    their subsets are built at the first step that needs them, one per distinct set,
    so a plant too stiff to simulate (a million sub-steps) costs nothing to build."""
    from twomr_sim.engine.batch_plants import BatchPlants
    sc = load_scenario(PAPER_CONFIG)
    stiff = BatchPlants(sc.plant, {"k_friction": np.array([1000.0, 1e9])}, 2)
    assert stiff.n_sub[1] > 10**5 and not stiff._subsets
    bp = BatchPlants(sc.plant, {"k_friction": np.array([1000.0, 1600.0, 2000.0, 1600.0])}, 4)
    assert bp.n_sub.tolist() == [5, 8, 10, 8]
    u = tuple(np.full(4, 2.0) for _ in range(3))
    for _ in range(3):
        bp.step(u)
    # sub-steps 5-7: runs 1, 2, 3; sub-steps 8-9: run 2 alone
    assert sorted(idx.tolist() for idx, _ in bp._subsets.values()) == [[1, 2, 3], [2]]


@pytest.mark.skipif(not sobol.available(),
                    reason="SALib is not installed (requirements/optional.txt)")
def test_a_sobol_study_ranks_by_total_order_indices(tmp_path):
    """--method sobol (PI, mass and mu_max ranged, 6 s of the U-turn, 8 base samples):
    8 x (2 + 2) plants, the indices in study.json and summary.md, the ST figure."""
    ranges = _ranges(tmp_path, "plant_node:\n  mass: {low: 6.0, high: 13.0}\n"
                               "  mu_max: {low: 0.2, high: 0.35}\n")
    out = tmp_path / "s"
    r = subprocess.run([str(BIN / "twomr"), "montecarlo", "--method", "sobol", "--runs", "8",
                        "--controllers", "pid", "--ranges", str(ranges), "--workers", "1",
                        "-p", "trajectory_node.duration:=6.0", "--out", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "8 base samples x (2 parameters + 2) = 32 plants" in r.stdout
    s = json.loads((out / "study.json").read_text())
    assert s["sensitivity_method"] == "sobol" and s["header"]["runs"] == 32
    fd = s["sensitivity"]["pid"]["final_distance"]
    assert set(fd["st"]) == {"mass", "mu_max"} and fd["runs"] == 32
    assert all(np.isfinite(v) for v in [*fd["st"].values(), *fd["st_conf"].values()])
    with open(out / "runs.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 32 and len({row["plant_node.noise_seed"] for row in rows}) == 1
    assert "## What matters most (Sobol' indices, SALib)" in (out / "summary.md").read_text()
    assert (out / "sensitivity.png").stat().st_size > 1000


@pytest.mark.parametrize("args,message", [
    (["--runs", "6"], "--runs 6 is the base sample count of Saltelli's scheme and must be a "
                      "power of 2"),
    (["--margin"], "--method sobol and --margin: choose one"),
    (["--runs", "65536"], "more than 100000: use a smaller --runs"),
])
def test_bad_sobol_studies_exit_2_with_one_line_before_any_run(tmp_path, capsys, args,
                                                               message):
    from twomr_sim.cli import main
    if not sobol.available():
        pytest.skip("SALib is not installed")
    assert main(["montecarlo", "--method", "sobol", *args,
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.strip().count("\n") == 0, err
    assert not (tmp_path / "o").exists()


def test_sobol_without_salib_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    from twomr_sim.cli import main
    monkeypatch.setattr(sobol, "available", lambda: False)
    assert main(["montecarlo", "--method", "sobol", "--runs", "8",
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--method sobol needs SALib: pip install -r requirements/optional.txt" in err
    assert err.strip().count("\n") == 0 and not (tmp_path / "o").exists()


def _write_pid(path, fail=False):
    """A figure job for the tests below: its process id into ``path`` (or an error)."""
    if fail:
        raise ValueError(f"cannot draw {path.name}")
    path.write_text(str(os.getpid()))


def _die(code):
    os._exit(code)


def test_figure_workers_draw_every_job_elsewhere_and_raise_a_jobs_error(tmp_path):
    """plotting.FigureWorkers: the jobs run in its (two) processes, not this one; a job's
    error comes back here with the worker's traceback, after the other jobs are done, and
    no worker outlives the ``with`` block either way."""
    import multiprocessing
    from twomr_sim.analysis.plotting import FigureWorkers, draw
    with FigureWorkers(2) as workers:
        draw([(_write_pid, (tmp_path / f"f{i}",)) for i in range(6)], workers)
        draw([(_write_pid, (tmp_path / "again",))], workers)     # the same workers again
        procs = multiprocessing.active_children()
    assert [p.exitcode for p in procs] == [0, 0]     # they returned: none had to be killed
    pids = {int((tmp_path / f"f{i}").read_text()) for i in range(6)}
    assert os.getpid() not in pids and len(pids) == 2
    assert int((tmp_path / "again").read_text()) in pids
    with pytest.raises(ValueError, match="cannot draw f1") as caught:
        with FigureWorkers(2) as workers:
            draw([(_write_pid, (tmp_path / "f1", True)),
                  *[(_write_pid, (tmp_path / f"g{i}",)) for i in range(3)]], workers)
    assert "_write_pid" in "".join(caught.value.__notes__)
    assert all((tmp_path / f"g{i}").exists() for i in range(3))
    assert multiprocessing.active_children() == []
    draw([(_write_pid, (tmp_path / "here",))])       # no workers: in this process
    assert int((tmp_path / "here").read_text()) == os.getpid()


def test_a_figure_worker_that_dies_is_an_error_not_a_hang(tmp_path):
    import multiprocessing
    from twomr_sim.analysis.plotting import FigureWorkers, WorkerDied, draw
    with pytest.raises(WorkerDied, match="exit code 3"):
        with FigureWorkers(2) as workers:
            draw([(_die, (3,)), (_write_pid, (tmp_path / "f",))], workers)
    assert multiprocessing.active_children() == []


def test_figure_workers_end_when_their_parent_is_killed():
    """SIGKILL leaves no ``with`` block to stop them: their pipe's end of file does."""
    import sys
    from ros_helpers import wait_for
    code = ("import multiprocessing, os, signal\n"
            "from twomr_sim.analysis.plotting import FigureWorkers\n"
            "w = FigureWorkers(2)\n"
            "print(*[p.pid for p in multiprocessing.active_children()], flush=True)\n"
            "os.kill(os.getpid(), signal.SIGKILL)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60, cwd=str(PAPER_CONFIG.parents[1]))
    pids = [int(x) for x in r.stdout.split()]
    assert len(pids) == 2, r.stderr

    def running(pid):
        try:
            with open(f"/proc/{pid}/stat") as fh:
                return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
        except OSError:
            return False
    assert wait_for(lambda: not any(running(p) for p in pids), 20.0)
