"""The paper's claims, as closed-loop properties of config/paper_uturn.yaml.

Each claim is also re-derived here from the raw arrays, so a mistake in the
metrics code cannot make a claim pass.
"""

import numpy as np
import pytest

from twomr_sim.analysis import claims


def _rms(run, col, a, b):
    m = (run["t"] >= a) & (run["t"] < b)
    return float(np.sqrt(np.mean(run[col][m] ** 2)))


@pytest.fixture(scope="module")
def evaluated(paper_runs):
    (_, ma), (_, mi) = paper_runs["aismc"], paper_runs["ismc"]
    return {c.name: c for c in claims.evaluate(ma, mi)}


@pytest.mark.parametrize("name", ["1.vx", "1.vy", "1.w", "2", "3", "4", "5", "6a", "6b"])
def test_claim_holds(evaluated, name):
    c = evaluated[name]
    assert c.holds, f"claim {c.name}: {c.statement}: {c.value:.4g} vs {c.bound:.4g}"


def test_claim1_friction_only_similar_tracking(paper_runs):
    ra, ri = paper_runs["aismc"][0], paper_runs["ismc"][0]
    for ch in ("vx", "vy", "w"):
        assert _rms(ra, "e_" + ch, 2, 15) <= 1.5 * _rms(ri, "e_" + ch, 2, 15) + 1e-3


def test_claim2_disturbance_degrades_ismc(paper_runs):
    ra, ri = paper_runs["aismc"][0], paper_runs["ismc"][0]
    assert _rms(ri, "e_w", 15, 25) >= 5 * _rms(ra, "e_w", 15, 25)


def test_claim3_sliding_variable(paper_runs):
    ra, ri = paper_runs["aismc"][0], paper_runs["ismc"][0]
    m = (ra["t"] >= 20) & (ra["t"] < 25)
    assert np.max(np.abs(ra["sigma_w"][m])) <= np.max(np.abs(ri["sigma_w"][m])) / 5


def test_claim4_no_chattering(paper_runs):
    ra = paper_runs["aismc"][0]
    m = ra["t"] < 50.0
    for w in ("u1", "u2", "u3"):
        assert np.sum(np.abs(np.diff(ra[w][m]))) / 50.0 <= 20.0


def test_claim5_gain_rises_with_disturbance(paper_runs):
    ra = paper_runs["aismc"][0]
    a15 = ra["a_hat_w"][np.searchsorted(ra["t"], 15.0 - 1e-9)]
    m = (ra["t"] >= 15) & (ra["t"] < 25)
    assert np.max(ra["a_hat_w"][m]) >= 1.5 * a15
    assert np.all(np.diff(ra["a_hat_w"]) >= 0)            # 'abs' law never decreases
    assert np.max(ra["a_hat_w"]) <= 60.0                  # a_max clamp


def test_claim6_return_to_start(paper_runs):
    from twomr_control.reference.trajectory import PAPER_UTURN, Profile, integrate_path
    _, xs, ys, _ = integrate_path(Profile(PAPER_UTURN, 50.0), 50.0, 0.001)
    d = {k: np.hypot(r[0]["x"][-1] - xs[-1], r[0]["y"][-1] - ys[-1])
         for k, r in paper_runs.items()}
    assert d["aismc"] <= 0.02 and d["ismc"] >= 3 * d["aismc"]


def test_voltages_within_limit(paper_runs):
    for name, (run, _) in paper_runs.items():
        u = np.stack([run["u1"], run["u2"], run["u3"]])
        assert np.all(np.abs(u) <= 24.0 + 1e-9), name


def test_claims_that_cannot_apply_to_a_feed_forward_variant_are_marked_so(paper_runs):
    """With d_hat fed forward the claims comparing how the laws meet the disturbance are
    not judged, with the reason; the others are judged as for the paper's laws."""
    (_, ma), (_, mi) = paper_runs["aismc"], paper_runs["ismc"]
    plain = {c.name: c for c in claims.evaluate(ma, mi, {"disturbance_compensation": "none"})}
    ff = {c.name: c for c in claims.evaluate(ma, mi, {"disturbance_compensation": "observer"})}
    assert plain == {c.name: c for c in claims.evaluate(ma, mi)}
    for name, c in ff.items():
        if name in ("2", "3", "5", "6b"):
            assert c.holds is None and c.verdict.startswith("not applicable: "), c
            assert "'observer' feeds d_hat forward" in c.verdict
        else:
            assert c == plain[name]
