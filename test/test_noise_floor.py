"""The twist-noise floor: a perfect tracker of a noisy twist, integrated over seeds."""

import math

import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.analysis.noise_floor import noise_floor

from conftest import PAPER_CONFIG


def _constant(vx=0.2, duration=10.0, period=0.01):
    return load_scenario([PAPER_CONFIG], overrides={
        "plant_node": {"step_period": period},
        "trajectory_node": {"profile": "constant", "constant_twist": [vx, 0.0, 0.0],
                            "duration": duration, "publish_period": period}})


def test_without_noise_the_floor_is_zero():
    f = noise_floor(_constant(), [0.0, 0.0, 0.0], seeds=20)
    assert f.p50 == 0.0 and f.p95 == 0.0


def test_forward_noise_alone_gives_the_random_walk_by_hand():
    """Only vx noise on a straight line: the end's error along x is normal with standard
    deviation sigma sqrt(T D) (N samples of sigma T each), so its median |.| is 0.6745 x."""
    sigma, T, D = 0.01, 0.01, 10.0
    f = noise_floor(_constant(duration=D, period=T), [sigma, 0.0, 0.0], seeds=2000)
    assert f.p50 == pytest.approx(0.6745 * sigma * math.sqrt(T * D), rel=0.06)
    assert f.p95 == pytest.approx(1.96 * sigma * math.sqrt(T * D), rel=0.08)


def test_the_paper_u_turn_floor_at_200_hz():
    """Noise [0.005, 0.005, 0.035] at 200 Hz over the 50-s U-turn: about 0.84 cm median
    (p95 1.9) by a prototype with another random stream."""
    sc = load_scenario([PAPER_CONFIG], overrides={"plant_node": {"step_period": 0.005}})
    f = noise_floor(sc, [0.005, 0.005, 0.035])
    assert 0.0075 < f.p50 < 0.0093 and 0.015 < f.p95 < 0.021, f
    assert "end p50 / p95 0.8" in f.describe(0.0112, "x") and "is 1.3" in f.describe(0.0112)
