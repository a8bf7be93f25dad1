"""Kinematics and dynamics of model.md sections 1-3, checked by hand derivations."""

import math

import numpy as np
import pytest

from twomr_control.robot import kinematics, model
from twomr_control.robot.model import NominalModel
from twomr_control.robot.rhs import make_body_rhs

from model_helpers import paper_disturbance, paper_robot

P = paper_robot()
R_O = P.r_o


@pytest.mark.parametrize("theta", [0.0, 0.3, -1.2, 2.9])
def test_body_jacobian_is_world_jacobian_times_rotation(theta):
    # J_b = J(theta) R3(theta) is constant: the theta terms cancel by the
    # angle-sum identities, e.g. row 2: -sin(pi/3 - th) c - cos(pi/3 - th) s
    # = -sin(pi/3) = -sqrt(3)/2.
    np.testing.assert_allclose(kinematics.jacobian(theta, R_O) @ kinematics.rotation(theta),
                               kinematics.body_jacobian(R_O), atol=1e-15)


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.0])
def test_jacobian_gram_matrix(theta):
    # J_b^T J_b: columns (0, -s3, s3), (1, -1/2, -1/2), (r, r, r):
    # 0 + 3/4 + 3/4 = 3/2; 1 + 1/4 + 1/4 = 3/2; 3 r^2; cross terms
    # s3/2 - s3/2 = 0 and r (0 - s3 + s3) = 0 and r (1 - 1/2 - 1/2) = 0.
    expected = np.diag([1.5, 1.5, 3 * R_O ** 2])
    Jb = kinematics.body_jacobian(R_O)
    np.testing.assert_allclose(Jb.T @ Jb, expected, atol=1e-15)
    J = kinematics.jacobian(theta, R_O)
    np.testing.assert_allclose(J.T @ J, expected, atol=1e-15)


def test_pure_strafe_and_spin_wheel_speeds():
    # Forward vx = 1: wheel 1 drives along +y so it does not turn; wheels 2
    # and 3 see -/+ sqrt(3)/2.
    np.testing.assert_allclose(kinematics.wheel_speeds([1.0, 0, 0], R_O),
                               [0.0, -math.sqrt(3) / 2, math.sqrt(3) / 2], atol=1e-15)
    # Left strafe vy = 1: wheel 1 at full speed, 2 and 3 at -1/2 each.
    np.testing.assert_allclose(kinematics.wheel_speeds([0, 1.0, 0], R_O), [1.0, -0.5, -0.5])
    # Spin w = 1: every rim moves at r_o.
    np.testing.assert_allclose(kinematics.wheel_speeds([0, 0, 1.0], R_O), [R_O] * 3)
    # and back
    np.testing.assert_allclose(kinematics.body_twist([R_O] * 3, R_O), [0, 0, 1.0], atol=1e-15)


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
    return np.concatenate([xb[:3], kinematics.rotation(xb[2]) @ xb[3:]])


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
    R = kinematics.rotation(xb[2])
    nu = xb[3:]
    expected_nu_dot = R.T @ dw[3:] + model.transport(nu)
    np.testing.assert_allclose(db[3:], expected_nu_dot, atol=1e-10)


@pytest.mark.parametrize("t", [1.0, 16.0])
def test_fast_rhs_equals_numpy_body_dynamics(t):
    dist = paper_disturbance(amplitude=5.0)
    f = make_body_rhs(P, dist)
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
    J = kinematics.jacobian(xw[2], p.r_o)
    q_ddot = model.world_dynamics(0, xw, u, p)[3:]
    M_hat = np.linalg.inv(J.T) @ np.diag([p.mass, p.mass, p.inertia]) / p.alpha
    V_hat = p.beta / p.alpha * J
    lhs = M_hat @ q_ddot + V_hat @ xw[3:]
    rhs = u - model.friction_voltage(J @ xw[3:], p)
    np.testing.assert_allclose(lhs, rhs, atol=1e-10)


# ------------------------------------------------------------------------------------
# Independent derivations: each check below is built from first principles (the wheel
# geometry of model.md section 1 written out from angles, Newton's law for a circle,
# the power balance), not from the model's own matrices, and is shown to fail on the
# mistake it is for: the test applies that mistake to the model as a wrapper (a
# mutant) and asserts that the check rejects it.

from twomr_control.laws.sliding_mode import SlidingModeController  # noqa: E402
from twomr_sim.engine.integrator import rk4_step  # noqa: E402


def _geometry(r_o):
    """Wheel i at angle phi_i = 2 pi (i - 1) / 3, position P_i = r_o (cos, sin),
    drive direction d_i = P_i turned +90 deg = (-sin, cos) (model.md section 1)."""
    phis = [2 * math.pi * i / 3 for i in range(3)]
    P = [(r_o * math.cos(p), r_o * math.sin(p)) for p in phis]
    d = [(-math.sin(p), math.cos(p)) for p in phis]
    return P, d


def _rim_speeds(nu, r_o):
    """Rim speed v_i = d_i . (velocity of the point P_i) = d_i . (v + w x P_i)."""
    P, d = _geometry(r_o)
    vx, vy, w = nu
    return [di[0] * (vx - w * pi[1]) + di[1] * (vy + w * pi[0]) for pi, di in zip(P, d)]


def _friction(v, p):
    """Paper eq. 10 written out: (2 / (3 pi)) m g mu_max atan(k v)."""
    return 2 / (3 * math.pi) * p.mass * p.gravity * p.mu_max * math.atan(p.k_friction * v)


def _circle_voltages(p, v, w):
    """Voltages that hold the body twist (v, 0, w) constant: a circle of radius v / w.

    Newton for a circle: the centripetal force m v w points to the centre, which
    is the body's +y (left) axis for w > 0, and no yaw torque is needed. Wheel
    forces f_i push along d_i, with moment arm r_o about the centre:
    sum f_i d_i = (0, m v w), sum f_i r_o = 0. Each motor then needs
    alpha u_i = f_i + beta v_i + friction(v_i) (eq. 7, eq. 10).
    """
    _, d = _geometry(p.r_o)
    A = np.array([[d[0][0], d[1][0], d[2][0]], [d[0][1], d[1][1], d[2][1]],
                  [p.r_o, p.r_o, p.r_o]])
    f = np.linalg.solve(A, [0.0, p.mass * v * w, 0.0])
    vi = _rim_speeds((v, 0.0, w), p.r_o)
    return [(f[i] + p.beta * vi[i] + _friction(vi[i], p)) / p.alpha for i in range(3)]


def _circle_error(rhs, p, v=0.05, w=0.4, T=2.0, h=1e-3):
    """Distance [m] after T s between the model driven by the circle voltages and the
    closed-form circle x = (v/w) sin(w t), y = (v/w) (1 - cos(w t))."""
    u = _circle_voltages(p, v, w)
    x = (0.0, 0.0, 0.0, v, 0.0, w)
    for k in range(int(round(T / h))):
        x = tuple(rk4_step(rhs, k * h, x, u, h))
    return math.hypot(x[0] - v / w * math.sin(w * T), x[1] - v / w * (1 - math.cos(w * T)))


def _add_to_nu_dot(rhs, extra):
    """A mutant: ``rhs`` with ``extra(x)`` added to the body acceleration."""
    def f(t, x, u):
        out = list(rhs(t, x, u))
        for i, a in enumerate(extra(x, u)):
            out[3 + i] += a
        return tuple(out)
    return f


def _transport(x, sign):
    return (sign * x[5] * x[4], -sign * x[5] * x[3], 0.0)


def _body_rhs_numpy(p):
    return lambda t, x, u: tuple(model.body_dynamics(t, np.array(x), u, p))


def _world_rhs_as_body(p):
    """world_dynamics (which has no transport term) seen in body coordinates."""
    def f(t, x, u):
        R = kinematics.rotation(x[2])
        xw = np.concatenate([x[:3], R @ np.array(x[3:])])
        dw = model.world_dynamics(t, xw, u, p)
        nu_dot = R.T @ dw[3:] + model.transport(x[3:])   # d/dt (R^T q_dot)
        return tuple(np.concatenate([dw[:3], nu_dot]))
    return f


@pytest.mark.parametrize("form", ["fast", "numpy", "world"])
def test_constant_twist_traces_the_closed_form_circle(form):
    """Catches: a flipped or dropped transport term c(nu) in any of the three forms."""
    p = paper_robot()
    rhs = {"fast": make_body_rhs(p, None), "numpy": _body_rhs_numpy(p),
           "world": _world_rhs_as_body(p)}[form]
    assert _circle_error(rhs, p) < 1e-6
    if form != "world":   # (the world form has no c(nu) of its own to mutate)
        flipped = _add_to_nu_dot(rhs, lambda x, u: _transport(x, -2.0))
        dropped = _add_to_nu_dot(rhs, lambda x, u: _transport(x, -1.0))
        assert _circle_error(flipped, p) > 1e-3
        assert _circle_error(dropped, p) > 1e-3


def test_controller_equivalent_control_holds_the_circle():
    """The controller's c(nu): with the nominal model equal to a frictionless plant,
    on the circle (z = z_d, first step, so e = sigma = 0 and z_d_dot = 0) u_eq must
    be exactly the voltages Newton asks for. Catches a flipped or dropped c(nu) in
    eq. 17 (a mutant adds B_hat^-1 of the mistake and is rejected)."""
    p = paper_robot(k_friction=0.0, alpha=1.4, beta=0.6)
    nm = NominalModel.from_params(p)
    c = SlidingModeController(nm, (4.0,) * 3, (0.05,) * 3, (1.0,) * 3, "sat", None, 1e3,
                              (1.0,) * 3)
    z = (0.05, 0.0, 0.4)
    out = c.update(z, z, 0.005)
    need = _circle_voltages(p, 0.05, 0.4)
    np.testing.assert_allclose(out.u, need, atol=1e-12)
    for sign in (-2.0, -1.0):   # flipped, dropped
        wrong = np.array(out.u) + nm.B_hat_inv @ np.array(_transport((0, 0, 0, *z), -sign))
        assert np.max(np.abs(wrong - need)) > 1e-3


def _single_wheel_response(rhs, p, i, u=2.0):
    x0 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    volts = [0.0, 0.0, 0.0]
    volts[i] = u
    return np.array(rhs(0.0, x0, volts)[3:])


def test_each_wheel_pushes_along_its_own_drive_direction():
    """From rest with friction off, u on wheel i alone accelerates the body by
    (alpha u / m) d_i and turns it at alpha u r_o / I (torque arm r_o). Catches a
    wrong wheel order (wheels swapped) and a mirrored layout."""
    p = paper_robot(k_friction=0.0)
    _, d = _geometry(p.r_o)
    rhs = make_body_rhs(p, None)

    def matches(f):
        return all(np.allclose(_single_wheel_response(f, p, i), [
            p.alpha * 2.0 / p.mass * d[i][0], p.alpha * 2.0 / p.mass * d[i][1],
            p.alpha * 2.0 * p.r_o / p.inertia], atol=1e-12) for i in range(3))

    assert matches(rhs) and matches(_body_rhs_numpy(p))
    assert not matches(lambda t, x, u: rhs(t, x, (u[1], u[0], u[2])))     # 1 <-> 2
    assert not matches(lambda t, x, u: rhs(t, x, (u[0], u[2], u[1])))     # mirrored


@pytest.mark.parametrize("seed", range(4))
def test_power_balance_friction_and_damping_take_energy(seed):
    """E = m (vx^2 + vy^2) / 2 + I w^2 / 2; with u = 0 and n = 0 the wheels do the only
    work: dE/dt = sum v_i (-beta v_i - friction(v_i)) < 0 (the transport term does
    no work). Catches a friction (or damping) force with the wrong sign."""
    p = paper_robot()
    rng = np.random.default_rng(seed)
    nu = rng.normal(scale=0.3, size=3)
    x = (0.1, -0.2, 0.7, *nu)
    vi = _rim_speeds(nu, p.r_o)
    expected = sum(v * (-p.beta * v - _friction(v, p)) for v in vi)
    assert expected < 0.0

    def power(f):
        a = f(0.0, x, (0.0, 0.0, 0.0))[3:]
        return p.mass * (nu[0] * a[0] + nu[1] * a[1]) + p.inertia * nu[2] * a[2]

    rhs = make_body_rhs(p, None)
    assert power(rhs) == pytest.approx(expected, rel=1e-9)
    assert power(_body_rhs_numpy(p)) == pytest.approx(expected, rel=1e-9)
    Jb, M_inv = kinematics.body_jacobian(p.r_o), np.diag([1 / p.mass, 1 / p.mass, 1 / p.inertia])
    flipped = _add_to_nu_dot(rhs, lambda x, u: 2 * M_inv @ Jb.T @ model.friction(
        Jb @ np.array(x[3:]), p))
    assert power(flipped) != pytest.approx(expected, rel=1e-3)


def test_the_disturbance_twin_equals_the_disturbance_forces():
    # the numpy batch runs rhs_paper / rhs_layout themselves with this twin: each run's
    # amplitude, frequency and phase, at each run's own sub-step time, at the window's edges
    from twomr_control.robot.rhs import (disturbance_forces, disturbance_forces_arrays,
                                         no_disturbance)
    rng = np.random.default_rng(11)
    n = 400
    f = [rng.normal(0.0, 5.0, n) for _ in range(3)]
    t = rng.uniform(14.0, 26.0, n)
    t[:4] = (15.0, 25.0, np.nextafter(15.0, 0.0), np.nextafter(25.0, 0.0))
    amp, om, ph = rng.uniform(0.0, 6.0, n), rng.uniform(0.5, 2.0, n), rng.uniform(-1, 1, n)
    amp[4:40] = 0.0
    d = (1.0, -0.5, 0.25)
    twin = disturbance_forces_arrays(*f, t, amp, om, ph, 15.0, 25.0, *d)
    for r in range(n):
        one = disturbance_forces(f[0][r], f[1][r], f[2][r], t[r], amp[r], om[r], ph[r],
                                 15.0, 25.0, *d)
        np.testing.assert_array_max_ulp(np.array([twin[j][r] for j in range(3)]),
                                        np.array(one), maxulp=2)   # numpy's cos, libm's
    out = disturbance_forces_arrays(*f, np.full(n, 30.0), amp, om, ph, 15.0, 25.0, *d)
    assert all(o is g for o, g in zip(out, f))          # none acts: the forces as they came
    assert no_disturbance(*f, t, amp, om, ph, 15.0, 25.0, *d) == tuple(f)
