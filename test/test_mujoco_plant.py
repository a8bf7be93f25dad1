"""The MuJoCo plant (``physics: mujoco``): its model, its wheel odometry, and the loop on it.

Short runs only: the full U-turn over seeds on MuJoCo is ``make bench``'s
(``bench/study_sim_to_sim.py``).  The model's totals are computed by MuJoCo
itself from the generated MJCF, not by this package's formulas.
"""

import math
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_control.parameters.table import defaults
from twomr_control.robot.mjcf import mjcf, rolling_radius
from twomr_sim.analysis import metrics
from twomr_sim.engine.mujoco_plant import MujocoPlant
from twomr_sim.engine.physics import make_plant
from twomr_sim.engine.plant import Plant
from twomr_sim.engine.simulator import simulate

from conftest import PAPER_CONFIG
from ros_helpers import BIN, next_domain, ros_env

MJ = {"plant_node": {"physics": "mujoco"}}
ROTATED = [math.radians(a) for a in (30.0, 150.0, 270.0)]


def _plant_values(**over) -> dict:
    v = dict(defaults("plant_node"))
    v.update(physics="mujoco", **over)
    return v


def _totals(values) -> tuple:
    """(mass [kg], yaw inertia about the base's origin [kg m^2]) as MuJoCo computes them."""
    m = mujoco.MjModel.from_xml_string(mjcf(values))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    yaw = 0.0
    for b in range(1, m.nbody):
        R = d.ximat[b].reshape(3, 3)
        inertia = R @ np.diag(m.body_inertia[b]) @ R.T
        r = d.xipos[b] - d.xpos[1]
        yaw += inertia[2, 2] + m.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    return float(m.body_subtreemass[1]), yaw


@pytest.mark.parametrize("layout", [{}, {"wheel_angles": ROTATED,
                                         "wheel_distances": [0.15, 0.17, 0.19]}],
                         ids=["paper", "rotated-uneven"])
def test_the_model_weighs_what_the_plant_says(layout):
    v = _plant_values(mass=7.8, inertia=0.12, wheel_mass=0.3, **layout)
    mass, yaw = _totals(v)
    assert mass == pytest.approx(7.8, rel=1e-12)
    assert yaw == pytest.approx(0.12, rel=1e-9)


@pytest.mark.parametrize("n, ripple", [(6, 0.005), (12, 0.0003), (32, 0.00001)])
def test_the_rollers_keep_the_rolling_radius(n, ripple):
    """The axle's height varies by less than 0.5 % of r_w at the fewest rollers the
    table allows (6), 0.03 % at the default 12, and its mean is r_w."""
    r = [rolling_radius(0.05, n, p) for p in np.linspace(0.0, 2 * math.pi / n, 201)]
    assert max(r) - min(r) <= ripple * 0.05
    assert np.mean(r) == pytest.approx(0.05, rel=1e-3)


@pytest.mark.parametrize("u, axis", [((0.0, 9.0, -9.0), 3), ((8.5, 8.5, 8.5), 5)],
                         ids=["translation", "rotation"])
def test_the_body_speed_under_a_constant_voltage_ripples_below_one_percent(u, axis):
    sc = load_scenario(PAPER_CONFIG, overrides=MJ)
    p = make_plant(sc.plant)
    speed = []
    for _ in range(1200):                               # 6 s
        p.step(u)
        speed.append(p.x[axis])
    tail = np.array(speed[600:])
    k = np.arange(tail.size)
    wobble = tail - np.polyval(np.polyfit(k, tail, 3), k)  # the slow rise taken out
    assert abs(tail.mean()) > 0.3
    assert np.ptp(wobble) < 0.01 * abs(tail.mean())


def test_voltages_drive_the_base_as_the_paper_jacobian_says():
    """u = [0, 6, -6] V pushes the paper's base towards -x, equal voltages turn it
    counter-clockwise: the signs of J_b, on a physics nobody here wrote."""
    sc = load_scenario(PAPER_CONFIG, overrides=MJ)
    p = make_plant(sc.plant)
    assert isinstance(p, MujocoPlant)
    for _ in range(200):
        p.step((0.0, 12.0, -12.0))
    x, y, th = p.x[:3]
    assert x < -0.05 and abs(y) < 0.01 * abs(x) and abs(th) < 0.01
    p.reset()
    for _ in range(100):
        p.step((12.0, 12.0, 12.0))
    assert p.x[5] > 1.0 and 0.1 < p.x[2] < math.pi and math.hypot(*p.x[:2]) < 0.005


def test_at_rest_it_stays_and_the_odometry_counts_the_joints():
    sc = load_scenario(PAPER_CONFIG.parent / "kiwi_encoders.yaml", overrides=MJ)
    p = make_plant(sc.plant)
    for _ in range(400):                                   # 2 s at 0 V
        p.step((0.0, 0.0, 0.0))
    assert math.hypot(*p.x[:2]) < 1e-3
    for _ in range(400):
        p.step((6.0, -3.0, 2.0))
    q = p.count_length
    assert q > 0
    assert p.counts == tuple(math.floor(a * p.config.wheel_radius / q)
                             for a in p.wheel_positions)
    pose, twist = p.measure()
    truth = p.x
    # wheel odometry: near the truth, not the truth (the rollers and the contacts move)
    drift = math.hypot(pose[0] - truth[0], pose[1] - truth[1])
    assert 0.0 < drift < 0.01
    assert len({round(v / (q / p.period), 6) % 1 for v in twist}) >= 1


def test_the_paper_plant_is_still_the_default():
    sc = load_scenario(PAPER_CONFIG)
    assert type(make_plant(sc.plant)) is Plant


def test_a_mujoco_run_is_the_same_bytes_twice_and_reports_odometry_apart():
    sc = load_scenario(PAPER_CONFIG, overrides=MJ)
    a = simulate(sc, "aismc", duration=3.0)
    b = simulate(sc, "aismc", duration=3.0)
    for col in a:
        assert np.array_equal(a[col], b[col], equal_nan=True), col
    m = metrics.compute(a, ideal_end=(0.0, 0.0, 0.0))
    assert m["final_distance_against"] == "the true pose"
    assert 0.0 < m["final_odometry_drift"] < 0.005


def test_without_mujoco_a_command_says_what_to_do(tmp_path):
    """A machine without the mujoco package: one line naming the fix, exit 2, no output."""
    (tmp_path / "mujoco.py").write_text("raise ImportError('No module named mujoco')\n")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "twomr_sim.cli", "sim", "-p",
                        "plant_node.physics:=mujoco", "--duration", "1", "--out", str(out)],
                       env={**ros_env(next_domain()), "PYTHONPATH": str(tmp_path)},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert r.stderr.strip().count("\n") == 0 and "requirements/dev.txt" in r.stderr
    assert not out.exists()


@pytest.mark.dds
def test_lockstep_on_mujoco_equals_the_offline_run_and_reruns_exactly(tmp_path):
    from twomr_sim.bags.reader import read_run
    bag = tmp_path / "bag"
    r = subprocess.run([str(BIN / "twomr"), "bringup", "--lockstep", "--duration", "3.0",
                        "--params", str(PAPER_CONFIG), "-p", "plant_node.physics:=mujoco",
                        "--record", str(bag)],
                       env=ros_env(next_domain()), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    dds, _ = read_run(bag)
    off = simulate(load_scenario(PAPER_CONFIG, overrides=MJ), "aismc", duration=3.0)
    assert dds["t"].size == off["t"].size == 601
    for col in ("x", "y", "theta", "vx", "vy", "w", "u1", "u2", "u3"):
        assert np.array_equal(dds[col][:-1], off[col][:-1]), col
    again = subprocess.run([str(BIN / "twomr"), "rerun", str(bag)], capture_output=True,
                           text=True, timeout=120)
    assert again.returncode == 0 and "max |diff| 0.000e+00 V" in again.stdout, \
        again.stdout + again.stderr


def test_twomr_mjcf_writes_the_model_mujoco_loads(tmp_path, capsys):
    from twomr_sim.cli import main
    out = tmp_path / "base.xml"
    assert main(["mjcf", "--params", str(PAPER_CONFIG.parent / "kiwi_encoders.yaml"),
                 "-p", "plant_node.mujoco_rollers:=8", "--out", str(out)]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.njnt == 1 + 3 + 3 * 8 and m.nu == 3
    assert main(["mjcf", "--out", str(out)]) == 2              # exists: --force to replace
    assert "--force" in capsys.readouterr().err
