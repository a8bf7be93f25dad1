"""The pose integral (integral_error: pose): its arithmetic, its rules, and what it buys."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from twomr_control.laws import law
from twomr_control.laws.controllers import make_controller
from twomr_control.robot.kinematics import pose_as_published, quaternion_yaw, yaw_quaternion
from twomr_control.laws.pose_integral import PoseIntegral

ROOT = Path(__file__).resolve().parents[1]
KIWI = ROOT / "config" / "kiwi_encoders.yaml"


def test_wrap_angle_lands_in_one_turn_and_keeps_the_angle():
    for a in np.linspace(-40.0, 40.0, 801):
        w = law.wrap_angle(float(a))
        assert -math.pi <= w < math.pi
        assert abs(math.sin(w) - math.sin(a)) < 1e-12 and abs(math.cos(w) - math.cos(a)) < 1e-12
    assert law.wrap_angle(math.pi) == -math.pi and law.wrap_angle(0.0) == 0.0


def test_pose_error_is_the_reference_seen_from_the_robot():
    # the reference 0.3 m ahead and 0.1 m to the left of a robot heading 2 rad
    th = 2.0
    c, s = math.cos(th), math.sin(th)
    pose = (1.0, -2.0, th)
    pose_d = (1.0 + 0.3 * c - 0.1 * s, -2.0 + 0.3 * s + 0.1 * c, th + 0.25 + 4.0 * math.pi)
    E = law.pose_error(pose_d, pose)
    assert E == pytest.approx((0.3, 0.1, 0.25), abs=1e-12)


def test_the_rotation_term_only_turns_the_error():
    """With perfect twist tracking (e = 0) the pose error keeps its length while the
    robot turns: the skew term of dE/dt drops out of d|E|^2/dt (the Lyapunov argument)."""
    z, dt = (0.3, 0.1, 0.8), 0.001
    robot, ref = (0.0, 0.0, 0.0), (0.05, -0.02, 0.0)
    E0 = law.pose_error(ref, robot)
    for _ in range(4000):                       # 3.2 rad of turning
        robot, ref = law.reference_pose_step(robot, z, dt), law.reference_pose_step(ref, z, dt)
    E = law.pose_error(ref, robot)
    assert math.hypot(E[0], E[1]) == pytest.approx(math.hypot(E0[0], E0[1]), rel=1e-9)
    # ... and only turned, by the robot's turn: -w S E_xy is the only term left
    c, s = math.cos(3.2), math.sin(3.2)
    assert E == pytest.approx((c * E0[0] + s * E0[1], c * E0[1] - s * E0[0], 0.0), abs=1e-9)


def test_the_reference_pose_starts_at_the_robot_lags_and_re_anchors():
    pi = PoseIntegral(lag=2)
    pose = (1.0, 2.0, 0.5)
    assert pi.error(pose) == (0.0, 0.0, 0.0)          # starts at the first pose
    z_d = [(0.1, 0.0, 0.0), (0.2, 0.0, 0.0), (0.3, 0.0, 0.0)]
    E = pi.error(pose)
    pi.advance(pose, E, z_d[0], (0.0, 0.0, 0.0), 1.0, False)
    assert pi.pose_d == pytest.approx(pose)           # the rest before the first (lag 2)
    pi.advance(pose, pi.error(pose), z_d[1], (0.0, 0.0, 0.0), 1.0, False)
    assert pi.pose_d == pytest.approx(pose)
    pi.advance(pose, pi.error(pose), z_d[2], (0.0, 0.0, 0.0), 1.0, False)
    c, s = math.cos(0.5), math.sin(0.5)
    assert pi.pose_d == pytest.approx((1.0 + 0.1 * c, 2.0 + 0.1 * s, 0.5))   # z_d[0], 2 late
    E = pi.error(pose)
    assert E == pytest.approx((0.1, 0.0, 0.0))
    # a hold: the robot is pushed away while held; the error is kept, not the pose
    pi.hold()
    moved = (5.0, -1.0, 2.0)
    assert pi.error(moved) == E
    pi.advance(moved, pi.error(moved), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, False)
    assert law.pose_error(pi.pose_d, moved) == pytest.approx(E, abs=1e-12)


def test_a_saturated_step_moves_the_reference_with_the_robot():
    pi = PoseIntegral()
    pose = (0.0, 0.0, 0.0)
    pi.advance(pose, pi.error(pose), (1.0, 0.0, 0.0), (0.2, 0.0, 0.0), 0.5, True)
    assert pi.pose_d == pytest.approx((0.1, 0.0, 0.0))      # the measured twist's way


def _values(**over):
    from twomr_control.parameters.config import load_scenario
    return dict(load_scenario(KIWI).controller, **over)


def test_the_law_refuses_a_pose_integral_it_cannot_hold():
    with pytest.raises(ValueError, match="friction_compensation or disturbance_compensation"):
        make_controller(_values(controller="aismc", integral_error="pose",
                                friction_compensation="none",
                                disturbance_compensation="none"))


def test_the_table_refuses_the_combination_in_one_line():
    from twomr_control.parameters.config import ConfigError, load_scenario
    with pytest.raises(ConfigError, match="integral_error .*friction_compensation or "
                       "disturbance_compensation"):
        load_scenario(ROOT / "config" / "paper_uturn.yaml",
                      overrides={"controller_node": {"integral_error": "pose"}})
    load_scenario(ROOT / "config" / "paper_uturn.yaml", overrides={"controller_node": {
        "integral_error": "pose", "controller": "pid"}})


def test_a_missing_pose_is_refused_without_touching_the_state():
    ctrl = make_controller(_values(controller="aismc", integral_error="pose",
                                   disturbance_compensation="observer"))
    ctrl.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.005, (0.0, 0.0, 0.0))
    before = (ctrl.integral_e, ctrl.a_hat, ctrl.pose_integral.pose_d)
    for bad in (None, (0.0, 0.0), (0.0, math.nan, 0.0)):
        with pytest.raises(ValueError, match="pose"):
            ctrl.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.005, bad)
    assert (ctrl.integral_e, ctrl.a_hat, ctrl.pose_integral.pose_d) == before


def test_the_published_pose_is_the_one_a_reader_gets_back():
    for th in np.linspace(-9.0, 9.0, 181):
        z, w = yaw_quaternion(float(th))
        back = quaternion_yaw(0.0, 0.0, z, w)
        assert pose_as_published((1.0, 2.0, float(th))) == (1.0, 2.0, back)
        assert abs(law.wrap_angle(back - th)) < 1e-14


def _end_error(run, scenario) -> float:
    from twomr_sim.engine.simulator import ideal_path
    _, _, end = ideal_path(scenario)
    return math.hypot(run["x"][-1] - end[0], run["y"][-1] - end[1])


def test_the_pose_integral_ends_on_the_path_where_the_twist_integral_misses_it():
    """kiwi_encoders.yaml without noise: the shipped estimate integral ends 5 mm off the
    U-turn's end; the pose integral with the observer's d_hat ends within 0.5 mm."""
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.engine.simulator import simulate
    stock = load_scenario(KIWI)
    pose = load_scenario(KIWI, overrides={"controller_node": {
        "integral_error": "pose", "disturbance_compensation": "observer"}})
    e_stock, e_pose = (_end_error(simulate(sc, "aismc"), sc) for sc in (stock, pose))
    assert e_stock > 3e-3
    assert e_pose < 5e-4 and e_pose < e_stock / 10.0


@pytest.mark.parametrize("engine", ["numpy", "numba"])
def test_a_batch_with_the_pose_integral_ends_where_the_single_run_ends(engine):
    """The whole 50-s U-turn with twist noise, an observer across 2 periods of delay and
    the pose integral: the batch engines call the single run's pose functions (math's cos
    and sin, the pose read back from its quaternion), and end where simulate() ends.

    Without encoders: with quantized counts, an ulp of difference in the plant (the
    kernel's own sin and cos) can flip one count in 50 s, and the pose integral, which
    reads the simulator's continuous pose, then carries that count to micrometres."""
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.engine.batch import simulate_batch
    from twomr_sim.engine.simulator import simulate
    if engine == "numba":
        pytest.importorskip("numba")
    paper = ROOT / "config" / "paper_uturn.yaml"
    noise = [0.005, 0.005, 0.035]
    over = {"plant_node": {"odom_delay_steps": 2, "odom_twist_noise_std": noise},
            "controller_node": {"integral_error": "pose", "twist_delay_steps": 2,
                                "twist_filter": "observer",
                                "disturbance_compensation": "observer"}}
    sc = load_scenario(paper, overrides=over)
    res = simulate_batch(sc, "aismc", {"noise_seed": np.array([3, 4])}, 2, engine=engine)
    for r, seed in enumerate((3, 4)):
        one = load_scenario(paper, overrides={**over, "plant_node": {
            **over["plant_node"], "noise_seed": seed}})
        run = simulate(one, "aismc")
        assert abs(res["final_x"][r] - run["x"][-1]) < 1e-12, (engine, r)
        assert abs(res["final_y"][r] - run["y"][-1]) < 1e-12, (engine, r)
