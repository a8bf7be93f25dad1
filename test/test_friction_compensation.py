"""Friction compensation (eq. 11's u_f): the formula, its effect, its batch twin.

``friction_compensation`` adds ``u_f = f_hat(v) / alpha_hat`` to a law's output.
Checked here: with the nominal friction equal to the plant's, ``alpha u_f`` is the
model's friction force on the same rim speeds; one step's voltage is the law's
without compensation plus ``u_f``; on the paper's plant it cuts the tracking error
of the friction window; off (the default) nothing changes; the Monte-Carlo batch
runs it as the single-run law does.
"""

import numpy as np
import pytest

from twomr_control.robot import model
from twomr_control.parameters.config import load_scenario
from twomr_control.laws.controllers import make_controller, make_friction_compensation
from twomr_control.parameters.table import defaults, validate_node
from twomr_control.parameters.typed import typed
from twomr_sim.analysis import metrics
from twomr_sim.engine.batch import simulate_batch
from twomr_sim.engine.plant import robot_params
from twomr_sim.engine.simulator import ideal_path, simulate

from conftest import PAPER_CONFIG


def _controller(**over):
    return typed("controller_node", validate_node("controller_node", over))


@pytest.mark.parametrize("z_d", [(0.05, 0.0, 0.2), (-0.1, 0.03, 0.0), (0.0, 0.0, -1.0),
                                 (1e-4, -2e-4, 3e-4)])
def test_alpha_times_u_f_is_the_models_friction_on_the_reference_wheel_speeds(z_d):
    p = robot_params(defaults("plant_node"))
    comp = make_friction_compensation(_controller(friction_compensation="reference"))
    z = (0.3, -0.2, 0.5)                     # not used by the reference variant
    v = p.body_jacobian() @ np.array(z_d)
    np.testing.assert_allclose(p.alpha * np.array(comp.volts(z, z_d)), model.friction(v, p),
                               rtol=1e-12, atol=1e-15)
    measured = make_friction_compensation(_controller(friction_compensation="measured"))
    np.testing.assert_allclose(measured.volts(z_d, z), comp.volts(z, z_d), rtol=1e-15)


def test_the_nominal_constants_set_the_compensation():
    """f_s = (2 / (3 pi)) m g mu_max over alpha: twice mu_max, twice the volts; alpha
    doubled, half; a layout with wheel 1 reversed turns its u_f round."""
    base = dict(friction_compensation="reference")
    z_d = (0.05, 0.0, 0.2)
    u = make_friction_compensation(_controller(**base)).volts(z_d, z_d)
    u2 = make_friction_compensation(_controller(**base, nominal_mu_max=0.52)).volts(z_d, z_d)
    u3 = make_friction_compensation(_controller(**base, nominal_alpha=2.0)).volts(z_d, z_d)
    flip = make_friction_compensation(_controller(
        **base, nominal_wheel_signs=[-1.0, 1.0, 1.0])).volts(z_d, z_d)
    np.testing.assert_allclose(u2, 2 * np.array(u), rtol=1e-12)
    np.testing.assert_allclose(u3, 0.5 * np.array(u), rtol=1e-12)
    assert flip[0] == pytest.approx(-u[0], rel=1e-12) and flip[1:] == pytest.approx(u[1:])
    peak = 9.5 * 9.8 * 0.26 / 3.0           # f_s pi / 2: the wheel's share of m g mu_max
    assert 0.9 * peak < max(abs(x) for x in u) < peak
    assert make_friction_compensation(_controller()) is None           # off by default


@pytest.mark.parametrize("law", ["aismc", "ismc", "pid"])
def test_one_step_is_the_uncompensated_law_plus_u_f(law):
    z, z_d = (0.04, 0.001, 0.18), (0.05, 0.0, 0.2)
    off = make_controller(_controller(controller=law))
    on = make_controller(_controller(controller=law, friction_compensation="reference"))
    a, b = off.update(z, z_d, 0.005), on.update(z, z_d, 0.005)
    uf = on.friction.volts(z, z_d)
    assert not a.saturated and not b.saturated
    np.testing.assert_allclose(b.u, np.array(a.u) + np.array(uf), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.u_sw, a.u_sw, rtol=0, atol=0)      # feedback untouched


def _paper(friction_compensation, controller="aismc"):
    over = {"plant_node": {"disturbance_amplitude": 0.0},
            "controller_node": {"friction_compensation": friction_compensation},
            "trajectory_node": {"duration": 20.0}}
    sc = load_scenario(PAPER_CONFIG, overrides=over)
    run = simulate(sc, controller)
    return run, metrics.compute(run, ideal_path(sc)[2], t_end=20.0)


@pytest.mark.parametrize("controller", ["aismc", "pid"])
def test_compensating_the_paper_plants_friction_cuts_the_tracking_error(controller):
    """A perfect sensor, the nominal friction equal to the plant's: the switching term (or
    the integral) no longer has to carry the friction.  Measured here: AISMC's RMS yaw
    error on [2, 15) s about halves, or better."""
    _, off = _paper("none", controller)
    _, ref = _paper("reference", controller)
    for ch in ("vy", "w"):
        a = off["windows"]["friction"]["rms_e_" + ch]
        b = ref["windows"]["friction"]["rms_e_" + ch]
        assert b < 0.6 * a, (ch, a, b)


@pytest.mark.parametrize("source", ["reference", "measured"])
@pytest.mark.parametrize("controller", ["aismc", "pid"])
def test_the_batch_compensates_as_the_single_run_law(controller, source):
    over = {"controller_node": {"friction_compensation": source},
            "trajectory_node": {"duration": 8.0}}
    table = {"mu_max": np.array([0.26, 0.34, 0.2]), "mass": np.array([9.5, 10.5, 8.5])}
    sc = load_scenario(PAPER_CONFIG, overrides=over)
    b = simulate_batch(sc, controller, table, 3, engine="numpy")
    for r in range(3):
        plant = {"mu_max": float(table["mu_max"][r]), "mass": float(table["mass"][r])}
        run = simulate(load_scenario(PAPER_CONFIG, overrides=dict(over, plant_node=plant)),
                       controller)
        assert abs(run["x"][-1] - b["final_x"][r]) < 1e-9
        assert abs(run["y"][-1] - b["final_y"][r]) < 1e-9
        assert abs(run["theta"][-1] - b["final_theta"][r]) < 1e-9


@pytest.mark.parametrize("controller", ["aismc", "pid"])
def test_the_observer_does_not_take_the_friction_term_for_an_acceleration(controller):
    """The observer predicts with ``u - u_f`` (controller_base.model_input): at the turn's
    reference step u_f jumps by volts per wheel, and fed the whole ``u`` the estimate of a
    frictionless model overshot (|e_w| 0.66 rad/s for a 0.2 rad/s step, the law turned
    the robot backwards to -0.15 rad/s) on this robot with twice the friction."""
    robot = {"mass": 12.35, "inertia": 0.119, "alpha": 1.3, "mu_max": 0.52}
    nominal = {f"nominal_{k}": v for k, v in robot.items()}
    sc = load_scenario(PAPER_CONFIG.parent / "kiwi_encoders.yaml", overrides={
        "plant_node": robot, "trajectory_node": {"duration": 11.0},
        "controller_node": dict(nominal, friction_compensation="reference")})
    r = simulate(sc, controller)
    turn = (r["t"] >= 10.0) & (r["t"] < 11.0)
    assert np.abs(r["e_w"][turn]).max() <= 0.2 + 0.02
    assert r["w"][turn].min() > -0.02
