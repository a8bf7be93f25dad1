"""Controller laws: equivalent control, limits, anti-windup, adaptation."""

import math

import numpy as np
import pytest

from twomr_control import model
from twomr_control.controllers import (AdaptiveGain, PidController, SlidingModeController,
                                       make_controller, switching_function)
from twomr_control.model import NominalModel, RobotParams
from twomr_control.params import defaults

NM = NominalModel.from_params(RobotParams())


def ismc(gain=(0.0, 0.0, 0.0), **kw):
    return SlidingModeController(NM, (4.0, 4.0, 8.0), (0.05, 0.05, 0.6), gain, **kw)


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
    law = AdaptiveGain((100.0,) * 3, (0.0,) * 3, (0.0,) * 3, (1e4,) * 3)
    c = SlidingModeController(NM, (4.0,) * 3, (0.05,) * 3, (50.0, 50.0, 500.0),
                              adaptive=law)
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
    assert (sat(3.0), sat(-3.0), sat(0.25)) == (1.0, -1.0, 0.25)
    assert tanh(0.5) == pytest.approx(math.tanh(0.5))
    assert (sign(0.1), sign(-2.0), sign(0.0)) == (1, -1, 0)
    with pytest.raises(ValueError):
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
    with pytest.raises(ValueError):
        AdaptiveGain((1.0,) * 3, (0.1,) * 3, (2.0,) * 3, (1.0,) * 3)


def test_non_finite_input_is_refused_and_state_kept():
    c = make_controller(defaults("controller_node"))
    c.update((0.01, 0.0, 0.1), (0.05, 0.0, 0.2), 0.005)
    state = (list(c.integral_e), c.a_hat, c.z_d_prev)
    for z, zd, dt in [((math.nan, 0, 0), (0, 0, 0), 0.005), ((0, 0, 0), (0, math.inf, 0), 0.005),
                      ((0, 0, 0), (0, 0, 0), 0.0), ((0, 0, 0), (0, 0, 0), math.nan),
                      ((0, 0), (0, 0, 0), 0.005)]:
        with pytest.raises(ValueError):
            c.update(z, zd, dt)
        assert (c.integral_e, c.a_hat, c.z_d_prev) == state


def test_pid_is_pi_through_b_inverse():
    c = PidController(NM, (2.0,) * 3, (10.0,) * 3)
    out = c.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.01)
    np.testing.assert_allclose(NM.B_hat @ np.array(out.u), (0.2, 0.0, 0.0), atol=1e-12)
    out = c.update((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), 0.01)
    np.testing.assert_allclose(NM.B_hat @ np.array(out.u), (0.2 + 10 * 0.001, 0, 0),
                               atol=1e-12)
    assert out.sigma is None and out.a_hat is None


def test_make_controller_kinds():
    v = defaults("controller_node")
    for kind, cls in (("aismc", SlidingModeController), ("ismc", SlidingModeController),
                      ("pid", PidController)):
        c = make_controller({**v, "controller": kind})
        assert isinstance(c, cls)
    assert make_controller({**v, "controller": "ismc"}).adaptive is None
    assert make_controller(v).a_hat == tuple(v["a_hat_initial"])
