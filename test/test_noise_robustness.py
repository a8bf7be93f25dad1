"""Closed-loop tier: AISMC on the odometry a real base gives (encoder counts, delay, noise).

Goal, with ``odom_twist_noise_std = [0.003, 0.003, 0.03]`` over several seeds
and with the encoders of config/kiwi_encoders.yaml: AISMC keeps claims 2, 5
and 6a, its a_hat stays below 0.8 a_max in every channel, and its chattering
index is at most the PI baseline's under the same noise with the same twist
estimator; the noise-free paper U-turn with the same controller settings
meets all six claims.  The paper's own settings under the same noise are run
too: the test fails if the problem it fixes were not there (a_hat wound up).
"""

from pathlib import Path

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.analysis import claims, metrics
from twomr_sim.engine.simulator import ideal_path, simulate

ROOT = Path(__file__).resolve().parents[1]
KIWI = ROOT / "config" / "kiwi_encoders.yaml"
PAPER = ROOT / "config" / "paper_uturn.yaml"
NOISE = [0.003, 0.003, 0.03]
GOAL_CLAIMS = ("2", "5", "6a")


def _study(path, plant=None, controller=None):
    """Run AISMC, ISMC and PI on one scenario: ``(scenario, {law: (run, metrics)}, claims)``."""
    sc = load_scenario(path, overrides={"plant_node": dict(plant or {}),
                                        "controller_node": dict(controller or {})})
    _, _, end = ideal_path(sc)
    out = {}
    for law in ("aismc", "ismc", "pid"):
        run = simulate(sc, controller=law)
        out[law] = (run, metrics.compute(run, ideal_end=end, t_end=50.0))
    cl = {c.name: c for c in claims.evaluate(out["aismc"][1], out["ismc"][1])}
    return sc, out, cl


def _a_hat_ratio(sc, m):
    """max a_hat_i / a_max_i per channel."""
    return [m["a_hat"][ch]["max"] / sc.controller["a_max"][i]
            for i, ch in enumerate(("vx", "vy", "w"))]


def _check_goal(sc, runs, cl):
    (run_a, m_a), (_, m_p) = runs["aismc"], runs["pid"]
    for name in GOAL_CLAIMS:
        c = cl[name]
        assert c.holds, f"claim {name}: {c.statement}: {c.value:.4g} vs {c.bound:.4g}"
    ratio = _a_hat_ratio(sc, m_a)
    assert max(ratio) < 0.8, f"a_hat / a_max = {np.round(ratio, 3)}"
    # re-derived from the arrays: the largest total variation per second of a wheel
    # over the 50 s of the profile (the last row is the state at its end)
    chat = []
    for run in (run_a, runs["pid"][0]):
        keep = run["t"] < 50.0 - 1e-9
        span = run["t"][keep][-1] - run["t"][keep][0]
        chat += [float(np.sum(np.abs(np.diff(run[w][keep])))) / span
                 for w in ("u1", "u2", "u3")]
    assert max(chat[:3]) == pytest.approx(max(m_a["chattering_index"]), rel=1e-9)
    assert max(chat[:3]) <= max(chat[3:]), \
        f"chattering AISMC {max(chat[:3]):.1f} V/s > PI {max(chat[3:]):.1f} V/s"
    assert max(m_p["chattering_index"]) == pytest.approx(max(chat[3:]), rel=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_robust_aismc_under_gaussian_twist_noise(seed):
    sc, runs, cl = _study(KIWI, {"encoder_counts_per_rev": 0, "odom_twist_noise_std": NOISE,
                                 "noise_seed": seed})
    _check_goal(sc, runs, cl)


@pytest.mark.parametrize("noise_seed", [None, 0, 1])
def test_robust_aismc_on_the_encoders(noise_seed):
    """The encoders alone (deterministic), and with a little Gaussian noise on top."""
    plant = {} if noise_seed is None else {
        "odom_twist_noise_std": [0.001, 0.001, 0.01], "noise_seed": noise_seed}
    sc, runs, cl = _study(KIWI, plant)
    assert sc.plant["encoder_counts_per_rev"] > 0
    _check_goal(sc, runs, cl)


def test_robust_settings_meet_all_six_claims_without_noise():
    _, _, cl = _study(KIWI, {"encoder_counts_per_rev": 0})
    failed = [f"{c.name} ({c.value:.4g} vs {c.bound:.4g})" for c in cl.values() if not c.holds]
    assert not failed, failed


def test_the_papers_settings_wind_up_under_the_same_noise():
    """What the remedy is for: the paper's law (no estimator, thin layer) integrates
    the noise into a_hat until the clamp and chatters far more than PI."""
    sc, runs, _ = _study(PAPER, {"odom_twist_noise_std": NOISE})
    m_a, m_p = runs["aismc"][1], runs["pid"][1]
    assert max(_a_hat_ratio(sc, m_a)) > 0.99
    assert max(m_a["chattering_index"]) > 2.0 * max(m_p["chattering_index"])


def test_robust_aismc_with_a_delay_slew_and_dead_band():
    """A driver two periods late that slews at 200 V/s with a 0.3 V dead band: the
    observer, told the delay, keeps the goal."""
    sc, runs, cl = _study(KIWI, {"odom_delay_steps": 2, "voltage_slew_rate": 200.0,
                                 "voltage_dead_band": 0.3}, {"twist_delay_steps": 2})
    _check_goal(sc, runs, cl)
