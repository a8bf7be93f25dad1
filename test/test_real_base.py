"""Unit tier for what a real base adds: wheel layout, encoders, delay, motor driver,
twist estimators and the leaky adaptive law (twomr_msgs_docs/real_base.md,
control_design.md).  Hand derivations in the comments.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from twomr_control.robot import kinematics, model
from twomr_control.robot.rhs import make_body_rhs
from twomr_control.laws.controllers import make_controller
from twomr_control.laws.sliding_mode import AdaptiveGain
from twomr_control.laws.estimators import LowPass, TwistObserver
from twomr_control.parameters.table import ParamError, defaults, validate_node
from twomr_sim.engine.plant import Plant

from conftest import PAPER_CONFIG
from model_helpers import paper_robot

KIWI = PAPER_CONFIG.parent / "kiwi_encoders.yaml"

PLANT = defaults("plant_node")


# ------------------------------------------------------------ wheel layout

def _rad(*deg):
    """Angles in degrees, as the radians the parameters take (REP 103)."""
    return tuple(math.radians(d) for d in deg)


def _row(phi, r, s):
    """Rim speed of a wheel at angle phi, distance r, drive sign s, from first principles:
    its contact point moves at [vx, vy] + w x P = [vx - w r sin(phi), vy + w r cos(phi)];
    the wheel drives along s [-sin(phi), cos(phi)]: v = s (-sin vx + cos vy + r w)."""
    return [-s * math.sin(phi), s * math.cos(phi), s * r]


def test_default_layout_is_the_papers_matrix_bit_for_bit():
    s3 = math.sqrt(3.0) / 2.0
    Jb = kinematics.body_jacobian(0.17)
    assert Jb.tolist() == [[0.0, 1.0, 0.17], [-s3, -0.5, 0.17], [s3, -0.5, 0.17]]
    assert paper_robot().body_jacobian().tolist() == Jb.tolist()


@pytest.mark.parametrize("angles,distances,signs", [
    (_rad(60, 180, 300), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),      # wheel 1 front-left
    (_rad(180, 300, 60), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),      # wheel 1 at the back
    (_rad(0, 120, 240), (0.15, 0.17, 0.19), (1.0, -1.0, 1.0)),   # uneven, wheel 2 inverted
    (_rad(10, 125, 250), (0.0, 0.0, 0.0), (1.0, 1.0, 1.0)),      # not 2 pi/3 apart
])
def test_layout_rows_follow_from_wheel_positions(angles, distances, signs):
    r_o = 0.17
    Jb = kinematics.body_jacobian(r_o, angles, distances, signs)
    expected = [_row(a, d or r_o, s) for a, d, s in zip(angles, distances, signs)]
    np.testing.assert_allclose(Jb, expected, atol=1e-15)


def test_rotated_layout_gives_the_same_robot_relabelled():
    """Wheels at [2 pi/3, 4 pi/3, 0] are the paper's wheels 2, 3, 1: the same rows
    reordered (bit for bit: within 1e-12 rad of k pi/6 the unit vectors are exact)."""
    Jb = kinematics.body_jacobian(0.17)
    assert kinematics.body_jacobian(0.17, _rad(120, 240, 0)).tolist() == Jb[[1, 2, 0]].tolist()


def test_general_layout_rhs_matches_the_numpy_body_dynamics():
    p = paper_robot(wheel_angles=_rad(60, 175, 300), wheel_distances=(0.15, 0.0, 0.2),
                    wheel_signs=(1.0, -1.0, 1.0))
    rhs = make_body_rhs(p, None)
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = rng.normal(size=6) * [1, 1, 3, 0.3, 0.3, 1]
        u = rng.normal(size=3) * 5
        np.testing.assert_allclose(rhs(0.0, tuple(x), tuple(u)),
                                   model.body_dynamics(0.0, x, u, p), rtol=1e-12, atol=1e-12)
        # and the world form, rotated: q_ddot = d/dt (R3 nu)
        xw = np.concatenate([x[:3], kinematics.rotation(x[2]) @ x[3:]])
        acc_w = model.world_dynamics(0.0, xw, u, p)[3:]
        nu_dot = model.body_dynamics(0.0, x, u, p)[3:]
        w = x[5]
        # d/dt (R nu) = R (nu_dot + w [-vy, vx, 0]) and nu_dot carries w [vy, -vx, 0]
        expected = kinematics.rotation(x[2]) @ (nu_dot + w * np.array([-x[4], x[3], 0.0]))
        np.testing.assert_allclose(acc_w, expected, rtol=1e-10, atol=1e-10)


def test_single_wheel_push_of_an_inverted_wheel_goes_the_other_way():
    """From rest, friction off: u on wheel i accelerates along s_i d_i (alpha u / m each)."""
    p = paper_robot(k_friction=0.0, wheel_signs=(1.0, -1.0, 1.0))
    rhs = make_body_rhs(p, None)
    a = rhs(0.0, (0.0,) * 6, (0.0, 1.0, 0.0))
    # d_2 = [-sqrt(3)/2, -1/2]; inverted: +[sqrt(3)/2, 1/2] alpha / m; yaw -alpha r / I
    np.testing.assert_allclose(a[3:], [math.sqrt(3) / 2 / p.mass, 0.5 / p.mass,
                                       -p.r_o / p.inertia], atol=1e-12)


def test_singular_or_unsigned_layouts_are_refused():
    with pytest.raises(ParamError, match="wheel_angles"):
        validate_node("plant_node", {"wheel_angles": [0.0, 0.0, 2.0]})
    with pytest.raises(ParamError, match="wheel_angles"):
        validate_node("controller_node", {"nominal_wheel_angles": [0.0, math.pi, 0.0]})
    with pytest.raises(ParamError, match="1.0 or -1.0"):
        validate_node("plant_node", {"wheel_signs": [1.0, 0.5, 1.0]})


def test_nominal_model_of_a_non_symmetric_layout_couples_the_channels():
    """A_hat = -beta M^-1 J_b^T J_b: with unequal distances the yaw row of
    J_b^T J_b has sum_i r_i d_i != 0, which couples translation and rotation."""
    m = model.NominalModel.from_constants(9.5, 0.17, 0.17, 1.0, 1.0,
                                          distances=(0.15, 0.17, 0.19))
    assert abs(m.A_hat[0, 2]) > 1e-3 and abs(m.A_hat[2, 0]) > 1e-3
    np.testing.assert_allclose(m.B_hat @ m.B_hat_inv, np.eye(3), atol=1e-12)
    paper = model.NominalModel.from_constants(9.5, 0.17, 0.17, 1.0, 1.0)
    assert np.count_nonzero(paper.A_hat - np.diag(np.diag(paper.A_hat))) == 0


# ---------------------------------------------------------------- encoders

def _plant(**over):
    return Plant(validate_node("plant_node", {"disturbance_amplitude": 0.0, **over}))


ENC = dict(encoder_counts_per_rev=64, gear_ratio=50.0, wheel_radius=0.05)


def test_encoder_twist_is_quantized_and_right_on_average():
    """At constant speed the count difference per period alternates between two
    integers whose mean is the true rim speed times T over the count length."""
    p = _plant(initial_twist=[0.05, 0.0, 0.2], mu_max=0.0, beta=0.0, **ENC)
    q = 2 * math.pi * 0.05 / 3200 / 0.005            # one count per period [m/s]
    assert p.count_length == pytest.approx(2 * math.pi * 0.05 / 3200)
    rims = []
    for _ in range(400):
        p.step((0.0, 0.0, 0.0))                        # no force, no friction: coasting
        _, tw = p.measure()
        rims.append(kinematics.body_jacobian(0.17) @ np.array(tw))
    rims = np.array(rims)
    counts = rims / q
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)   # whole counts
    assert len(np.unique(np.round(counts[:, 0]))) >= 2                 # it does quantize
    # summed over 2 s the readings are the wheels' travel, short of it by less than
    # one count (the counts floor the travel)
    short = np.array(p.travel) - rims.sum(axis=0) * 0.005
    assert np.all(short >= -1e-12) and np.all(short < p.count_length)
    # and the travel is the integral of the rim speed: coasting straight at 0.05 m/s
    # with w = 0.2 rad/s, wheel 1's rim speed is vy + r_o w, vy = -0.05 sin(0.2 t)
    # (the body twist turns at -w in the body frame): 2 s give
    # 0.05 (cos(0.4) - 1) / 0.2 + 0.17 * 0.2 * 2
    assert p.travel[0] == pytest.approx(0.05 * (math.cos(0.4) - 1) / 0.2 + 0.068, abs=1e-6)


def test_encoder_noise_level_matches_the_stated_std():
    """twist_std: per wheel var q^2 / 6 (difference of two uniform roundings),
    mapped through J_b^-1; compare with the error measured over a 10-s coast."""
    p = _plant(initial_twist=[0.031, -0.017, 0.13], mu_max=0.0, beta=0.0, **ENC)
    errs = []
    for _ in range(2000):
        p.step((0.0, 0.0, 0.0))
        errs.append(np.array(p.measure()[1]) - np.array(p.x[3:]))
    np.testing.assert_allclose(np.std(errs, axis=0), p.twist_std(), rtol=0.15)


def test_odometry_delay_publishes_the_reading_of_d_steps_ago():
    p = _plant(odom_delay_steps=3, initial_twist=[0.1, 0.0, 0.0])
    states = [p.x]
    for _ in range(10):
        p.step((3.0, -1.0, 2.0))
        states.append(p.x)
    pose, twist = p.measure()
    assert (pose, twist) == (states[-4][:3], states[-4][3:])


def test_motor_driver_dead_band_and_slew():
    p = _plant(voltage_dead_band=0.5, voltage_slew_rate=100.0)   # 0.5 V per 5-ms period
    assert p.actuate((0.3, -0.4, 2.0)) == (0.0, 0.0, 0.5)        # dead band, then slew
    assert p.actuate((0.3, -0.4, 2.0)) == (0.0, 0.0, 1.0)
    assert p.actuate((0.0, -3.0, 0.0)) == (0.0, -0.5, 0.5)


def test_sensor_and_driver_defaults_leave_the_plant_unchanged():
    a, b = _plant(), _plant(odom_delay_steps=0, voltage_slew_rate=0.0)
    for k in range(50):
        a.step((1.0, 2.0, -1.0))
        b.step((1.0, 2.0, -1.0))
    assert a.x == b.x and a.measure() == b.measure() and not a.sensor_model


# -------------------------------------------------------------- estimators

def test_lowpass_step_response_is_the_exact_exponential():
    f = LowPass((10.0, 20.0, 5.0))
    f.update((0.0, 0.0, 0.0), None, 0.005)
    for _ in range(40):
        y = f.update((1.0, 1.0, 1.0), None, 0.005)
    # after 40 periods of 5 ms: 1 - exp(-omega 0.2 s)
    np.testing.assert_allclose(y, [1 - math.exp(-2.0), 1 - math.exp(-4.0),
                                   1 - math.exp(-1.0)], rtol=1e-12)


def _nominal():
    return model.NominalModel.from_constants(9.5, 0.17, 0.17, 1.0, 1.0)


def _simulate_nominal(m, u, d, steps, dt, nu0=(0.0, 0.0, 0.0)):
    """The observer's own model, Euler-stepped: nu += dt (A nu + c(nu) + B u + d)."""
    nu, out = np.array(nu0, float), [np.array(nu0, float)]
    for _ in range(steps):
        vx, vy, w = nu
        nu = nu + dt * (m.A_hat @ nu + np.array([w * vy, -w * vx, 0.0]) + m.B_hat @ u + d)
        out.append(nu)
    return out


def test_observer_error_decays_with_its_double_pole_and_finds_the_disturbance():
    """Per channel the error e = x - x_hat obeys e[k+1] = (I - L H) F e[k] with both
    eigenvalues lambda = exp(-omega dt): from e0 = [0, d] it is k-ish lambda^k."""
    m, dt = _nominal(), 0.005
    u, d = np.array([2.0, -1.0, 0.5]), np.array([0.3, -0.2, 4.0])
    truth = _simulate_nominal(m, u, d, 400, dt)
    obs = TwistObserver(m.A_hat.tolist(), m.B_hat.tolist(), (20.0, 20.0, 20.0))
    est = [obs.update(tuple(truth[0]), None, dt)]
    for k in range(1, 401):
        est.append(obs.update(tuple(truth[k]), tuple(u), dt))
    np.testing.assert_allclose(est[-1], truth[-1], atol=1e-6)
    np.testing.assert_allclose(obs.d_hat, d, rtol=1e-4)
    lam = math.exp(-20.0 * dt)
    # after 200 steps a double pole leaves about 200 lambda^200 (~2e-7) of the start
    assert abs(obs.d_hat[2] - d[2]) < 400 * lam ** 400 * abs(d[2]) + 1e-9
    # the gains put both eigenvalues at lambda (yaw channel, f = 1 + A_ww dt)
    l1, l2 = obs.gains(dt)
    f = 1.0 + m.A_hat[2, 2] * dt
    E = (np.eye(2) - np.array([[l1[2]], [l2[2]]]) @ np.array([[1.0, 0.0]])) @ \
        np.array([[f, dt], [0.0, 1.0]])
    np.testing.assert_allclose(np.linalg.eigvals(E), [lam, lam], atol=1e-6)


def test_observer_has_no_lag_under_a_known_input_where_the_lowpass_trails():
    m, dt = _nominal(), 0.005
    u = np.array([0.0, 0.0, 3.0])                    # a yaw ramp-up under known volts
    truth = _simulate_nominal(m, u, np.zeros(3), 100, dt)
    obs = TwistObserver(m.A_hat.tolist(), m.B_hat.tolist(), (10.0, 10.0, 10.0))
    lp = LowPass((10.0, 10.0, 10.0))
    obs.update(tuple(truth[0]), None, dt)
    lp.update(tuple(truth[0]), None, dt)
    for k in range(1, 101):
        zo = obs.update(tuple(truth[k]), tuple(u), dt)
        zl = lp.update(tuple(truth[k]), tuple(u), dt)
    assert abs(zo[2] - truth[-1][2]) < 1e-9
    assert truth[-1][2] - zl[2] > 0.05 * truth[-1][2]


def test_observer_predicts_across_a_known_delay():
    """Measurements D periods old, exact model: the prediction is the present twist."""
    m, dt, D = _nominal(), 0.005, 4
    us = [np.array([math.sin(0.05 * k), 1.0, 2.0 * math.cos(0.03 * k)]) for k in range(300)]
    nu, truth = np.zeros(3), [np.zeros(3)]
    for u in us:
        vx, vy, w = nu
        nu = nu + dt * (m.A_hat @ nu + np.array([w * vy, -w * vx, 0.0]) + m.B_hat @ u)
        truth.append(nu)
    obs = TwistObserver(m.A_hat.tolist(), m.B_hat.tolist(), (20.0,) * 3, delay_steps=D)
    for k in range(len(us) + 1):
        z = truth[max(0, k - D)]
        est = obs.update(tuple(z), tuple(us[k - 1]) if k else None, dt)
    np.testing.assert_allclose(est, truth[-1], atol=1e-6)


def test_delay_without_the_observer_is_refused():
    with pytest.raises(ParamError, match="twist_delay_steps"):
        validate_node("controller_node", {"twist_delay_steps": 2})


def test_disturbance_compensation_without_the_observer_is_refused():
    with pytest.raises(ParamError, match="disturbance_compensation.*observer"):
        validate_node("controller_node", {"disturbance_compensation": "observer",
                                          "twist_filter": "lowpass"})


# ---------------------------------------------------------- adaptive leakage

def test_leakage_pulls_a_hat_back_to_a_min():
    """a_dot = g |sigma| [|sigma| > eps] - l (a - a_min): inside the dead zone only the
    leak acts, a - a_min shrinks by (1 - l dt) per step: after n steps (1 - l dt)^n."""
    law = AdaptiveGain((100.0,) * 3, (0.1,) * 3, (1.0,) * 3, (50.0,) * 3, "abs",
                       leakage=(2.0, 0.0, 2.0))
    a = (11.0, 11.0, 11.0)
    for _ in range(100):
        a = law.step(a, (0.05, 0.05, 0.05), 0.01)
    assert a[0] == pytest.approx(1.0 + 10.0 * 0.98 ** 100, rel=1e-12)
    assert a[1] == 11.0                                  # no leak: the paper's law holds it
    # outside the dead zone: one step is a + g |s| dt - l (a - a_min) dt
    a1 = law.step((11.0,) * 3, (0.5, 0.5, 0.5), 0.01)
    assert a1[0] == pytest.approx(11.0 + 100 * 0.5 * 0.01 - 2.0 * 10.0 * 0.01, rel=1e-12)


def test_estimator_state_carries_over_a_gain_change_and_restarts_on_hold():
    v = dict(validate_node("controller_node", {"twist_filter": "observer"}))
    c = make_controller(v)
    for k in range(5):
        c.update((0.01 * k, 0.0, 0.0), (0.05, 0.0, 0.0), 0.005)
    c2 = make_controller(dict(v, rho=(5.0, 5.0, 9.0)))
    c2.carry_state_from(c)
    assert c2.estimator.nu_hat == c.estimator.nu_hat and c2.u_prev == c.u_prev
    c2.hold()
    assert c2.estimator.nu_hat is None and c2.u_prev is None
    out = c2.update((0.3, 0.0, 0.0), (0.05, 0.0, 0.0), 0.005)
    assert out.z_hat == (0.3, 0.0, 0.0)                  # restarted at the measurement


def test_paper_robot_replace_of_r_o_moves_the_wheels():
    p = replace(paper_robot(), r_o=0.3)
    assert p.body_jacobian()[0, 2] == 0.3


# ------------------------------------------------ the friction's stiffness and the RK4 step

#: The mismatch study's combined robot: twice the friction, less inertia.
STIFF = {"mass": 12.35, "inertia": 0.119, "alpha": 1.3, "mu_max": 0.52}


def test_the_paper_robot_keeps_its_step_and_a_stiffer_one_gets_a_shorter_one():
    assert Plant(validate_node("plant_node", {})).n_sub == 5              # 1 ms stands
    stiff = Plant(validate_node("plant_node", STIFF))
    assert stiff.h <= model.stable_step(stiff.params) < 0.3e-3 and stiff.n_sub == 19
    free = Plant(validate_node("plant_node", {"mu_max": 0.0, "beta": 0.0}))
    assert free.n_sub == 5                                                 # no friction


def _encoder_heading_drift(monkeypatch, shorten: bool) -> float:
    """Heading [rad] the stiff robot's encoders miss over 10 s of the U-turn's straight."""
    import twomr_sim.engine.plant as plant_module
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.engine.simulator import simulate
    if not shorten:
        monkeypatch.setattr(plant_module, "stable_step", lambda p: math.inf)
    nominal = {f"nominal_{k}": v for k, v in STIFF.items()}
    sc = load_scenario(KIWI, overrides={"plant_node": STIFF, "controller_node": dict(
        nominal, friction_compensation="reference"), "trajectory_node": {"duration": 10.0}})
    r = simulate(sc, "aismc")
    return abs((r["theta"][-1] - r["theta"][0]) - np.sum(r["w"][:-1]) * 0.005)


def test_a_stiff_friction_is_integrated_without_a_numerical_drift(monkeypatch):
    """With a 1-ms RK4 step the stuck wheels' friction of this robot oscillates numerically
    and the robot turns by what its (exact) encoders do not see: 25 mrad in 10 s here."""
    assert _encoder_heading_drift(monkeypatch, shorten=True) < 2e-3
    assert _encoder_heading_drift(monkeypatch, shorten=False) > 10e-3
