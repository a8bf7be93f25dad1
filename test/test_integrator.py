"""RK4 and the zero-order hold."""

import math

import pytest

from twomr_control.robot.rhs import body_rhs_constants, make_body_rhs
from twomr_sim.engine.integrator import advance, rk4_step, rk4_step6, substeps

from model_helpers import paper_disturbance, paper_robot


def test_rk4_exponential_decay_is_fourth_order():
    # x' = -x: one RK4 step multiplies by 1 - h + h^2/2 - h^3/6 + h^4/24.
    f = lambda t, x, u: (-x[0],)  # noqa: E731
    h = 0.1
    assert rk4_step(f, 0.0, (1.0,), None, h)[0] == pytest.approx(
        1 - h + h ** 2 / 2 - h ** 3 / 6 + h ** 4 / 24, abs=1e-15)
    errs = []
    for n in (10, 20):
        x = (1.0,)
        for i in range(n):
            x = rk4_step(f, i / n, x, None, 1.0 / n)
        errs.append(abs(x[0] - math.exp(-1.0)))
    assert errs[0] / errs[1] == pytest.approx(16, rel=0.1)  # halving h: 2^4


def test_unrolled_step_equals_generic():
    f = make_body_rhs(paper_robot(), paper_disturbance(amplitude=5.0))
    rhs, c = body_rhs_constants(paper_robot(), paper_disturbance(amplitude=5.0))
    x = (0.1, -0.2, 0.3, 0.05, -0.01, 0.2)
    for t in (0.0, 15.5):
        assert rk4_step6(rhs, c, t, x, (3.0, -2.0, 1.0), 1e-3) == pytest.approx(
            rk4_step(f, t, x, (3.0, -2.0, 1.0), 1e-3), abs=1e-15)


def test_substeps():
    assert substeps(0.005, 0.001) == 5
    assert substeps(0.005, 0.002) == 3      # never longer than the step asked for
    assert substeps(0.001, 0.005) == 1
    with pytest.raises(ValueError, match=r"period and step must be > 0, got 0.0, 0.001"):
        substeps(0.0, 0.001)


def test_zero_order_hold_holds_input_and_time():
    # x' = u + t: over [1, 1.5] with u = 2 held: dx = 2 * 0.5 + (1.5^2 - 1) / 2
    f = lambda t, x, u: (u + t,)  # noqa: E731
    x = advance(f, 1.0, (0.0,), 2.0, 0.5, 4)
    assert x[0] == pytest.approx(1.0 + 0.625, abs=1e-12)


def test_plant_noise_can_be_switched_on_and_off():
    from twomr_control.parameters.table import defaults
    from twomr_sim.engine.plant import Plant
    p = Plant(defaults("plant_node"))
    p.step((3.0, -2.0, 1.0))
    exact = p.measure()
    assert exact == ((p.x[0], p.x[1], p.x[2]), (p.x[3], p.x[4], p.x[5]))
    p.set_noise((0.1, 0.1, 0.1), (0.0, 0.0, 0.0))      # twist noise only
    pose, twist = p.measure()
    assert pose == exact[0] and twist != exact[1]
    p.set_noise((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert p.measure() == exact
