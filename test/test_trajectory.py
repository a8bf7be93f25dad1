"""Reference profiles and the ideal path."""

import math

import numpy as np
import pytest

from twomr_control.reference import trajectory
from twomr_control.parameters.table import defaults
from twomr_control.reference.trajectory import PAPER_UTURN, Profile


def test_paper_uturn_values():
    p = Profile(PAPER_UTURN, 50.0)
    assert p(0.0) == (0.05, 0.0, 0.0)
    assert p(9.999) == (0.05, 0.0, 0.0)
    assert p(10.0) == (0.05, 0.0, 0.2)
    assert p(24.9) == (0.05, 0.0, 0.2)
    assert p(25.0) == (0.05, 0.0, 0.0)
    assert p(35.0) == (0.05, 0.0, 0.2)
    assert p(49.999) == (0.05, 0.0, 0.2)
    assert p(50.0) == (0.0, 0.0, 0.0)   # stops at the end
    assert p(80.0) == (0.0, 0.0, 0.0)


def test_paper_uturn_ideal_end():
    # model.md section 5: ends near (-0.065, 0.081), heading 6.0 rad.
    # Closed form: straight 0.5 m; arc radius 0.25 over 3 rad; straight 0.5 m
    # along heading 3; arc over 3 rad.
    p = Profile(PAPER_UTURN, 50.0)
    _, xs, ys, ths = trajectory.integrate_path(p, 50.0, 0.01)
    r = 0.25
    x, y = 0.5, 0.0
    x, y = x + r * math.sin(3.0), y + r * (1 - math.cos(3.0))
    x, y = x + 0.5 * math.cos(3.0), y + 0.5 * math.sin(3.0)
    x, y = x + r * (math.sin(6.0) - math.sin(3.0)), y + r * (math.cos(3.0) - math.cos(6.0))
    assert (xs[-1], ys[-1], ths[-1]) == pytest.approx((x, y, 6.0), abs=1e-9)
    assert (x, y) == pytest.approx((-0.065, 0.081), abs=1e-3)


def test_accel_limit_makes_reference_continuous():
    p = Profile(PAPER_UTURN, 50.0, accel_limit=(0.1, 0.1, 0.4))
    assert p(0.0) == (0.0, 0.0, 0.0)                     # from rest
    assert p(0.25)[0] == pytest.approx(0.025)            # ramp 0.1 m/s^2
    assert p(1.0)[0] == pytest.approx(0.05)
    assert p(10.25)[2] == pytest.approx(0.1)             # 0.4 rad/s^2
    assert p.derivative(10.25) == pytest.approx((0.0, 0.0, 0.4))
    assert p.derivative(12.0) == (0.0, 0.0, 0.0)
    ts = [i * 0.001 for i in range(52000)]
    vals = [p(t) for t in ts]
    jumps = max(abs(a[c] - b[c]) for a, b in zip(vals, vals[1:]) for c in range(3))
    assert jumps <= 0.4 * 0.001 + 1e-12


def test_segments_and_constant_profiles_from_params():
    v = defaults("trajectory_node")
    seg = trajectory.from_params({**v, "profile": "segments", "duration": 6.0,
                                  "segments": (1.0, 0.1, 0.2, 0.3, 4.0, 0.0, -0.1, 0.0)})
    assert seg(0.5) == (0.0, 0.0, 0.0)                  # before the first segment
    assert seg(2.0) == (0.1, 0.2, 0.3)
    assert seg(5.0) == (0.0, -0.1, 0.0)
    assert seg(6.0) == (0.0, 0.0, 0.0)
    const = trajectory.from_params({**v, "profile": "constant", "duration": 3.0,
                                    "constant_twist": (0.0, 0.1, 0.0)})
    assert const(2.9) == (0.0, 0.1, 0.0) and const(3.0) == (0.0, 0.0, 0.0)


def test_loop_repeats():
    p = Profile(PAPER_UTURN, 50.0, loop=True)
    assert p(60.0) == p(10.0) and p(50.0) == p(0.0)


def test_bad_profiles():
    with pytest.raises(ValueError, match=r"start times must increase strictly: \[1.0, 1.0\]"):
        Profile([(1.0, 0, 0, 0), (1.0, 0, 0, 0)], 5.0)
    with pytest.raises(ValueError, match=r"duration must be > 0 s, got 0.0"):
        Profile([(0.0, 0, 0, 0)], 0.0)


@pytest.mark.parametrize("t_start,t_end", [(0.0, 50.0), (-0.7, 63.3), (12.34, 40.0)])
def test_the_ideal_path_of_a_steady_profile_is_the_stage_by_stage_one(t_start, t_end):
    """Read once per cut (and integrated over arrays), a profile without acceleration
    limit or loop gives the same path as when every RK4 stage asks it: bit for bit
    where numpy's sin and cos are the C library's (this machine's); an AVX-512 build
    of numpy may use its own, within an ulp, which 1e-12 m over 50,000 steps bounds."""
    p = Profile(PAPER_UTURN + ((42.0, 0.03, -0.02, -0.1),), 50.0)
    assert p.steady_between_breakpoints

    class AskEveryStage:                 # the same profile, seen without the property
        breakpoints = p.breakpoints

        def __call__(self, t):
            return p(t)
    got = trajectory.integrate_path(p, t_end, 0.001, (0.1, -0.2, 0.3), t_start)
    want = trajectory.integrate_path(AskEveryStage(), t_end, 0.001, (0.1, -0.2, 0.3), t_start)
    assert got[0] == want[0] and [len(c) for c in got] == [len(c) for c in want]
    for g, w in zip(got[1:], want[1:]):
        assert np.max(np.abs(np.subtract(g, w))) <= 1e-12
    th = np.array(want[3])
    same_trig = all(np.array_equal(f(th), [g(v) for v in th])
                    for f, g in ((np.cos, math.cos), (np.sin, math.sin)))
    if same_trig:
        assert got == want
    assert not Profile(PAPER_UTURN, 50.0, accel_limit=(0.1, 0.0, 0.0)).steady_between_breakpoints
    assert not Profile(PAPER_UTURN, 50.0, loop=True).steady_between_breakpoints


def test_an_excitation_with_a_rest_is_zero_then_the_same_multisine_shifted():
    from twomr_control.parameters.table import ParamError, validate_node
    args = ((0.2, 0.1, 0.8), (0.1, 1.5), 4)
    plain = trajectory.Excitation(*args, 10.0)
    rested = trajectory.Excitation(*args, 13.0, rest=3.0)
    assert all(rested(0.005 * i) == (0.0, 0.0, 0.0) for i in range(600))     # [0, 3) s
    for i in range(2000):                        # the rest of it: the plain one, shifted
        t = 0.005 * i
        assert rested(t + 3.0) == pytest.approx(plain(t), abs=1e-12)
    assert rested(13.0) == (0.0, 0.0, 0.0) and rested.duration == 13.0
    assert rested.breakpoints == (3.0, 13.0)
    p = dict(defaults("trajectory_node"), profile="excitation", duration=13.0,
             excitation_rest=3.0)
    assert trajectory.from_params(p)(3.5) == trajectory.Excitation(
        p["excitation_amplitude"], p["excitation_band"], p["excitation_tones"], 10.0)(0.5)
    with pytest.raises(ParamError, match="excitation_rest is 10 s"):
        validate_node("trajectory_node", {"profile": "excitation", "duration": 13.0,
                                          "excitation_rest": 10.0})
