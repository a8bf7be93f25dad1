"""System identification: the excitation and its sizing, the regression, the validation on
held-out data, and twomr excite / identify end to end."""

import json
import subprocess

import numpy as np
import pytest
import yaml

from twomr_control.reference import trajectory
from twomr_control.parameters.config import load_scenario
from twomr_control.robot.kinematics import body_jacobian
from twomr_control.parameters.table import validate_node
from twomr_sim.commissioning.excitation import path_extent, peak_wheel_speed, size_excitation
from twomr_sim.commissioning.identified_params import params_yaml
from twomr_sim.commissioning.identify import NotIdentifiable, identify, wheel_windows
from twomr_sim.commissioning.validation import (correlation, fit_percent, identified_model,
                                                validate)
from twomr_sim.engine.plant import robot_params
from twomr_sim.engine.simulator import simulate

from conftest import PAPER_CONFIG, ROOT
from ros_helpers import BIN, next_domain, ros_env

KIWI = ROOT / "config" / "kiwi_encoders.yaml"
#: A robot unlike the defaults (mass kept: it is the one constant the user gives).
TRUE = {"inertia": 0.21, "alpha": 1.3, "beta": 0.7, "mu_max": 0.2, "k_friction": 800.0}
#: The excitation twist excite gives by default: the fastest wheel at 0.7 m/s, 120 s.
AMPLITUDE = size_excitation(0.7, body_jacobian(0.17), (0.1, 1.5), 4, 120.0)
EXCITE = {"profile": "excitation", "duration": 120.0, "excitation_amplitude": list(AMPLITUDE)}
#: Half of it: enough where only alpha, mu_max and the inertia (or a perfect sensor) count.
SHORT = {**EXCITE, "duration": 60.0}
ENCODERS = {"encoder_counts_per_rev": 64, "gear_ratio": 50.0, "wheel_radius": 0.05}
#: The commissioning goal's robot: the mismatch study's combined case (mass +30 %,
#: inertia -30 %, alpha +30 %, friction x2 against kiwi_encoders.yaml's model) with its
#: encoders and Gaussian twist noise on top.
MISMATCHED = {"mass": 12.35, "inertia": 0.119, "alpha": 1.3, "beta": 1.0, "mu_max": 0.52,
              "k_friction": 1000.0, "odom_twist_noise_std": [0.003, 0.003, 0.03]}
HOLDOUT = 0.25


def _fit_part(t, *rest):
    n = int((1.0 - HOLDOUT) * len(t))
    return (t[:n],) + tuple(a[:n] for a in rest), (t[n:],) + tuple(a[n:] for a in rest)


def test_excitation_is_bounded_starts_and_ends_at_rest_and_decorrelates_the_channels():
    prof = trajectory.from_params(validate_node("trajectory_node", {
        "profile": "excitation", "duration": 60.0, "excitation_amplitude": [0.3, 0.2, 1.5]}))
    t = np.arange(0.0, 60.0, 0.005)
    z = np.array([prof(x) for x in t])
    np.testing.assert_allclose(np.max(np.abs(z), axis=0), [0.3, 0.2, 1.5], rtol=1e-12)
    assert prof(0.0) == (0.0, 0.0, 0.0) and prof(60.0) == (0.0, 0.0, 0.0)
    assert np.all(np.abs(z[t < 0.01]) < 0.01)
    c = np.corrcoef(z.T)
    assert np.max(np.abs(c - np.diag(np.diag(c)))) < 0.1
    # every wheel reverses many times (what separates friction from damping)
    v = z @ robot_params(validate_node("plant_node", {})).body_jacobian().T
    assert all(np.sum(np.diff(np.sign(v[:, i])) != 0) > 20 for i in range(3))


@pytest.mark.parametrize("r_o", [0.17, 0.3])
def test_the_sized_excitation_peaks_at_the_wheel_speed_asked_for(r_o):
    J = body_jacobian(r_o)
    amp = size_excitation(0.5, J, (0.1, 1.5), 4, 30.0)
    assert amp[0] == amp[1] and amp[2] == pytest.approx(amp[0] / r_o, rel=1e-3)
    prof = trajectory.Excitation(amp, (0.1, 1.5), 4, 30.0)
    assert peak_wheel_speed(prof, 30.0, J) == pytest.approx(0.5, rel=1e-3)


def test_path_extent_of_known_paths():
    straight = trajectory.Profile([(0.0, 0.1, 0.0, 0.0)], 10.0)
    assert path_extent(straight, 10.0) == pytest.approx(1.0, abs=1e-3)
    circle = trajectory.Profile([(0.0, 0.1, 0.0, 0.5)], 4 * np.pi)   # radius 0.2 m
    assert path_extent(circle, 4 * np.pi) == pytest.approx(0.4, abs=1e-3)


def test_windows_are_per_wheel_stretches_above_the_speed():
    v = np.zeros((100, 3))
    v[10:60, 0] = 0.1           # 49 intervals above 0.04 m/s
    v[70:75, 1] = -0.1          # 4 intervals: shorter than min_width 10
    wheel, a, b = wheel_windows(v, 0.04, 20, 10)
    assert list(wheel) == [0, 0] and a[0] == 10 and b[-1] == 59
    assert np.all(np.abs(v[a[0]:b[-1] + 1, 0]) > 0.04)


def _run(plant, traj=EXCITE, config=PAPER_CONFIG, seed=0):
    sc = load_scenario(config, overrides={
        "trajectory_node": traj,
        "plant_node": dict(plant, disturbance_amplitude=0.0, noise_seed=seed)})
    r = simulate(sc, "aismc")
    z = np.column_stack([r["vx"], r["vy"], r["w"]])
    u = np.column_stack([r["u1"], r["u2"], r["u3"]])
    return r["t"][:-1], z[:-1], u[:-1], robot_params(sc.plant).body_jacobian()


@pytest.fixture(scope="module")
def mismatched_run():
    """The goal robot's excitation, closed loop through kiwi_encoders.yaml's controller."""
    return _run(MISMATCHED, config=KIWI)


def test_a_perfect_sensor_gives_every_constant_within_5_percent():
    t, z, u, J = _run(TRUE, SHORT)
    res = identify(t, z, u, J, 9.5, 9.8)
    for k, v in TRUE.items():
        assert res.estimates[k].identifiable, (k, res.estimates[k])
        assert res.estimates[k].value == pytest.approx(v, rel=0.05), (k, res.estimates[k])
    assert res.estimates["twist_lag"].value == pytest.approx(0.0, abs=1e-12)
    assert res.r2 > 0.999


def test_encoders_and_noise_give_every_constant_the_controller_needs(mismatched_run):
    """The commissioning goal: alpha, mu_max, inertia within 3 %, beta within 10 % and
    flagged identified, k_friction within a factor 1.5, and the encoders' half-period
    lag found.  Measured here: alpha -0.5 %, beta -1 to -3 %, mu_max -0.5 %, inertia
    +0.5 to +0.9 %, k +1 to +6 %, lag 0.5 periods."""
    fit, _ = _fit_part(*mismatched_run[:3])
    res = identify(*fit, mismatched_run[3], 12.35, 9.8)
    e = res.estimates
    for k in ("alpha", "mu_max", "inertia"):
        assert e[k].identifiable and e[k].value == pytest.approx(MISMATCHED[k], rel=0.03), e[k]
        assert e[k].ci95[0] < e[k].value < e[k].ci95[1]
    assert e["beta"].identifiable and e["beta"].value == pytest.approx(1.0, rel=0.10), e["beta"]
    assert e["beta"].ci95[0] < 1.0 < e["beta"].ci95[1]
    assert 1 / 1.5 < e["k_friction"].value / 1000.0 < 1.5, e["k_friction"]
    assert e["twist_lag"].value == pytest.approx(0.0025, abs=1e-9)
    assert res.correlation.shape == (4, 4)
    np.testing.assert_allclose(np.diag(res.correlation), 1.0)
    text = params_yaml(res, "test")
    assert "\n    beta: " in text and "\n    nominal_beta: " in text
    assert "0.50 periods" in text


def test_a_robot_with_more_friction_is_identified_with_the_default_excitation():
    """The robot the default excitation used to fail on ("only 1 usable rows")."""
    robot = dict(ENCODERS, mass=9.5, mu_max=0.42, alpha=1.2, inertia=0.13,
                 odom_twist_noise_std=[0.004, 0.004, 0.03])
    fit, _ = _fit_part(*_run(robot, SHORT, config=KIWI)[:3])
    res = identify(*fit, body_jacobian(0.17), 9.5, 9.8)
    for k in ("alpha", "mu_max", "inertia"):
        assert res.estimates[k].value == pytest.approx(robot[k], rel=0.03), res.estimates[k]


def test_a_transport_delay_is_measured_as_twist_lag():
    t, z, u, J = _run(dict(ENCODERS, **TRUE, odom_delay_steps=2), SHORT)
    res = identify(t, z, u, J, 9.5, 9.8)
    assert res.estimates["twist_lag"].value == pytest.approx(2.5 * 0.005, abs=1e-9)
    assert res.estimates["alpha"].value == pytest.approx(1.3, rel=0.03)


def test_held_out_data_is_fitted_by_the_identified_model_not_by_the_wrong_one(mismatched_run):
    fit, held = _fit_part(*mismatched_run[:3])
    J = mismatched_run[3]
    res = identify(*fit, J, 12.35, 9.8)
    base = robot_params(load_scenario(KIWI).plant)
    v = validate(identified_model(res, base), *held, res.estimates["twist_lag"].value)
    assert min(v.fit_percent) > 85.0, v.fit_percent          # measured: 93-95 %
    wrong = validate(base, *held, 0.0)
    assert max(wrong.fit_percent) < 0.0, wrong.fit_percent   # measured: < -300 %
    assert v.autocorr.shape == (3, 26) and v.crosscorr.shape == (3, 3, 51)
    np.testing.assert_allclose(v.autocorr[:, 0], 1.0)
    assert v.bound == pytest.approx(2.5758 / np.sqrt(len(held[0])))


def test_fit_and_correlation_against_their_definitions():
    rng = np.random.default_rng(3)
    z = rng.normal(size=(500, 3))
    assert fit_percent(z, z) == (100.0, 100.0, 100.0)
    assert fit_percent(z, np.tile(z.mean(axis=0), (500, 1))) == pytest.approx((0, 0, 0))
    a, b = rng.normal(size=400), rng.normal(size=400)
    b[3:] += 2.0 * a[:-3]                       # b follows a three samples later
    r = correlation(b, a, 5)
    ref = np.correlate(b - b.mean(), a - a.mean(), "full")[399 - 5:399 + 6] / (
        400 * b.std() * a.std())
    np.testing.assert_allclose(r, ref, atol=1e-12)
    assert int(np.argmax(r)) - 5 == 3


def test_constant_speed_is_not_identifiable_and_says_which():
    t, z, u, J = _run({}, {"profile": "constant", "duration": 20.0,
                           "constant_twist": [0.1, 0.0, 0.0]})
    with pytest.raises(NotIdentifiable, match="alpha, mu_max, inertia"):
        identify(t, z, u, J, 9.5, 9.8)


def test_identified_params_file_loads_as_it_is(tmp_path):
    t, z, u, J = _run(TRUE, {**EXCITE, "duration": 30.0})
    res = identify(t, z, u, J, 9.5, 9.8)
    f = tmp_path / "identified.yaml"
    f.write_text(params_yaml(res, "bag"))
    sc = load_scenario(f)
    assert sc.plant["alpha"] == pytest.approx(1.3, rel=0.02)
    assert sc.controller["nominal_alpha"] == sc.plant["alpha"]
    assert sc.controller["nominal_inertia"] == sc.plant["inertia"]
    assert sc.controller["nominal_mass"] == 9.5 == sc.plant["mass"]
    assert sc.controller["nominal_mu_max"] == sc.plant["mu_max"]
    assert set(yaml.safe_load(f.read_text())) == {"plant_node", "controller_node"}


@pytest.mark.slow
def test_excite_then_identify_over_dds(tmp_path):
    """twomr excite --simulate sizes and records 30 s of excitation in lockstep with
    encoders on a robot unlike the defaults; twomr identify recovers alpha, mu_max and
    the inertia within 5 %, validates on the last quarter and writes the params file,
    the report, its JSON and two figures; a bag at constant speed exits 2."""
    d = next_domain()
    bag = tmp_path / "exc"
    over = {**TRUE, **ENCODERS}
    args = [a for k, v in over.items() for a in ("-p", f"plant_node.{k}:={v}")]
    r = subprocess.run([str(BIN / "twomr"), "excite", "--simulate", "--duration", "30",
                        "--record", str(bag), *args],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "fastest wheel 0.70 m/s" in r.stdout, r.stdout
    out = tmp_path / "id" / "identified.yaml"
    r = subprocess.run([str(BIN / "twomr"), "identify", str(bag), "--mass", "9.5",
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    sc = load_scenario(out)
    for k in ("alpha", "mu_max", "inertia"):
        assert sc.plant[k] == pytest.approx(TRUE[k], rel=0.05), (k, r.stdout)
    doc = json.loads((tmp_path / "id" / "identified.json").read_text())
    assert doc["validation"]["samples"] > 1000      # the last 7.5 s at 200 Hz
    assert min(doc["validation"]["fit_percent"]) > 80.0, doc["validation"]
    verdicts = doc["validation"]["verdict"]     # every channel judged, in words
    assert set(verdicts) == {"vx", "vy", "w"} and all(
        v.startswith(("good fit", "poor fit")) and "residual" in v for v in verdicts.values())
    assert doc["estimates"]["twist_lag"]["value"] == pytest.approx(0.0025, abs=1e-9)
    report = (tmp_path / "id" / "identified.md").read_text()
    assert "## Validation on held-out data" in report and "| vx |" in report
    for png in ("identified_residuals.png", "identified_validation.png"):
        assert (tmp_path / "id" / png).stat().st_size > 1000
    # a held-out part too short to validate on: one line, exit 2, nothing written
    r = subprocess.run([str(BIN / "twomr"), "identify", str(bag), "--mass", "9.5",
                        "--holdout", "0.001", "--out", str(tmp_path / "short" / "i.yaml")],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "--holdout 0.001 leaves" in r.stderr, r.stderr
    assert not (tmp_path / "short").exists()
    # the same tool on a run at constant speed
    flat = tmp_path / "flat"
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "4",
                        "--record", str(flat), "-p", "trajectory_node.profile:=constant"],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run([str(BIN / "twomr"), "identify", str(flat), "--mass", "9.5",
                        "--out", str(tmp_path / "flat.yaml")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and "not identifiable" in r.stderr and "alpha" in r.stderr
    assert not (tmp_path / "flat.yaml").exists()


def test_the_held_out_verdict_names_the_fit_and_the_voltages_the_model_misses():
    from types import SimpleNamespace
    from twomr_sim.commissioning.identification_report import channel_verdict
    v = SimpleNamespace(fit_percent=[95.0, 70.0, 99.0], bound=0.05,
                        outside_cross=np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.0],
                                                [0.0, 0.0, 0.0]]),
                        crosscorr=np.array([[[0.01], [0.02], [0.2]], [[0.0]] * 3,
                                            [[0.0]] * 3]))
    assert channel_verdict(v, 0) == ("good fit (95.0 %); residual correlated with u3 (|r| "
                                     "up to 0.200, white bound 0.050): an effect of that "
                                     "voltage the model misses")
    assert channel_verdict(v, 1).startswith("poor fit (70.0 % < 90 %)")
    assert channel_verdict(v, 2) == "good fit (99.0 %); residual uncorrelated with the voltages"
