"""The compiled batch (batch_jit) against the numpy batch: the same numbers, option by option.

test_montecarlo holds both against single runs (simulate) on the paper's robot; here
every option the batch has is switched on somewhere, on short runs, and every output
of the two engines is compared: final poses, the window metrics, chattering, a_hat.
"""

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.engine import batch_jit
from twomr_sim.engine.batch import simulate_batch

from conftest import PAPER_CONFIG

pytestmark = pytest.mark.skipif(not batch_jit.available(), reason="numba is not installed")

KIWI = PAPER_CONFIG.parent / "kiwi_encoders.yaml"
#: Four plants: stiffer friction in run 1 (its own RK4 step), noise of three kinds.
TABLE = {"mass": np.array([9.5, 10.5, 8.2, 9.0]), "alpha": np.array([1.0, 1.2, 0.9, 1.05]),
         "mu_max": np.array([0.26, 0.34, 0.21, 0.3]),
         "k_friction": np.array([1000.0, 1600.0, 800.0, 1200.0]),
         "disturbance_amplitude": np.array([5.0, 7.0, 3.5, 6.0]),
         "odom_twist_noise_std": np.array([[0.0, 0.0, 0.0], [0.001, 0.001, 0.01],
                                           [0.0005, 0.0, 0.002], [0.002, 0.002, 0.02]]),
         "odom_pose_noise_std": np.array([[0.0, 0.0, 0.0], [0.001, 0.001, 0.002],
                                          [0.0, 0.0, 0.0], [0.0005, 0.0005, 0.001]]),
         "noise_seed": np.array([0, 11, 12345, 7])}
EARLY = {"disturbance_t_start": 1.0, "disturbance_t_end": 3.0}     # on within the runs

CASES = {
    "aismc-sign-plestan-leak": (PAPER_CONFIG, "aismc", EARLY, {
        "switching": "sign", "adaptation_law": "plestan",
        "adaptation_leakage": [0.5, 0.5, 0.2]}),
    "ismc-tanh-lowpass-friction-measured": (PAPER_CONFIG, "ismc", EARLY, {
        "switching": "tanh", "twist_filter": "lowpass",
        "twist_filter_bandwidth": [20.0, 20.0, 15.0], "friction_compensation": "measured",
        "integral_error": "measurement"}),
    "pid-kd-observer-delay-saturating-pose": (PAPER_CONFIG, "pid", EARLY, {
        "pid_kd": [0.5, 0.5, 0.2], "twist_filter": "observer", "twist_delay_steps": 2,
        "twist_filter_bandwidth": [10.0, 10.0, 10.0], "voltage_limit": 6.0,
        "integral_error": "pose", "controller": "pid"}),
    "aismc-pose-observer-saturating": (PAPER_CONFIG, "aismc", EARLY, {
        "twist_filter": "observer", "twist_delay_steps": 1, "voltage_limit": 8.0,
        "integral_error": "pose", "disturbance_compensation": "observer"}),
    "aismc-real-base": (KIWI, "aismc", dict(EARLY, odom_delay_steps=2,
                                            voltage_slew_rate=200.0, voltage_dead_band=0.3), {
        "twist_delay_steps": 2, "disturbance_compensation": "observer",
        "friction_compensation": "reference", "integral_error": "measurement"}),
    "aismc-layout-reference-limits": (PAPER_CONFIG, "aismc", dict(
        EARLY, wheel_angles=[1.5707963267948966, 3.490658503988659, 5.846852994181004],
        wheel_distances=[0.17, 0.15, 0.19],
        wheel_signs=[1.0, -1.0, 1.0]), {
        "max_velocity": [0.3, 0.3, 1.0], "max_acceleration": [0.5, 0.5, 2.0],
        "max_jerk": [5.0, 5.0, 20.0]}),
}


def _both(name, duration=4.0):
    path, law, plant, ctrl = CASES[name]
    sc = load_scenario(path, overrides={"plant_node": plant, "controller_node": ctrl,
                                        "trajectory_node": {"duration": duration}})
    return [simulate_batch(sc, law, TABLE, 4, ideal_end=(0.0, 0.0), engine=e)
            for e in ("numpy", "numba")]


def _assert_same(a, b):
    for k in ("final_x", "final_y", "final_theta", "final_distance"):
        np.testing.assert_allclose(b[k], a[k], rtol=0, atol=1e-9, err_msg=k)
    for i in range(3):
        np.testing.assert_allclose(b["chattering"][i], a["chattering"][i], rtol=1e-9)
    for key in ("a_hat_w_max", "a_hat_max"):
        assert (a[key] is None) == (b[key] is None), key
        if a[key] is not None:
            np.testing.assert_allclose(b[key], a[key], rtol=1e-9, err_msg=key)
    assert a["windows"].keys() == b["windows"].keys()
    for w, wa in a["windows"].items():
        wb = b["windows"][w]
        assert wa["count"] == wb["count"], w
        for key in ("sum2", "smax"):
            for x, y in zip(wa[key], wb[key]):
                np.testing.assert_allclose(y, x, rtol=1e-9, atol=1e-15, err_msg=(w, key))
        for key in ("a_first", "a_max"):
            assert (wa[key] is None) == (wb[key] is None), (w, key)
            if wa[key] is not None:
                np.testing.assert_allclose(wb[key], wa[key], rtol=1e-9, err_msg=(w, key))


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_batch_equals_the_numpy_batch(name):
    a, b = _both(name)
    assert np.ptp(a["final_x"]) > 1e-4 or np.ptp(a["final_y"]) > 1e-4   # the runs differ
    assert np.max(np.hypot(a["final_x"], a["final_y"])) > 0.02          # and they drove
    assert any(w["count"] for w in a["windows"].values())
    _assert_same(a, b)


def test_threads_and_spans_do_not_change_a_bit(monkeypatch):
    """One thread against two, and spans of 7 steps against 500: the same bits."""
    path, law, plant, ctrl = CASES["aismc-real-base"]
    sc = load_scenario(path, overrides={"plant_node": plant, "controller_node": ctrl,
                                        "trajectory_node": {"duration": 2.0}})
    batch_jit.set_threads(1)
    one = simulate_batch(sc, law, TABLE, 4, engine="numba")
    batch_jit.set_threads(2)
    monkeypatch.setattr(batch_jit, "SPAN", 7)
    two = simulate_batch(sc, law, TABLE, 4, engine="numba")
    for k in ("final_x", "final_y", "final_theta", "a_hat_w_max"):
        np.testing.assert_array_equal(one[k], two[k], err_msg=k)


def test_the_engine_is_chosen_by_the_flag_then_the_environment(monkeypatch):
    monkeypatch.delenv(batch_jit.ENV, raising=False)
    assert batch_jit.engine() == "numba"                 # auto, numba installed
    assert batch_jit.engine("numpy") == "numpy"
    monkeypatch.setenv(batch_jit.ENV, "numpy")
    assert batch_jit.engine() == "numpy"
    assert batch_jit.engine("numba") == "numba"          # the flag wins
    monkeypatch.setenv(batch_jit.ENV, "fast")
    with pytest.raises(ValueError, match="use auto, numba or numpy"):
        batch_jit.engine()
    monkeypatch.setattr(batch_jit, "available", lambda: False)
    assert batch_jit.engine("auto") == "numpy"           # the fallback
    with pytest.raises(ValueError, match="pip install numba"):
        batch_jit.engine("numba")


def test_the_threads_get_slices_of_about_equal_work():
    nsub = np.sort(np.random.default_rng(4).integers(5, 18, 1000))
    for threads in (1, 2, 3, 8):
        parts = batch_jit._parts(nsub, threads)
        assert parts[0][0] == 0 and parts[-1][1] == 1000 and len(parts) == threads
        assert all(a[1] == b[0] for a, b in zip(parts, parts[1:]))   # no run twice or lost
        work = [float(np.sum(nsub[a:b] + 2.0)) for a, b in parts]
        assert max(work) - min(work) <= 2 * (nsub.max() + 2.0), (threads, work)
    assert batch_jit._parts(nsub[:3], 8) == [(0, 1), (1, 2), (2, 3)]


_RUN = """
import sys
from twomr_control.parameters.config import load_scenario
from twomr_sim.engine import batch_kernel
from twomr_sim.engine.batch import simulate_batch
sc = load_scenario(sys.argv[1], overrides={"trajectory_node": {"duration": 0.5}})
out = simulate_batch(sc, "aismc", {}, 2, engine="numba")
print(batch_kernel.SOURCES_DIGEST, repr(float(out["final_x"][0])))
"""


@pytest.mark.slow
def test_an_edited_model_is_compiled_afresh_not_run_from_a_stale_cache(tmp_path):
    """numba's cache checks batch_kernel.py only; the kernel holds rhs.rhs_layout's code."""
    import os
    import shutil
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parent.parent
    src = tmp_path / "src"
    for pkg in ("twomr_control", "twomr_sim"):
        shutil.copytree(root / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    env = dict(os.environ, PYTHONPATH=str(src), NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def run():
        out = subprocess.run([sys.executable, "-c", _RUN, str(PAPER_CONFIG)], env=env, cwd=src,
                             capture_output=True, text=True, timeout=600, check=True)
        digest, x = out.stdout.split()
        return digest, float(x)
    d0, x0 = run()
    model = src / "twomr_control" / "robot" / "rhs.py"
    text = model.read_text()
    line = "    v1 = a1 * vx + b1 * vy + c1 * w           # v = J_b nu\n"   # rhs_layout
    assert text.count(line) == 1
    model.write_text(text.replace(line, line + "    alpha = 0.5 * alpha\n"))   # half the force
    d1, x1 = run()
    assert d1 != d0
    assert 0.0 < x1 < 0.9 * x0          # the edited model ran: the robot got less far


def test_every_engine_compiles_the_one_source_not_a_copy():
    # the formulas the compiled engines run are the single run's own functions: numba
    # compiles their code objects, so a change to one reaches every engine
    from twomr_control.laws import controller_base, estimators, law
    from twomr_control.robot import rhs as model
    from twomr_sim.engine import batch_kernel, batch_lanes, integrator, jit, plant
    pairs = [(batch_kernel._tracking_error, law.tracking_error),
             (batch_kernel._sliding_variable, law.sliding_variable),
             (batch_kernel._equivalent_acceleration, law.equivalent_acceleration),
             (batch_kernel._switching_acceleration, law.switching_acceleration),
             (batch_kernel._adapt, law.adapt),
             (batch_kernel._low_pass_step, estimators.low_pass_step),
             (batch_kernel._observer_predict, estimators.observer_predict),
             (batch_kernel._observer_correct, estimators.observer_correct),
             (batch_kernel._friction_compensation, controller_base.friction_compensation),
             (batch_kernel._motor_driver, plant.motor_driver),
             (batch_lanes._rk4, integrator.rk4_step6),
             (batch_lanes._rhs, model.rhs_layout)]
    advance = jit._compile()[0]
    pairs += [(advance.py_func.__globals__["_rk4"], integrator.rk4_step6),
              (advance.py_func.__globals__["_layout"], model.rhs_layout),
              (advance.py_func.__globals__["_paper"], model.rhs_paper)]
    for compiled, source in pairs:
        assert compiled.py_func.__code__ is source.__code__, source.__name__


def test_the_numpy_batch_runs_the_single_runs_plant_functions_not_copies():
    from twomr_control.robot import rhs as model
    from twomr_sim.engine import batch_plants, plant
    for (paper, quiet), f in batch_plants._RHS.items():
        assert f.__code__ is (model.rhs_paper if paper else model.rhs_layout).__code__
        assert f.__globals__["disturbance_forces"] is (
            model.no_disturbance if quiet else model.disturbance_forces_arrays)
    assert batch_plants._MOTOR_DRIVER.__code__ is plant.motor_driver.__code__
    rng = np.random.default_rng(5)
    v, prev = rng.normal(0.0, 1.0, 300), rng.normal(0.0, 1.0, 300)
    v[:4] = (0.2, -0.2, np.nextafter(0.2, 0.0), -np.nextafter(0.2, 0.0))   # the band's edges
    db = plant.dead_band_volts_arrays(v, 0.2)
    sl = plant.slew_volts_arrays(v, prev, 0.3)
    for r in range(300):                 # the twins equal the scalar functions exactly
        assert db[r] == plant.dead_band_volts(float(v[r]), 0.2)
        assert sl[r] == plant.slew_volts(float(v[r]), float(prev[r]), 0.3)


def test_with_globals_shares_the_code_and_replaces_only_the_names_given():
    # the one rebinding every compiled engine uses (pure: jit.py calls it before numba)
    from twomr_control.robot import rhs as model
    from twomr_sim.engine import vmath
    from twomr_sim.engine.rebind import with_globals
    g = with_globals(model.rhs_layout, "rhs_layout_v", math=vmath)
    assert g.__code__ is model.rhs_layout.__code__ and g.__doc__ == model.rhs_layout.__doc__
    assert (g.__name__, g.__qualname__) == ("rhs_layout_v", "rhs_layout_v")
    assert g.__globals__["math"] is vmath and model.rhs_layout.__globals__["math"] is not vmath
    assert g.__globals__["np"] is model.rhs_layout.__globals__["np"]
    assert with_globals(model.rhs_layout, "a", "a_1234").__qualname__ == "a_1234"
    assert with_globals(model.rhs_layout).__qualname__ == "rhs_layout"

    def scaled(x, k=2.0):
        return k * factor(x)                            # noqa: F821 (given below)
    assert with_globals(scaled, factor=lambda x: x + 1)(1.0) == 4.0   # defaults kept


def test_the_single_run_calls_the_functions_the_kernel_compiles(monkeypatch):
    # each class's step goes through the module function the kernel compiles: with
    # the function replaced, the class's step fails
    from twomr_control.laws import controller_base, estimators
    from twomr_sim.engine import plant

    def called(*args):
        raise LookupError("called")

    for module, name in ((estimators, "observer_predict"), (estimators, "low_pass_step"),
                         (plant, "motor_driver"), (controller_base, "friction_compensation")):
        monkeypatch.setattr(module, name, called)
    obs = estimators.TwistObserver(np.eye(3).tolist(), np.eye(3).tolist(), (5.0, 5.0, 5.0))
    obs.update((0.1, 0.0, 0.0), None, 0.01)
    lp = estimators.LowPass((5.0, 5.0, 5.0))
    lp.update((0.1, 0.0, 0.0), None, 0.01)
    fc = controller_base.FrictionCompensation("reference", 1.0, 100.0, np.eye(3).tolist())
    p = plant.Plant(load_scenario(PAPER_CONFIG).with_values(
        plant={"voltage_dead_band": 0.5}).plant)
    for call in (lambda: obs.update((0.1, 0.0, 0.0), (1.0, 1.0, 1.0), 0.01),
                 lambda: lp.update((0.2, 0.0, 0.0), None, 0.01),
                 lambda: fc.volts((0.1, 0.0, 0.0), (0.1, 0.0, 0.0)),
                 lambda: p.step((1.0, 1.0, 1.0))):
        with pytest.raises(LookupError, match="called"):
            call()
