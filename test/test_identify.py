"""System identification: the excitation profile, the regression, and twomr excite /
identify end to end (issue "real base", part 4)."""

import subprocess

import numpy as np
import pytest
import yaml

from twomr_control import trajectory
from twomr_control.config import load_scenario
from twomr_control.params import validate_node
from twomr_sim.commissioning.identified_params import params_yaml
from twomr_sim.commissioning.identify import NotIdentifiable, identify
from twomr_sim.engine.plant import robot_params
from twomr_sim.engine.simulator import simulate

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env

#: A robot unlike the defaults (mass kept: it is the one constant the user gives).
TRUE = {"inertia": 0.21, "alpha": 1.3, "beta": 0.7, "mu_max": 0.2, "k_friction": 800.0}
EXCITE = {"profile": "excitation", "duration": 90.0, "excitation_amplitude": [0.3, 0.3, 1.5]}
ENCODERS = {"encoder_counts_per_rev": 64, "gear_ratio": 50.0, "wheel_radius": 0.05}
#: The noise level of the validation: the encoders (3200 counts per wheel turn, 0.05 m
#: wheel: 19.6 mm/s steps at 200 Hz) plus Gaussian [0.002, 0.002, 0.01] on the twist.
NOISE = {"odom_twist_noise_std": [0.002, 0.002, 0.01]}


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


def _run(plant, traj=EXCITE):
    sc = load_scenario(PAPER_CONFIG, overrides={
        "trajectory_node": traj,
        "plant_node": dict(TRUE, disturbance_amplitude=0.0, **plant)})
    r = simulate(sc, "aismc")
    z = np.column_stack([r["vx"], r["vy"], r["w"]])
    u = np.column_stack([r["u1"], r["u2"], r["u3"]])
    return r["t"][:-1], z[:-1], u[:-1], robot_params(sc.plant).body_jacobian()


def test_a_perfect_sensor_gives_every_constant_within_5_percent():
    t, z, u, J = _run({})
    res = identify(t, z, u, J, 9.5, 9.8)
    for k, v in TRUE.items():
        assert res.estimates[k].identifiable, (k, res.estimates[k])
        # measured here: alpha -0.3 %, beta +0.7 %, mu_max -0.3 %, inertia +0.2 %, k -2 %
        assert res.estimates[k].value == pytest.approx(v, rel=0.05), (k, res.estimates[k])
    assert res.r2 > 0.999


def test_encoders_and_noise_give_alpha_mu_max_and_inertia_within_5_percent():
    """With the quantized, noisy twist, beta (beta v is ~5 % of the friction force at the
    top speed) and k (the friction's knee at 1/k ~ 1 mm/s, under one count per period)
    cannot be pinned: they are flagged, not given as numbers."""
    t, z, u, J = _run(dict(ENCODERS, **NOISE))
    res = identify(t, z, u, J, 9.5, 9.8)
    for k in ("alpha", "mu_max", "inertia"):
        assert res.estimates[k].identifiable
        assert res.estimates[k].value == pytest.approx(TRUE[k], rel=0.05), (k, res.estimates[k])
        lo, hi = res.estimates[k].ci95
        assert lo < res.estimates[k].value < hi
    assert not res.estimates["beta"].identifiable and not res.estimates["k_friction"].identifiable
    text = params_yaml(res, "test")
    assert "# beta: not identified" in text and "\n    beta:" not in text


def test_constant_speed_is_not_identifiable_and_says_which():
    t, z, u, J = _run({}, {"profile": "constant", "duration": 20.0,
                           "constant_twist": [0.1, 0.0, 0.0]})
    with pytest.raises(NotIdentifiable, match="alpha, mu_max, inertia"):
        identify(t, z, u, J, 9.5, 9.8)


def test_identified_params_file_loads_as_it_is(tmp_path):
    t, z, u, J = _run({})
    res = identify(t, z, u, J, 9.5, 9.8)
    f = tmp_path / "identified.yaml"
    f.write_text(params_yaml(res, "bag"))
    sc = load_scenario(f)
    assert sc.plant["alpha"] == pytest.approx(1.3, rel=0.02)
    assert sc.controller["nominal_alpha"] == sc.plant["alpha"]
    assert sc.controller["nominal_inertia"] == sc.plant["inertia"]
    assert sc.controller["nominal_mass"] == 9.5 == sc.plant["mass"]
    assert set(yaml.safe_load(f.read_text())) == {"plant_node", "controller_node"}


@pytest.mark.slow
def test_excite_then_identify_over_dds(tmp_path):
    """twomr excite --simulate records 60 s of excitation in lockstep with encoders on a
    robot unlike the defaults; twomr identify recovers alpha, mu_max and the inertia
    within 5 % and writes a loadable params file; a bag at constant speed exits 2."""
    d = next_domain()
    bag = tmp_path / "exc"
    over = {**TRUE, **ENCODERS}
    args = [a for k, v in over.items() for a in ("-p", f"plant_node.{k}:={v}")]
    r = subprocess.run([str(BIN / "twomr"), "excite", "--simulate", "--duration", "60",
                        "--record", str(bag), *args,
                        "-p", "trajectory_node.excitation_amplitude:=[0.3, 0.3, 1.5]"],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    out = tmp_path / "id" / "identified.yaml"
    r = subprocess.run([str(BIN / "twomr"), "identify", str(bag), "--mass", "9.5",
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    sc = load_scenario(out)
    for k in ("alpha", "mu_max", "inertia"):
        assert sc.plant[k] == pytest.approx(TRUE[k], rel=0.05), (k, r.stdout)
    assert (tmp_path / "id" / "identified_residuals.png").stat().st_size > 1000
    # the same tool on a run at constant speed
    flat = tmp_path / "flat"
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "8",
                        "--record", str(flat), "-p", "trajectory_node.profile:=constant"],
                       env=ros_env(d), capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run([str(BIN / "twomr"), "identify", str(flat), "--mass", "9.5",
                        "--out", str(tmp_path / "flat.yaml")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 2 and "not identifiable" in r.stderr and "alpha" in r.stderr
    assert not (tmp_path / "flat.yaml").exists()
