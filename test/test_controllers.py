"""Controller laws: equivalent control, limits, anti-windup, adaptation."""

import math

import numpy as np
import pytest

from twomr_control.robot import model
from twomr_control.laws.controllers import make_controller
from twomr_control.laws.pid import PidController
from twomr_control.laws.sliding_mode import AdaptiveGain, SlidingModeController, switching_function
from twomr_control.parameters.table import defaults

from model_helpers import CONTROLLER_DEFAULTS as V
from model_helpers import paper_nominal_model

NM = paper_nominal_model()


def ismc(gain=(0.0, 0.0, 0.0), voltage_limit=V["voltage_limit"],
         max_reference_accel=V["max_reference_accel"]):
    return SlidingModeController(NM, (4.0, 4.0, 8.0), (0.05, 0.05, 0.6), gain, "sat", None,
                                 voltage_limit, max_reference_accel)


def nominal_nu_dot(z, u):
    """nu_dot of the nominal model: A_hat nu + c(nu) + B_hat u."""
    return NM.A_hat @ np.asarray(z) + model.transport(z) + NM.B_hat @ np.asarray(u)


def test_equivalent_control_cancels_nominal_model():
    # With no friction/disturbance, u_eq makes nu_dot = z_d_dot + rho e
    # (eq. 17 solved for sigma_dot = 0 when the integral is 0).
    c = ismc(max_reference_accel=(1.0, 1.0, 4.0))
    z = (0.03, -0.01, 0.15)
    z_d = (0.05, 0.0, 0.2)
    out = c.update(z, z_d, 0.005)  # first step: z_d_dot = 0, integral = 0
    rho = np.array([4.0, 4.0, 8.0])
    e = np.array(z_d) - np.array(z)
    np.testing.assert_allclose(nominal_nu_dot(z, out.u), rho * e, atol=1e-12)
    assert out.u_sw == pytest.approx((0.0, 0.0, 0.0))  # G = 0


def test_on_reference_with_zero_error_nominal_acceleration_is_reference_derivative():
    c = ismc(max_reference_accel=(10.0, 10.0, 10.0))
    c.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.01)
    out = c.update((0.01, 0.0, 0.02), (0.01, 0.0, 0.02), 0.01)  # ramp, e = 0
    np.testing.assert_allclose(out.z_d_dot, (1.0, 0.0, 2.0))
    np.testing.assert_allclose(nominal_nu_dot((0.01, 0.0, 0.02), out.u), (1.0, 0.0, 2.0),
                               atol=1e-12)


def test_reference_step_feedforward_is_clipped():
    c = ismc(max_reference_accel=(1.0, 1.0, 4.0))
    c.update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.005)
    out = c.update((0.0, 0.0, 0.0), (0.05, 0.0, 0.2), 0.005)  # steps: 10 and 40 per s^2
    assert out.z_d_dot == (1.0, 0.0, 4.0)


def test_voltage_limit_scales_and_keeps_direction():
    c = ismc(gain=(50.0, 50.0, 500.0), voltage_limit=24.0)
    out = c.update((0.0, 0.0, 0.0), (1.0, 0.5, 2.0), 0.005)
    raw = np.array(out.u_eq) + np.array(out.u_sw)
    assert out.saturated and max(abs(v) for v in out.u) == pytest.approx(24.0)
    np.testing.assert_allclose(np.array(out.u) / out.scale, raw)   # one common factor
    assert np.dot(out.u, raw) / (np.linalg.norm(out.u) * np.linalg.norm(raw)) == \
        pytest.approx(1.0)


def test_voltage_limit_holds_exactly_for_any_ratio_of_command_to_limit():
    # found by hypothesis on CI: limit 8e-270 V against a 9e46 V command made
    # limit / peak a subnormal (~1e-316) with few significant bits, so u * scale
    # overshot the limit.  (u / peak) * limit stays <= limit in floating point.
    c = ismc(voltage_limit=24.0)
    for limit, raw in [(8.046430076997596e-270, (1e-3, -2.5e46, 9.294360225580736e+46)),
                       (24.0, (1e308, -1e308, 3.0)), (0.1, (5e-324, 0.3, -0.2))]:
        c.voltage_limit = limit
        u, saturated, scale = c._limit(raw)
        assert saturated and max(abs(v) for v in u) <= limit
        assert max(abs(v) for v in u) == pytest.approx(limit)


def test_anti_windup_freezes_integral_and_gain_while_saturated():
    law = AdaptiveGain((100.0,) * 3, (0.0,) * 3, (0.0,) * 3, (1e4,) * 3, "abs")
    c = SlidingModeController(NM, (4.0,) * 3, (0.05,) * 3, (50.0, 50.0, 500.0), "sat", law,
                              24.0, (1.0, 1.0, 4.0))
    before = (list(c.integral_e), c.a_hat)
    out = c.update((0.0, 0.0, 0.0), (1.0, 0.5, 2.0), 0.005)
    assert out.saturated
    assert (c.integral_e, c.a_hat) == before
    out = c.update((0.0, 0.0, 0.0), (0.001, 0.0, 0.0), 0.005)
    assert not out.saturated
    assert c.integral_e[0] == pytest.approx(0.001 * 0.005)    # forward Euler
    assert c.a_hat[0] == pytest.approx(50.0 + 100.0 * 0.001 * 0.005)


def test_sliding_variable_uses_integral_of_previous_errors():
    c = ismc()
    c.update((0.0, 0.0, 0.0), (0.01, 0.0, 0.0), 0.1)
    out = c.update((0.0, 0.0, 0.0), (0.01, 0.0, 0.0), 0.1)
    # sigma = e + rho * (e * dt) = 0.01 + 4 * 0.001
    assert out.sigma[0] == pytest.approx(0.014)


def test_switching_functions():
    sat, tanh, sign = (switching_function(k) for k in ("sat", "tanh", "sign"))
    assert (sat(3.0), sat(-3.0), sat(0.25), sat(1.0)) == (1.0, -1.0, 0.25, 1.0)
    # tanh(0.5) = (e - 1) / (e + 1) = 0.4621171572600098 (e^{2 x} form, by hand)
    assert tanh(0.5) == pytest.approx((math.e - 1) / (math.e + 1), rel=1e-15)
    assert tanh(-0.5) == -tanh(0.5) and tanh(20.0) == pytest.approx(1.0, abs=1e-15)
    assert (sign(0.1), sign(-2.0), sign(0.0)) == (1, -1, 0)
    with pytest.raises(ValueError, match="unknown switching function 'relay': use sat, "
                       "tanh or sign"):
        switching_function("relay")


def test_adaptive_laws_dead_zone_clamp_and_decay():
    absl = AdaptiveGain((10.0,) * 3, (0.1,) * 3, (1.0,) * 3, (5.0,) * 3, "abs")
    # three channels, three cases: inside the dead zone, g |sigma| dt, clamp at a_max
    a = absl.step((2.0, 2.0, 4.9), (0.05, -0.5, 10.0), 0.1)
    assert a[0] == 2.0 and a[1] == pytest.approx(2.5) and a[2] == 5.0
    assert absl.step((4.9, 2.0, 2.0), (10.0, 0.0, 0.0), 1.0)[0] == 5.0   # clamp a_max
    pl = AdaptiveGain((10.0,) * 3, (0.1,) * 3, (1.0,) * 3, (5.0,) * 3, "plestan")
    a = pl.step((2.0, 1.001, 2.0), (0.05, 0.05, 0.0), 0.1)
    assert a[0] == pytest.approx(2.0 - 10 * 0.05 * 0.1)                   # comes down
    assert pl.step((1.001, 2.0, 2.0), (0.05, 0.0, 0.0), 1.0)[0] == 1.0    # floor a_min
    with pytest.raises(ValueError, match=r"a_min \(2.0, 2.0, 2.0\) must be <= a_max"):
        AdaptiveGain((1.0,) * 3, (0.1,) * 3, (2.0,) * 3, (1.0,) * 3, "abs")


def test_non_finite_input_is_refused_and_state_kept():
    c = make_controller(defaults("controller_node"))
    c.update((0.01, 0.0, 0.1), (0.05, 0.0, 0.2), 0.005)
    state = (list(c.integral_e), c.a_hat, c.z_d_prev)
    for z, zd, dt in [((math.nan, 0, 0), (0, 0, 0), 0.005), ((0, 0, 0), (0, math.inf, 0), 0.005),
                      ((0, 0, 0), (0, 0, 0), 0.0), ((0, 0, 0), (0, 0, 0), math.nan),
                      ((0, 0), (0, 0, 0), 0.005)]:
        with pytest.raises(ValueError, match="must have 3 entries|must be finite and dt > 0"):
            c.update(z, zd, dt)
        assert (c.integral_e, c.a_hat, c.z_d_prev) == state


def test_pid_is_pi_through_b_inverse():
    c = PidController(NM, (2.0,) * 3, (10.0,) * 3, (0.0,) * 3, 24.0, (1.0, 1.0, 4.0))
    out = c.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.01)
    np.testing.assert_allclose(NM.B_hat @ np.array(out.u), (0.2, 0.0, 0.0), atol=1e-12)
    out = c.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.01)
    np.testing.assert_allclose(NM.B_hat @ np.array(out.u), (0.2 + 10 * 0.001, 0, 0),
                               atol=1e-12)
    assert out.sigma is None and out.a_hat is None


def test_make_controller_kinds():
    v = defaults("controller_node")
    # behaviour, not types: the same input gives each law's own first output
    z, z_d = (0.0, 0.0, 0.0), (0.05, 0.0, 0.2)
    outs = {k: make_controller({**v, "controller": k}).update(z, z_d, 0.005)
            for k in ("aismc", "ismc", "pid")}
    # AISMC and ISMC share u_eq; their switching gains differ: a_hat(0) vs G
    assert outs["aismc"].u_eq == outs["ismc"].u_eq
    assert outs["aismc"].a_hat == tuple(v["a_hat_initial"]) and outs["ismc"].a_hat is None
    # sigma = e on the first step (integral 0); sat(e / delta) on w: 0.2 / 0.6 = 1/3
    acc_sw = np.linalg.solve(NM.B_hat_inv, outs["ismc"].u_sw)
    np.testing.assert_allclose(acc_sw, [1.5 * 1.0, 0.0, 12.0 / 3], atol=1e-12)
    acc_sw = np.linalg.solve(NM.B_hat_inv, outs["aismc"].u_sw)
    np.testing.assert_allclose(acc_sw, [1.0 * 1.0, 0.0, 8.0 / 3], atol=1e-12)
    # PI: Kp e through B_hat^-1, no sigma
    assert outs["pid"].sigma is None and outs["pid"].u_eq == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(NM.B_hat @ np.array(outs["pid"].u), [20 * 0.05, 0, 40 * 0.2],
                               atol=1e-12)


def test_state_extremes_keep_the_gain_range_and_the_largest_integral_term():
    from twomr_control.laws.controller_base import ControlOutput
    from twomr_control.laws.extremes import StateExtremes
    ex = StateExtremes()
    assert ex.as_values()["steps"] == 0 and ex.as_values()["gain_max"] == ""

    def out(e, sigma):
        z = (0.0, 0.0, 0.0)
        return ControlOutput(z, e, sigma, None, z, z, z, False, 1.0, z)
    ex.add((1.0, 2.0, 8.0), out((0.1, 0.0, 0.0), (0.3, -0.5, 0.0)))
    ex.add((3.0, 1.0, 9.0), out((0.0, 0.2, 0.0), (0.1, 0.0, 0.4)))
    ex.add((2.0, 1.5, 7.0), out((0.0, 0.0, 0.0), None))          # PI: no sigma
    assert ex.gain_min == (1.0, 1.0, 7.0) and ex.gain_max == (3.0, 2.0, 9.0)
    assert ex.integral_term_max == pytest.approx((0.2, 0.5, 0.4))
    v = ex.as_values()
    assert v["steps"] == 3 and v["gain_max"] == "[3.0, 2.0, 9.0]"


def _estimated(kind, **kw):
    from twomr_control.laws.estimators import LowPass, TwistObserver
    est = LowPass((5.0, 5.0, 5.0)) if kind == "lowpass" else TwistObserver(
        NM.A_hat.tolist(), NM.B_hat.tolist(), (10.0, 10.0, 10.0))
    return SlidingModeController(NM, (4.0, 4.0, 8.0), (0.05, 0.05, 0.6), (0.0, 0.0, 0.0),
                                 "sat", None, 24.0, (1.0, 1.0, 4.0), estimator=est, **kw)


def test_integral_error_measurement_sums_the_measured_twists_error():
    """The integral is sum (z_d - z) dt of the measurement, whatever the estimate did."""
    z_d, dt = (0.05, 0.0, 0.2), 0.005
    zs = [(0.001 * k, -0.0005 * k, 0.003 * k) for k in range(40)]
    meas, est = _estimated("lowpass", integral_error="measurement"), _estimated("lowpass")
    for z in zs:
        meas.update(z, z_d, dt)
        est.update(z, z_d, dt)
    want = [sum(z_d[i] - z[i] for z in zs) * dt for i in range(3)]
    np.testing.assert_allclose(meas.integral_e, want, rtol=1e-12)
    assert abs(est.integral_e[2] - want[2]) > 1e-3          # the lowpass estimate trails
    with pytest.raises(ValueError, match="integral_error"):
        _estimated("lowpass", integral_error="pose")


def test_disturbance_compensation_subtracts_the_observers_estimate():
    """u_eq differs from the uncompensated law's by exactly B_hat^-1 d_hat."""
    z_d, dt = (0.05, 0.0, 0.2), 0.005
    comp, plain = _estimated("observer", disturbance_compensation=True), _estimated("observer")
    for k in range(30):
        z = (0.002 * k, 0.0, 0.004 * k)        # not what the nominal model predicts
        a, b = comp.update(z, z_d, dt), plain.update(z, z_d, dt)
        d_hat = comp.estimator.d_hat           # the estimate this step's u_eq used
        if k < 29:
            plain.estimator.copy_state(comp.estimator)   # same estimate on both laws
            plain.u_prev = comp.u_prev
    np.testing.assert_allclose(np.array(b.u_eq) - np.array(a.u_eq), NM.B_hat_inv @ d_hat,
                               atol=1e-12)
    assert np.abs(d_hat).max() > 0.1
    from twomr_control.laws.estimators import LowPass
    with pytest.raises(ValueError, match="observer"):
        SlidingModeController(NM, (4.0, 4.0, 8.0), (0.05, 0.05, 0.6), (0.0, 0.0, 0.0),
                              "sat", None, 24.0, (1.0, 1.0, 4.0),
                              estimator=LowPass((5.0, 5.0, 5.0)),
                              disturbance_compensation=True)
