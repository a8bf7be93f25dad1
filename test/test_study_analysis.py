"""A study's analysis: bootstrap intervals, the worst run, the rank-regression ranking."""

from __future__ import annotations

import shlex

import numpy as np
import pytest

from twomr_sim.analysis import sobol
from twomr_sim.analysis import study_analysis


def _table(n, seed=0):
    rng = np.random.default_rng(seed)
    return {"mass": rng.uniform(8.0, 11.0, n), "mu_max": rng.uniform(0.2, 0.35, n),
            "odom_twist_noise_std": rng.uniform(0.0, 1.0, (n, 3)),
            "noise_seed": np.arange(n)}


def test_the_ranking_finds_what_moves_a_figure_and_its_sign():
    t = _table(300)
    rng = np.random.default_rng(1)
    # the figure grows with mu_max, falls a little with the noise's yaw part, and is
    # blind to the mass
    y = np.exp(5.0 * t["mu_max"]) - 0.3 * t["odom_twist_noise_std"][:, 2] \
        + 0.01 * rng.standard_normal(300)
    r = study_analysis.rank_regression(study_analysis.parameter_columns(t), y)
    names = list(r["srrc"])
    assert names[0] == "mu_max" and r["srrc"]["mu_max"] > 0.9
    assert names[1] == "odom_twist_noise_std[2]" and r["srrc"][names[1]] < -0.1
    assert abs(r["srrc"]["mass"]) < 0.1 and r["r2"] > 0.9
    assert "noise_seed" not in r["srrc"]
    # too few runs for the regression: said, not guessed
    columns = study_analysis.parameter_columns(_table(4))
    assert study_analysis.rank_regression(columns, np.ones(4)) is None


def test_bootstrap_intervals_hold_the_estimate_and_narrow_with_more_runs():
    rng = np.random.default_rng(2)
    small, large = rng.normal(size=50), rng.normal(size=5000)
    a, b = study_analysis.bootstrap_percentiles(small), study_analysis.bootstrap_percentiles(large)
    for p in (5, 50, 95):
        est, lo, hi = a[p]
        assert lo <= est <= hi
        assert (b[p][2] - b[p][1]) < 0.3 * (hi - lo)
    # the true median (0) inside the large study's interval; seeded: the same twice
    assert b[50][1] < 0.0 < b[50][2]
    assert study_analysis.bootstrap_percentiles(small) == a
    assert study_analysis.bootstrap_percentiles([np.nan]) == {}


def test_the_worst_run_and_its_command():
    assert study_analysis.worst_run([0.1, np.nan, 0.4, 0.2]) == 2
    assert study_analysis.worst_run([np.nan]) is None
    row = {"mass": 9.1, "odom_twist_noise_std": [0.1, 0.0, 0.2], "noise_seed": 7}
    cmd = study_analysis.sim_command(["a b.yaml"], "pid", row, "out/w",
                                     ["trajectory_node.duration:=12.0"])
    assert shlex.split(cmd) == [
        "twomr", "sim", "--params", "a b.yaml", "-p", "trajectory_node.duration:=12.0",
        "-p", "plant_node.mass:=9.1", "-p", "plant_node.odom_twist_noise_std:=[0.1,0.0,0.2]",
        "-p", "plant_node.noise_seed:=7", "--controllers", "pid", "--out", "out/w"]


def test_constant_columns_have_no_rank_and_vectors_split():
    t = {"mass": np.full(10, 9.5), "beta": np.linspace(0.7, 1.3, 10),
         "odom_pose_noise_std": np.column_stack([np.linspace(0, 1, 10), np.zeros(10),
                                                 np.linspace(1, 0, 10)])}
    assert sorted(study_analysis.parameter_columns(t)) == ["beta", "odom_pose_noise_std[0]",
                                                           "odom_pose_noise_std[2]"]
    with pytest.raises(KeyError):
        study_analysis.parameter_columns(t)["mass"]


# ------------------------------------------------------------------ the margin

from twomr_sim.analysis import margin  # noqa: E402
from twomr_sim.analysis.spec import Bound, Spec  # noqa: E402


def test_a_spec_is_parsed_or_refused_in_words():
    assert margin.parse_spec("claims,final_distance<=0.02") == Spec(
        (Bound("final_distance", None, 0.02),), claims=True)
    assert margin.parse_spec(" chattering_max <= 20 ").bounds == (
        Bound("chattering_max", None, 20.0),)
    assert margin.parse_spec("claims,final_distance<=0.02").text() == margin.DEFAULT_SPEC
    for bad in ("", "final_distance<0.02", "speed<=1", "final_distance<=inf",
                "final_distance<=x", "final_distance_p95<=0.02", "final_distance<=-1"):
        with pytest.raises(margin.SpecError, match="--spec"):
            margin.parse_spec(bad)


def test_runs_pass_only_when_every_item_holds():
    figs = {"final_distance": np.array([0.01, 0.03, np.nan, 0.01]),
            "chattering_max": np.array([5.0, 5.0, 5.0, 30.0])}
    spec = margin.parse_spec("claims,final_distance<=0.02,chattering_max<=20")
    assert margin.run_passes(figs, spec).tolist() == [True, False, False, False]
    assert margin.run_passes(figs, spec, [False, True, True, True]).tolist() == \
        [False, False, False, False]


def test_the_scaled_draw_moves_the_same_robots_about_the_nominal_within_limits():
    t = {"mass": np.array([8.0, 11.0]), "odom_twist_noise_std": np.array([[0.0, 0.1, 0.2]] * 2),
         "noise_seed": np.array([3, 4])}
    nominal = {"mass": 9.5, "odom_twist_noise_std": (0.0, 0.0, 0.0)}
    limits = {"mass": (1e-3, 1e4), "odom_twist_noise_std": (0.0, 10.0)}
    assert margin.scaled_table(t, nominal, 0.0, limits)["mass"].tolist() == [9.5, 9.5]
    assert margin.scaled_table(t, nominal, 2.0, limits)["mass"].tolist() == [6.5, 12.5]
    assert margin.scaled_table(t, nominal, 1.0, limits)["noise_seed"].tolist() == [3, 4]
    assert margin.scaled_table(t, {"mass": 9.5, "odom_twist_noise_std": (0.0, 0.0, 0.0)}, 1e4,
                               limits)["mass"].min() >= 1e-3


def test_bisection_brackets_the_factor_where_failures_pass_5_percent():
    def fails(f):                      # 1,000 runs; the failure rate crosses 5 % at 1.7
        return int(round(1000 * min(1.0, 0.05 * (f / 1.7) ** 4))) + (1 if f > 1.7 else 0), \
            1000
    m = margin.find_margin(fails, steps=8)
    lo, hi = m["margin"]
    assert lo <= 1.7 <= hi and hi - lo <= 1.0 / 2 ** 8 + 1e-12
    assert [lv["factor"] for lv in m["levels"]][:3] == [0.0, 1.0, 2.0]
    # a nominal plant that already fails: margin 0, said so
    m = margin.find_margin(lambda f: (10, 100))
    assert m["nominal_fails"] and m["margin"] == (0.0, 0.0) and len(m["levels"]) == 1
    # one that never fails: beyond the largest factor tried
    assert margin.find_margin(lambda f: (0, 100))["beyond"]


def test_the_wilson_interval_of_a_rate_near_5_percent():
    lo, hi = margin.wilson_interval(25, 500)
    assert lo < 0.05 < hi and hi - lo < 0.045
    assert margin.wilson_interval(0, 40)[0] == 0.0 and margin.wilson_interval(40, 40)[1] == 1.0


# ------------------------------------------------------------------ Sobol' (SALib)

SOBOL = pytest.mark.skipif(not sobol.available(),
                           reason="SALib is not installed (requirements/optional.txt)")
SOBOL_RANGES = {
    "mass": ("uniform", {"low": np.array(8.0), "high": np.array(11.0)}),
    "alpha": ("normal", {"mean": np.array(1.0), "std": np.array(0.1)}),
    "beta": ("uniform", {"low": np.array(1.0), "high": np.array(1.0)}),        # constant
    "odom_twist_noise_std": ("uniform", {"low": np.zeros(3),
                                         "high": np.array([0.0, 0.001, 0.01])}),
}
LIMITS = {"alpha": (0.9, 10.0)}


@SOBOL
def test_saltelli_table_varies_what_the_ranges_vary_and_fixes_the_rest():
    from twomr_sim.engine.batch import VECTOR
    table, prob, runs = sobol.sample_table(SOBOL_RANGES, 16, 3, VECTOR, LIMITS)
    assert prob["names"] == ["mass", "alpha", "odom_twist_noise_std[1]",
                             "odom_twist_noise_std[2]"]
    assert prob["dists"] == ["unif", "norm", "unif", "unif"]
    assert runs == 16 * (4 + 2) and all(len(v) == runs for v in table.values())
    assert np.all((table["mass"] >= 8.0) & (table["mass"] <= 11.0))
    assert table["alpha"].min() >= 0.9 and np.ptp(table["alpha"]) > 0    # clipped normal
    assert np.all(table["beta"] == 1.0)
    noise = table["odom_twist_noise_std"]
    assert np.all(noise[:, 0] == 0.0) and noise[:, 1].max() <= 0.001 and np.ptp(noise[:, 2]) > 0
    assert np.unique(table["noise_seed"]).size == 1      # one noise sequence for every run
    again, _, _ = sobol.sample_table(SOBOL_RANGES, 16, 3, VECTOR, LIMITS)
    assert all(np.array_equal(table[k], again[k]) for k in table)


@SOBOL
def test_sobol_indices_split_the_variance_as_the_function_does():
    """y = 3 (mass - 9.5) + 1000 n_w: additive, so S1 = ST = each term's variance share."""
    from twomr_sim.engine.batch import VECTOR
    table, prob, _ = sobol.sample_table(SOBOL_RANGES, 256, 1, VECTOR, {})
    y = 3.0 * (table["mass"] - 9.5) + 1000.0 * table["odom_twist_noise_std"][:, 2]
    v_mass, v_noise = 9.0 * 3.0 ** 2 / 12, 1000.0 ** 2 * 0.01 ** 2 / 12
    r = sobol.indices(prob, y, seed=2)
    assert list(r["st"])[:2] == ["odom_twist_noise_std[2]", "mass"]     # 8.3 > 6.75
    assert r["st"]["mass"] == pytest.approx(v_mass / (v_mass + v_noise), abs=0.05)
    assert r["s1"]["odom_twist_noise_std[2]"] == pytest.approx(v_noise / (v_mass + v_noise),
                                                               abs=0.05)
    assert abs(r["st"]["alpha"]) < 0.02 and r["runs"] == y.size
    y[3] = np.nan                                        # a run without the figure
    assert sobol.indices(prob, y) is None
    assert sobol.indices(prob, np.ones_like(y)) is None  # nothing to split


def test_one_run_gives_percentiles_but_no_interval():
    """Resampling one value would give a zero-width interval: none is reported."""
    out = study_analysis.bootstrap_percentiles([0.01])
    assert out == {5: (0.01, None, None), 50: (0.01, None, None), 95: (0.01, None, None)}
    two = study_analysis.bootstrap_percentiles([0.01, 0.03])
    assert two[50][1] is not None and two[50][1] <= two[50][2]


def test_parameter_labels_name_the_component_and_the_unit():
    name = study_analysis.readable_name
    assert name("odom_twist_noise_std[1]") == "odom_twist_noise_std vy [m/s]"
    assert name("mass") == "mass [kg]"
    assert name("odom_pose_noise_std[2]") == "odom_pose_noise_std theta [rad]"
    assert name("not_a_parameter") == "not_a_parameter"
