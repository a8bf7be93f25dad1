"""Kinematics and dynamics of model.md sections 1-3, checked by hand derivations."""

import math

import numpy as np
import pytest

from twomr_control import model
from twomr_control.model import NominalModel

from model_helpers import paper_disturbance, paper_robot

P = paper_robot()
R_O = P.r_o


@pytest.mark.parametrize("theta", [0.0, 0.3, -1.2, 2.9])
def test_body_jacobian_is_world_jacobian_times_rotation(theta):
    # J_b = J(theta) R3(theta) is constant: the theta terms cancel by the
    # angle-sum identities, e.g. row 2: -sin(pi/3 - th) c - cos(pi/3 - th) s
    # = -sin(pi/3) = -sqrt(3)/2.
    np.testing.assert_allclose(model.jacobian(theta, R_O) @ model.rotation(theta),
                               model.body_jacobian(R_O), atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.0])
def test_jacobian_gram_matrix(theta):
    # J_b^T J_b: columns (0, -s3, s3), (1, -1/2, -1/2), (r, r, r):
    # 0 + 3/4 + 3/4 = 3/2; 1 + 1/4 + 1/4 = 3/2; 3 r^2; cross terms
    # s3/2 - s3/2 = 0 and r (0 - s3 + s3) = 0 and r (1 - 1/2 - 1/2) = 0.
    expected = np.diag([1.5, 1.5, 3 * R_O ** 2])
    Jb = model.body_jacobian(R_O)
    np.testing.assert_allclose(Jb.T @ Jb, expected, atol=1e-15)
    J = model.jacobian(theta, R_O)
    np.testing.assert_allclose(J.T @ J, expected, atol=1e-15)


def test_pure_strafe_and_spin_wheel_speeds():
    # Forward vx = 1: wheel 1 drives along +y so it does not turn; wheels 2
    # and 3 see -/+ sqrt(3)/2.
    np.testing.assert_allclose(model.wheel_speeds([1.0, 0, 0], R_O),
                               [0.0, -math.sqrt(3) / 2, math.sqrt(3) / 2], atol=1e-15)
    # Left strafe vy = 1: wheel 1 at full speed, 2 and 3 at -1/2 each.
    np.testing.assert_allclose(model.wheel_speeds([0, 1.0, 0], R_O), [1.0, -0.5, -0.5])
    # Spin w = 1: every rim moves at r_o.
    np.testing.assert_allclose(model.wheel_speeds([0, 0, 1.0], R_O), [R_O] * 3)
    # and back
    np.testing.assert_allclose(model.body_twist([R_O] * 3, R_O), [0, 0, 1.0], atol=1e-15)


def test_friction_law_limits_and_voltage_form():
    # f = (2/(3 pi)) m g mu atan(k v) -> (2/(3 pi)) m g mu (pi/2) = m g mu / 3.
    big = model.friction([1e6, -1e6, 0.0], P)
    limit = P.mass * P.gravity * P.mu_max / 3
    np.testing.assert_allclose(big[:2], [limit, -limit], rtol=1e-6)
    assert big[2] == 0.0
    # slope at 0: (2/(3 pi)) m g mu k
    eps = 1e-9
    slope = model.friction([eps], P)[0] / eps
    assert slope == pytest.approx(P.friction_scale * P.k_friction, rel=1e-6)
    # u_f = f / alpha (eq. 11)
    p2 = paper_robot(alpha=2.5)
    v = np.array([0.01, -0.2, 0.0])
    np.testing.assert_allclose(model.friction_voltage(v, p2), model.friction(v, p2) / 2.5)


def test_motor_force():
    # F = alpha u - beta v (eq. 7)
    p = paper_robot(alpha=2.0, beta=0.5)
    np.testing.assert_allclose(model.motor_force([1, 2, 3], [0.2, 0, -2], p),
                               [2 - 0.1, 4, 6 + 1])


def _world_state(xb):
    """Body state [x, y, th, vx, vy, w] -> world state [x, y, th, xd, yd, thd]."""
    return np.concatenate([xb[:3], model.rotation(xb[2]) @ xb[3:]])


@pytest.mark.parametrize("seed", range(5))
def test_world_and_body_dynamics_agree(seed):
    # d/dt (R^T q_dot) = R^T q_ddot + w [vy, -vx]: the body accelerations must
    # equal the world ones rotated back plus the transport term.
    rng = np.random.default_rng(seed)
    xb = np.concatenate([rng.normal(size=3), rng.normal(scale=0.3, size=3)])
    u = rng.normal(scale=5, size=3)
    n = rng.normal(size=3)
    db = model.body_dynamics(0.0, xb, u, P, n)
    dw = model.world_dynamics(0.0, _world_state(xb), u, P, n)
    np.testing.assert_allclose(db[:3], dw[:3], atol=1e-12)
    R = model.rotation(xb[2])
    nu = xb[3:]
    expected_nu_dot = R.T @ dw[3:] + model.transport(nu)
    np.testing.assert_allclose(db[3:], expected_nu_dot, atol=1e-10)


@pytest.mark.parametrize("t", [1.0, 16.0])
def test_fast_rhs_equals_numpy_body_dynamics(t):
    dist = paper_disturbance(amplitude=5.0)
    f = model.make_body_rhs(P, dist)
    rng = np.random.default_rng(1)
    for _ in range(10):
        x = np.concatenate([rng.normal(size=3), rng.normal(scale=0.2, size=3)])
        u = rng.normal(scale=6, size=3)
        np.testing.assert_allclose(f(t, tuple(x), tuple(u)),
                                   model.body_dynamics(t, x, u, P, dist(t)), atol=1e-12)


def test_disturbance_window_and_direction():
    d = paper_disturbance(amplitude=5.0, t_start=15.0, t_end=25.0)
    assert d(14.999) == (0.0, 0.0, 0.0)
    assert d(25.0) == (0.0, 0.0, 0.0)
    assert d(15.0) == pytest.approx((5 * math.cos(15.0),) * 3)
    # equal wheel forces make a pure yaw torque: d1 + d2 + d3 = 0 in the plane
    acc = model.body_dynamics(0.0, np.zeros(6), np.zeros(3), P, (1.0, 1.0, 1.0))
    assert acc[3] == pytest.approx(0.0, abs=1e-15)
    assert acc[4] == pytest.approx(0.0, abs=1e-15)
    assert acc[5] == pytest.approx(3 * R_O / P.inertia)


def test_nominal_model_matrices():
    nm = NominalModel.from_params(P)
    # A_hat = -beta M^-1 J_b^T J_b = -diag(3 beta/(2m), 3 beta/(2m), 3 beta r^2 / I)
    np.testing.assert_allclose(np.diag(nm.A_hat), [-1.5 / 9.5, -1.5 / 9.5,
                                                   -3 * R_O ** 2 / 0.17])
    np.testing.assert_allclose(nm.B_hat @ nm.B_hat_inv, np.eye(3), atol=1e-12)


def test_nominal_model_is_the_plant_without_friction():
    # With k_friction = 0 (no friction), no disturbance: nu_dot = A nu + c + B u.
    p0 = paper_robot(k_friction=0.0, alpha=1.7, beta=0.8)
    nm = NominalModel.from_params(p0)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = np.concatenate([rng.normal(size=3), rng.normal(scale=0.5, size=3)])
        u = rng.normal(scale=4, size=3)
        nu = x[3:]
        expected = nm.A_hat @ nu + model.transport(nu) + nm.B_hat @ u
        np.testing.assert_allclose(model.body_dynamics(0, x, u, p0)[3:], expected,
                                   atol=1e-12)


def test_paper_eq11_form():
    # M_hat q_ddot + V_hat q_dot = u - u_f with M_hat = (1/alpha) J^-T M and
    # V_hat = (beta/alpha) J  (model.md section 2).
    p = paper_robot(alpha=1.3, beta=0.7)
    rng = np.random.default_rng(4)
    xw = np.concatenate([rng.normal(size=3), rng.normal(scale=0.3, size=3)])
    u = rng.normal(scale=5, size=3)
    J = model.jacobian(xw[2], p.r_o)
    q_ddot = model.world_dynamics(0, xw, u, p)[3:]
    M_hat = np.linalg.inv(J.T) @ np.diag([p.mass, p.mass, p.inertia]) / p.alpha
    V_hat = p.beta / p.alpha * J
    lhs = M_hat @ q_ddot + V_hat @ xw[3:]
    rhs = u - model.friction_voltage(J @ xw[3:], p)
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)
