"""Omni bases of N wheels: the X-drive, five wheels at unequal angles, and three as before.

model.md section 8: J_b is N x 3, the law uses B_hat's right inverse, the voltage
limit scales all N by one factor, the wheel odometry is the least-squares twist.
The three-wheel results keep their bytes: the hashes below were taken before
N wheels existed (sim of two shipped configs, the numpy batch of two cases).
"""

import hashlib
import math
import subprocess

import numpy as np
import pytest

from twomr_control.laws import law
from twomr_control.parameters.config import ConfigError, load_scenario
from twomr_control.robot.kinematics import body_jacobian, twist_map
from twomr_control.robot.model import NominalModel
from twomr_sim.analysis import metrics
from twomr_sim.engine.batch import simulate_batch
from twomr_sim.engine.plant import Plant
from twomr_sim.engine.simulator import ideal_path, simulate

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env
from test_batch_jit import CASES, TABLE

XDRIVE = PAPER_CONFIG.parent / "xdrive.yaml"
KIWI = PAPER_CONFIG.parent / "kiwi_encoders.yaml"
X_ANGLES = [math.pi / 4 + k * math.pi / 2 for k in range(4)]
#: Five wheels at unequal angles and distances, one motor mounted the other way round.
FIVE = {"wheel_angles": [0.3, 1.4, 2.5, 3.9, 5.2], "wheel_distances": [0.2, 0.18, 0.2, 0.22, 0.2],
        "wheel_signs": [1.0, 1.0, -1.0, 1.0, 1.0],
        "disturbance_direction": [1.0, 1.0, -1.0, 1.0, 1.0],
        "wheel_joint_names": [f"wheel_{i}_joint" for i in range(1, 6)]}
FIVE_NOMINAL = {"nominal_" + k: v for k, v in FIVE.items()
                if k in ("wheel_angles", "wheel_distances", "wheel_signs")}
FIVE_NOMINAL["wheel_joint_names"] = FIVE["wheel_joint_names"]


def _digest(arrays: dict) -> str:
    m = hashlib.sha256()
    for k in sorted(arrays):
        m.update(np.ascontiguousarray(np.asarray(arrays[k], dtype=float)).tobytes())
    return m.hexdigest()[:16]


def _xdrive(**over):
    return load_scenario([str(PAPER_CONFIG), str(XDRIVE)], overrides=over or None)


# ------------------------------------------------------------ three wheels: the same bytes

#: sha256 (first 16 hex digits) of every column of a 17-s run, taken before N wheels.
SIM_HASHES = {(PAPER_CONFIG, "aismc"): "474843b71de4fe15",
              (PAPER_CONFIG, "pid"): "e1feb8c33ca08ff6",
              (KIWI, "ismc"): "88955c16ba2700cf"}
#: The numpy batch's final poses of two cases of test_batch_jit (2 s, four runs).
BATCH_HASHES = {"aismc-real-base": "50af94986f62e9ed",
                "aismc-layout-reference-limits": "e6ae75032505c79e"}


@pytest.mark.parametrize("config, controller", list(SIM_HASHES), ids=lambda v: str(v)[-16:])
def test_three_wheel_runs_keep_their_bytes(config, controller):
    sc = load_scenario(config, overrides={"trajectory_node": {"duration": 17.0}})
    assert _digest(simulate(sc, controller)) == SIM_HASHES[(config, controller)]


@pytest.mark.parametrize("name", list(BATCH_HASHES))
def test_three_wheel_batch_keeps_its_bytes(name):
    path, controller, plant, ctrl = CASES[name]
    sc = load_scenario(path, overrides={"plant_node": plant, "controller_node": ctrl,
                                        "trajectory_node": {"duration": 2.0}})
    b = simulate_batch(sc, controller, TABLE, 4, ideal_end=(0.0, 0.0), engine="numpy")
    keys = ("final_x", "final_y", "final_theta", "final_distance")
    assert _digest({k: b[k] for k in keys}) == BATCH_HASHES[name]


# ------------------------------------------------------------ the law's N-wheel pieces

@pytest.mark.parametrize("angles", [X_ANGLES, FIVE["wheel_angles"]], ids=["x-drive", "five"])
def test_the_right_inverse_gives_the_body_acceleration_asked_for(angles):
    n = len(angles)
    m = NominalModel.from_constants(8.0, 0.16, 0.2, 1.0, 1.0, angles=angles,
                                    distances=[0.0] * n, signs=[1.0] * n)
    assert m.B_hat.shape == (3, n) and m.B_hat_inv.shape == (n, 3)
    np.testing.assert_allclose(m.B_hat @ m.B_hat_inv, np.eye(3), atol=1e-12)
    # least norm: no part of the voltages along the null space of B_hat
    null = np.linalg.svd(m.B_hat)[2][3:]
    np.testing.assert_allclose(null @ m.B_hat_inv, 0.0, atol=1e-12)
    a = (0.3, -0.2, 1.5)
    u = law.wheel_volts(tuple(map(tuple, m.B_hat_inv)), a)
    np.testing.assert_allclose(m.B_hat @ np.array(u), a, atol=1e-12)


def test_the_n_wheel_forms_give_the_three_wheel_numbers_on_three():
    M = tuple(map(tuple, NominalModel.from_constants(9.5, 0.17, 0.17, 1.0, 1.0).B_hat_inv))
    a = (0.123456789, -2.5e-3, 7.75)
    assert law.wheel_volts(M, a) == law.body_volts(M, a)
    for u in [(30.0, -12.0, 5.0), (1.0, 2.0, -3.0), (-1e-300, 24.0, 48.0)]:
        assert law.limit_wheels(u, 24.0) == law.limit(u, 24.0)


def test_the_limit_keeps_the_body_force_direction_on_four_wheels():
    Jb = body_jacobian(0.2, X_ANGLES, [0.0] * 4, [1.0] * 4)
    u = (40.0, -10.0, 25.0, 3.0)
    lim, sat, scale = law.limit_wheels(u, 24.0)
    assert sat and max(abs(x) for x in lim) <= 24.0 and scale == pytest.approx(24.0 / 40.0)
    f, g = Jb.T @ np.array(u), Jb.T @ np.array(lim)
    np.testing.assert_allclose(g / np.linalg.norm(g), f / np.linalg.norm(f), atol=1e-12)


def test_wheel_odometry_of_four_wheels_is_the_least_squares_twist():
    Jb = body_jacobian(0.2, X_ANGLES, [0.0] * 4, [1.0] * 4)
    nu = np.array([0.3, -0.1, 0.7])
    v = Jb @ nu + np.array([1e-3, -2e-3, 0.5e-3, 1.5e-3])     # slip: no twist fits exactly
    np.testing.assert_allclose(twist_map(Jb) @ v, np.linalg.lstsq(Jb, v, rcond=None)[0],
                               atol=1e-14)


# ------------------------------------------------------------ bad layouts, one line, exit 2

@pytest.mark.parametrize("plant, says", [
    ({"wheel_angles": [0.0, 2.0]}, "3 or more"),
    ({"wheel_angles": X_ANGLES}, "4 entries, one per wheel"),
    ({"wheel_angles": [0.0, math.pi, 0.0, math.pi], "wheel_distances": [0.0] * 4,
      "wheel_signs": [1.0] * 4, "disturbance_direction": [1.0] * 4,
      "wheel_joint_names": ["a", "b", "c", "d"]}, "rank 3"),
    ({"wheel_distances": [0.2, -0.1, 0.2]}, "[0, 10]"),
], ids=["two-wheels", "lengths-differ", "all-parallel", "negative-distance"])
def test_bad_layouts_are_refused(plant, says):
    with pytest.raises(ConfigError, match=None) as exc:
        load_scenario(PAPER_CONFIG, overrides={"plant_node": plant})
    assert says in str(exc.value)


@pytest.mark.parametrize("args, says", [
    (["-p", "plant_node.wheel_angles:=[0.0,1.0,2.0,3.0]"], "one per wheel"),
    (["--params", str(PAPER_CONFIG), "--params", str(XDRIVE),
      "-p", "controller_node.nominal_wheel_angles:=[0.0,2.0,4.0]",
      "-p", "controller_node.nominal_wheel_distances:=[0.0,0.0,0.0]",
      "-p", "controller_node.nominal_wheel_signs:=[1.0,1.0,1.0]",
      "-p", "controller_node.wheel_joint_names:=[a,b,c]"], "would send 3 voltages")],
    ids=["lengths-differ", "plant-and-controller-differ"])
def test_a_bad_layout_is_one_line_and_exit_2_on_the_command_line(tmp_path, args, says):
    r = subprocess.run([str(BIN / "twomr"), "sim", "--out", str(tmp_path / "o"), *args],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert says in r.stderr and not (tmp_path / "o").exists()


@pytest.mark.dds
def test_check_driver_names_a_swapped_pair_among_four(tmp_path):
    """plant_node as an X-drive in real time whose motor channels 2 and 4 are swapped (the
    plant's wheels 2 and 4 sit where the config puts 4 and 2): the pushes along the body
    axes name the pair; the stream and dead-man rows pass on four wheels' messages."""
    from ros_helpers import start_node
    from test_check_driver import _assert_failed, assert_rows_pass
    d = next_domain()
    a = [0.7853981633974483, 5.497787143782138, 3.9269908169872414, 2.356194490192345]
    drv = start_node("plant_node", d, tmp_path, PAPER_CONFIG,
                     ros_args=["--params-file", str(XDRIVE), "-p", f"wheel_angles:={a}"])
    try:
        r = subprocess.run([str(BIN / "twomr"), "check-driver", "--params", str(PAPER_CONFIG),
                            "--params", str(XDRIVE)], env=ros_env(d), capture_output=True,
                           text=True, timeout=120)
    finally:
        drv.stop()
    assert "wheels 2 and 4 swapped" in _assert_failed(r, "wiring"), r.stdout
    assert_rows_pass(r, ("odometry rate", "stamps increase", "body vx moves", "dead-man"))


def test_verbs_written_for_three_wheels_refuse_more_in_one_line(tmp_path):
    r = subprocess.run([str(BIN / "twomr"), "commission", "--simulate", "--params",
                        str(PAPER_CONFIG), "--params", str(XDRIVE), "--out", str(tmp_path / "b")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "three-wheel bases only" in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "b").exists()


def test_the_batch_equals_single_runs_on_four_wheels():
    """Per-run plants, noise, encoders, a slewing driver, the observer and the limit."""
    table = {"mass": np.array([8.0, 9.0]), "mu_max": np.array([0.26, 0.34]),
             "odom_twist_noise_std": np.array([[0.0, 0.0, 0.0], [0.001, 0.001, 0.01]]),
             "noise_seed": np.array([0, 11])}
    over = {"trajectory_node": {"duration": 1.5},
            "plant_node": {"encoder_counts_per_rev": 3200, "voltage_slew_rate": 300.0,
                           "disturbance_t_start": 0.5, "disturbance_t_end": 1.0},
            "controller_node": {"twist_filter": "observer", "voltage_limit": 6.0,
                                "friction_compensation": "measured"}}
    b = simulate_batch(_xdrive(**over), "aismc", table, 2)
    for r in range(2):
        plant = dict(over["plant_node"], mass=float(table["mass"][r]),
                     mu_max=float(table["mu_max"][r]), noise_seed=int(table["noise_seed"][r]),
                     odom_twist_noise_std=table["odom_twist_noise_std"][r].tolist())
        run = simulate(_xdrive(**dict(over, plant_node=plant)), "aismc")
        for k, c in (("final_x", "x"), ("final_y", "y"), ("final_theta", "theta")):
            assert abs(b[k][r] - run[c][-1]) <= 1e-9, (r, k)
    with pytest.raises(ValueError, match="three-wheel"):
        simulate_batch(_xdrive(**over), "aismc", table, 2, engine="numba")


# ------------------------------------------------------------ whole runs

def test_the_xdrive_u_turn_ends_within_a_centimetre():
    sc = _xdrive()
    run = simulate(sc, "aismc")
    assert sorted(c for c in run if c.startswith("u")) == ["u1", "u2", "u3", "u4"]
    m = metrics.compute(run, ideal_end=ideal_path(sc)[2])
    assert m["final_distance_to_ideal_end"] < 0.01, m["final_distance_to_ideal_end"]
    assert m["incomplete_rows"] == 0 and len(m["chattering_index"]) == 4


def test_five_wheels_at_unequal_angles_run_with_a_real_base_s_sensors_and_observer():
    sc = load_scenario(KIWI, overrides={
        "plant_node": dict(FIVE, voltage_dead_band=0.2, voltage_slew_rate=300.0,
                           odom_delay_steps=1, odom_twist_noise_std=[0.001, 0.001, 0.005]),
        "controller_node": dict(FIVE_NOMINAL, twist_filter="observer", twist_delay_steps=1,
                                disturbance_compensation="observer",
                                friction_compensation="reference"),
        "trajectory_node": {"duration": 20.0}})
    plant = Plant(sc.plant)
    assert plant.n_wheels == 5 and len(plant.twist_std()) == 3
    run = simulate(sc, "aismc")
    m = metrics.compute(run, ideal_end=ideal_path(sc)[2])
    # noisy, delayed, quantized twist without the pose integral: centimetres, as on three
    assert m["final_distance_to_ideal_end"] < 0.05, m["final_distance_to_ideal_end"]
    assert m["incomplete_rows"] == 0 and len(m["chattering_index"]) == 5
    assert m["max_abs_voltage"] <= sc.controller["voltage_limit"]


def test_xdrive_lockstep_under_resends_and_a_hog_equals_the_offline_run_bit_for_bit(tmp_path):
    """Four wheels through the three nodes, with the races forced: resends every 10 ms, the
    controller paused at random, both cores busy. JointState answers pair with their
    steps (the stale ones dropped, never applied), and the bag reruns exactly."""
    from test_under_load import _lockstep_with_pauses
    from twomr_sim.bags.reader import read_run
    bag, text, pauses = _lockstep_with_pauses(tmp_path, hog=2, params=(PAPER_CONFIG, XDRIVE))
    assert pauses >= 1 and "dropping a stale answer" in text
    dds, info = read_run(bag)
    assert info["wheels"] == 4 and "applied_voltages" in info["source"]
    off = simulate(_xdrive(), "aismc", duration=3.0)
    assert dds["t"].size == off["t"].size == 601
    for c in ("x", "y", "vx", "vy", "w", "u1", "u2", "u3", "u4"):
        assert np.array_equal(dds[c][:-1], off[c][:-1]), c
    # the bag's heading is its quaternion read back by numpy (an ulp from math's)
    assert np.max(np.abs(dds["theta"] - off["theta"])) <= 1e-12
    r = subprocess.run([str(BIN / "twomr"), "rerun", str(bag)], env=ros_env(next_domain()),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and "u4: max |diff| 0.000e+00 V" in r.stdout, r.stdout + r.stderr


def test_the_xdrive_on_mujoco_follows_the_u_turn_s_start():
    """Physics the loop did not assume (rollers, contacts): ten seconds, within a centimetre."""
    pytest.importorskip("mujoco")
    sc = load_scenario([str(PAPER_CONFIG), str(XDRIVE), str(PAPER_CONFIG.parent / "mujoco.yaml")],
                       overrides={"trajectory_node": {"duration": 10.0}})
    run = simulate(sc, "aismc")
    m = metrics.compute(run, ideal_end=ideal_path(sc)[2])
    assert m["final_distance_to_ideal_end"] < 0.01, m["final_distance_to_ideal_end"]


def test_identify_recovers_a_four_wheel_base_within_3_percent():
    """The regression's rows are J_b's range (model.md section 8): with 64-count encoders."""
    from twomr_sim.commissioning.excitation import size_excitation
    from twomr_sim.commissioning.identify import identify
    from twomr_sim.engine.plant import robot_params
    true = {"inertia": 0.21, "alpha": 1.3, "beta": 0.7, "mu_max": 0.2, "k_friction": 800.0}
    J = body_jacobian(0.2, X_ANGLES, [0.0] * 4, [1.0] * 4)
    amp = size_excitation(0.7, J, (0.1, 1.5), 4, 60.0)
    sc = _xdrive(trajectory_node={"profile": "excitation", "duration": 60.0,
                                  "excitation_amplitude": list(amp)},
                 plant_node=dict(true, disturbance_amplitude=0.0, encoder_counts_per_rev=64,
                                 gear_ratio=50.0, wheel_radius=0.05))
    r = simulate(sc, "aismc")
    z = np.column_stack([r["vx"], r["vy"], r["w"]])[:-1]
    u = np.column_stack([r[f"u{i}"] for i in range(1, 5)])[:-1]
    res = identify(r["t"][:-1], z, u, robot_params(sc.plant).body_jacobian(), 8.0, 9.8)
    for k in ("alpha", "mu_max", "inertia"):
        e = res.estimates[k]
        assert e.identifiable and e.value == pytest.approx(true[k], rel=0.03), (k, e)
    assert res.estimates["twist_lag"].value == pytest.approx(0.0025, abs=1e-9)
