"""``twomr tune`` and ``twomr commission``: derived settings, verification, bad input.

The identification comes from a simulated excitation of the heavy kiwi base
(config/kiwi_heavy.yaml over kiwi_encoders.yaml), as twomr commission makes it.
"""

import json
import re
import subprocess

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_sim.analysis.spec import Bound, Spec
from twomr_sim.commissioning.identification_report import report_json
from twomr_sim.commissioning import loop, tuner, tuning, verification
from twomr_sim.commissioning.identified_params import params_yaml

from conftest import PAPER_CONFIG
from ros_helpers import BIN

KIWI = PAPER_CONFIG.parent / "kiwi_encoders.yaml"
HEAVY = PAPER_CONFIG.parent / "kiwi_heavy.yaml"
ROBOT = [str(KIWI), str(HEAVY)]


def twomr(*args, timeout=600):
    return subprocess.run([str(BIN / "twomr"), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout)


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """ID.yaml and ID.json of 60 s of the heavy base's excitation."""
    d = tmp_path_factory.mktemp("ident")
    sc, run = loop.excite(ROBOT, 60.0)
    res, val = loop.identify_run(sc, run, sc.plant["mass"])
    (d / "id.yaml").write_text(params_yaml(res, "test"))
    (d / "id.json").write_text(report_json(res, val, "test"))
    return d / "id.yaml"


def _params(args):
    return [a for f in ROBOT for a in ("--params", f)] + list(args)


def test_tune_writes_a_complete_params_file_with_every_reason(identified, tmp_path):
    out = tmp_path / "tuned.yaml"
    r = twomr("tune", "--identified", identified,
              *_params(["--out", out, "--verify-runs", "0"]))
    assert r.returncode == 0, r.stderr
    assert "twist-noise floor (a perfect tracker of the measured twist" in r.stdout, r.stdout
    text = out.read_text()
    assert "# Twist-noise floor" in text
    sc = load_scenario(out)                       # complete: it loads on its own
    ident = tuning.Identified.from_json(json.loads(identified.with_suffix(".json")
                                                   .read_text()))
    c = sc.controller
    assert c["nominal_inertia"] == pytest.approx(ident.values["inertia"], rel=1e-5)
    assert c["nominal_mu_max"] == pytest.approx(ident.values["mu_max"], rel=1e-5)
    assert (c["friction_compensation"], c["twist_filter"], c["integral_error"],
            c["disturbance_compensation"]) == ("reference", "observer", "measurement",
                                               "observer")
    assert sc.plant["mu_max"] == pytest.approx(ident.values["mu_max"], rel=1e-9)
    for choice in tuning.derive(ident, load_scenario(ROBOT).controller,
                                load_scenario(ROBOT).plant, 5.0):
        assert f"    # {choice.reason}\n    {choice.name}:" in text, choice.name
    # the yaw bound is the disturbance's 3 x 5 N x r_o / I (21 rad/s^2) and a_max covers it
    assert 1.5 * 21.0 < c["a_max"][2] < 1.5 * 22.5
    assert c["ismc_gain"][2] < 0.1 * c["a_max"][2]         # ISMC: friction only


@pytest.mark.parametrize("bandwidth,rho_scale,layer", [(10.0, 1.0, 1.0), (5.0, 2.0, 1.0),
                                                       (10.0, 4.0, 1.0), (5.0, 4.0, 0.5)])
def test_the_layer_gain_is_at_least_rho_and_its_noise_gain_at_most_pis(
        identified, bandwidth, rho_scale, layer):
    """a_min / delta = layer x rho (1: the integral's poles together; the search's 0.5 in
    translation), a_max / delta + rho <= Kp_PI."""
    ident = tuning.Identified.from_json(json.loads(identified.with_suffix(".json")
                                                   .read_text()))
    base = load_scenario(ROBOT)
    c = tuning.as_overrides(tuning.derive(ident, base.controller, base.plant, 5.0, bandwidth,
                                          rho_scale, layer_ratio=layer))
    rho, delta = np.array(c["rho"]), np.array(c["delta"])
    kp = np.array(base.controller["pid_kp"], float)
    room = np.maximum(kp - rho, rho)
    assert c["twist_filter_bandwidth"] == [bandwidth] * 3
    assert rho[0] == pytest.approx(bandwidth * tuning.RHO_RATIO[0] * rho_scale)
    assert rho[2] == pytest.approx(bandwidth * tuning.RHO_RATIO[2])
    gain_min = np.array(c["a_min"]) / delta
    ratio = np.array([layer, layer, tuning.LAYER_GAIN_RATIO])
    np.testing.assert_allclose(gain_min, np.minimum(ratio * rho, room), rtol=1e-3)
    assert np.all(np.array(c["a_hat_initial"]) >= np.array(c["a_min"]))
    assert np.all(np.array(c["a_max"]) >= np.array(c["a_hat_initial"]))
    # the noise rule: at its largest gain the law's gain on the noise is room + rho at most
    assert np.all(np.array(c["a_max"]) / delta <= room * (1 + 1e-3))
    assert np.all(np.array(c["ismc_gain"]) <= np.array(c["a_hat_initial"]))   # friction's


def test_tune_verifies_and_exits_1_when_the_spec_is_missed(identified, tmp_path):
    short = tmp_path / "short.yaml"
    short.write_text("trajectory_node:\n  ros__parameters:\n    duration: 12.0\n")
    out = tmp_path / "tuned.yaml"
    r = twomr("tune", "--identified", identified, "--params", KIWI, "--params", HEAVY,
              "--params", short, "--out", out, "--verify-runs", "1", "--workers", "1",
              "--spec", "final_distance_p95<=0.0")
    assert r.returncode == 1, r.stderr
    assert "miss the spec" in r.stdout and "final_distance_p95<=0" in r.stdout
    text = out.read_text()
    assert "# MISSES THE SPEC" in text and "# Verified by 1 runs per law" in text
    assert "observer 10 rad/s, rho x 1, layer 1:" in r.stdout
    assert "observer 5 rad/s, rho x 3, layer 0.5:" in r.stdout
    assert "rho x 2.5, layer 0.5" not in r.stdout         # the lower floor from x 3 on
    assert "the paper's claims hold in" in r.stdout
    # PI verified on each bandwidth's own observer (every law's in the tuned file)
    pi = set(re.findall(r"observer (\S+) rad/s, rho x 1, layer 1: .*\(PI p50 (\S+),", r.stdout))
    assert len(pi) == 2 and len({v for _, v in pi}) == 2, pi


def test_a_candidate_with_no_room_to_adapt_is_not_tried(identified):
    """rho up to Kp_PI / 2: a_max / delta + rho <= Kp_PI leaves a_max at a_min (pinned)."""
    ident = tuning.Identified.from_json(json.loads(identified.with_suffix(".json")
                                                   .read_text()))
    base = load_scenario(ROBOT)
    kp = base.controller["pid_kp"][0]
    for scale, pinned in ((1.0, []), (kp / 2 / (5.0 * tuning.RHO_RATIO[0]), ["vx", "vy"])):
        cand = tuning.derive(ident, base.controller, base.plant, 5.0, 5.0, scale)
        assert tuner.pinned_axes(cand) == pinned, scale


def _bad_json(tmp_path, identified, edit):
    doc = json.loads(identified.with_suffix(".json").read_text())
    edit(doc)
    (tmp_path / "bad.yaml").write_text(identified.read_text())
    (tmp_path / "bad.json").write_text(json.dumps(doc))
    return tmp_path / "bad.yaml"


@pytest.mark.parametrize("case,message", [
    ("no json", "no bad.json beside it"),
    ("not identify's", "not twomr identify's JSON"),
    ("out of range", "inertia"),
    ("spec", "--spec item 'final_distance<=1': accepted FIGURE_p50<=NUMBER or "
             "FIGURE_p95<=NUMBER with FIGURE one of final_distance, chattering, a_hat_ratio, "
             "a_hat_ratio_vx, a_hat_ratio_vy, a_hat_ratio_w"),
    ("out", "expected a .yaml file name"),
    ("noise bag", "--noise-from"),
    ("inverted interval", "estimates.alpha: the interval [1.4, 1.2] must be finite and hold"),
    ("no beta", "estimates.beta is missing"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(identified, tmp_path, case,
                                                            message):
    ident, out, extra = identified, tmp_path / "tuned.yaml", []
    if case == "no json":
        (tmp_path / "bad.yaml").write_text(identified.read_text())
        ident = tmp_path / "bad.yaml"
    elif case == "not identify's":
        ident = _bad_json(tmp_path, identified, lambda d: d.pop("data"))
    elif case == "out of range":
        ident = _bad_json(tmp_path, identified,
                          lambda d: d["estimates"]["inertia"].update(value=-1.0))
    elif case == "inverted interval":
        ident = _bad_json(tmp_path, identified, lambda d: d["estimates"]["alpha"].update(
            value=1.3, ci95=[1.4, 1.2], identified=True))
    elif case == "no beta":
        ident = _bad_json(tmp_path, identified, lambda d: d["estimates"].pop("beta"))
    elif case == "spec":
        extra = ["--spec", "final_distance<=1"]
    elif case == "out":
        out = tmp_path / "tuned.txt"
    else:
        extra = ["--noise-from", tmp_path / "no_such_bag"]
    r = twomr("tune", "--identified", ident, *_params(["--out", out, *extra]))
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert message in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert not out.exists()


def test_spec_parsing():
    assert verification.parse_spec("final_distance_p95<=0.01, chattering_p50<=20") == Spec(
        (Bound("final_distance", 95, 0.01), Bound("chattering", 50, 20.0)))
    for bad in ("final_distance_p90<=1", "speed_p95<=1", "final_distance_p95<=-1",
                "final_distance<=1", "claims", ""):
        with pytest.raises(ValueError, match="--spec"):
            verification.parse_spec(bad)


def test_commission_needs_simulate(tmp_path):
    r = twomr("commission", *_params(["--out", tmp_path / "c"]))
    assert r.returncode == 2 and "--simulate" in r.stderr
    assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_commission_of_the_heavy_base_beats_the_stock_settings(tmp_path):
    """The whole loop on the heavy base: the tuned AISMC ends far nearer the ideal end than
    the stock one and chatters less than PI (30 s of excitation, 1 verification run)."""
    out = tmp_path / "c"
    r = twomr("commission", "--simulate",
              *_params(["--out", out, "--duration", "30", "--verify-runs", "1"]), timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "summary.json").read_text())
    stock, tuned = s["stock"], s["tuned"]
    print(f"stock AISMC {100 * stock['aismc']['final_distance']:.2f} cm, tuned "
          f"{100 * tuned['aismc']['final_distance']:.2f} cm")
    assert tuned["aismc"]["final_distance"] < 0.5 * stock["aismc"]["final_distance"]
    assert tuned["aismc"]["final_distance"] < 0.02
    assert tuned["aismc"]["chattering_max"] <= tuned["pid"]["chattering_max"]
    # the excitation's rest phase shows a pose that does not walk: the pose integral
    assert load_scenario(out / "tuned.yaml").controller["integral_error"] == "pose"
    assert "odometry pose at rest" in r.stdout and "does not random-walk" in r.stdout
    for name in ("identified.yaml", "identified.md", "identified_validation.png",
                 "summary.md"):
        assert (out / name).is_file(), name
    # the tuned row runs on the robot itself (not the identified model the tuned file
    # carries), on every seed: seed 0's run is the robot's with the tuned controller
    from dataclasses import replace
    from twomr_sim.engine.simulator import ideal_path, simulate
    from twomr_sim.analysis import metrics
    floor = s["noise_floor"]
    assert 0.0 < floor["p50"] < floor["p95"] and floor["noise"] == [0.003, 0.003, 0.03]
    assert "the tuned AISMC's p50" in r.stdout
    runs = tuned["aismc"]["final_distance_runs"]
    assert len(runs) == 5
    assert sorted(runs)[2] == tuned["aismc"]["final_distance"] <= \
        tuned["aismc"]["final_distance_p95"] <= max(runs)
    # (through the engine commission ran them on: with the encoders' counts, the pose
    # integral and simulate() part by a count's micrometres, test_pose_integral.py)
    from twomr_sim.commissioning.verification import run_laws
    robot = load_scenario(ROBOT)
    sc = replace(robot, controller=load_scenario(out / "tuned.yaml").controller)
    seeds = [{"noise_seed": robot.plant["noise_seed"] + i} for i in range(5)]
    again = run_laws(sc, ("aismc",), seeds)["aismc"]
    assert [a["metrics"]["final_distance_to_ideal_end"] for a in again] == \
        pytest.approx(runs, abs=1e-12)
    m = metrics.compute(simulate(sc, "aismc"), ideal_end=ideal_path(sc)[2])
    assert m["final_distance_to_ideal_end"] == pytest.approx(runs[0], abs=5e-6)


def test_rest_noise_takes_only_the_rows_at_rest_after_they_settle():
    import numpy as np
    from twomr_sim.commissioning.rest_noise import rest_noise, rest_segments
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 20.0, 0.005)
    ref = np.zeros((len(t), 3))
    moving = (t >= 4.0) & (t < 14.0)
    ref[moving] = [0.3, -0.2, 1.0]
    sigma = np.array([0.005, 0.004, 0.03])
    motion = np.where(moving | ((t >= 14.0) & (t < 14.3)), 0.3, 0.0)[:, None]  # coasts 0.3 s
    z = motion * [1.0, -0.7, 3.0] + 0.01 + rng.normal(size=(len(t), 3)) * sigma
    assert [(t[a], t[b - 1]) for a, b in rest_segments(t, ref)] == \
        [pytest.approx((0.5, 3.995)), pytest.approx((14.5, 19.995))]
    got = rest_noise(t, z, ref)
    assert np.allclose(got.std, sigma, rtol=0.08), got      # the offset is not noise
    assert got.samples == 700 + 1100 and len(got.windows) == 2
    assert "rest 0.50-4.00 s, 14.50-20.00 s (1800 samples)" in got.describe()
    assert min(np.std(z, axis=0) / sigma) > 4.0     # what the whole bag's spread says
    with pytest.raises(ValueError, match="0 odometry rows at rest"):
        rest_noise(t, z, np.where(moving[:, None], ref, 0.1))


@pytest.mark.dds
def test_excite_records_a_rest_on_which_noise_from_measures_the_sensor(tmp_path):
    """twomr excite --rest 2 in lockstep with twist noise: --noise-from finds the rest
    phase and measures the noise set (the whole bag's spread is far larger)."""
    import numpy as np
    from ros_helpers import next_domain, ros_env
    from twomr_sim.bags.reader import read_run
    from twomr_sim.cli.tune import standstill_noise
    sigma = [0.005, 0.005, 0.035]
    bag = tmp_path / "exc"
    r = subprocess.run([str(BIN / "twomr"), "excite", "--simulate", "--duration", "5",
                        "--rest", "2", "--record", str(bag),
                        "-p", f"plant_node.odom_twist_noise_std:={sigma}"],
                       env=ros_env(next_domain()), capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    rest, pose = standstill_noise(str(bag))
    assert pose is not None and not pose.walks, pose    # the plant's pose: no random walk
    assert rest.windows[0][0] == pytest.approx(0.5, abs=0.01)
    assert rest.windows[0][1] == pytest.approx(2.0, abs=0.01)
    assert rest.samples >= 250                                 # 1.5 s at 200 Hz
    assert np.allclose(rest.std, sigma, rtol=0.15), rest
    run, _ = read_run(bag)
    whole = np.std(np.column_stack([run["vx"], run["vy"], run["w"]]), axis=0)
    assert min(whole / np.array(sigma)) > 3.0, whole


def test_pose_at_rest_tells_a_random_walk_from_a_pose_that_stays():
    import numpy as np
    from twomr_sim.commissioning.rest_noise import pose_at_rest
    rng = np.random.default_rng(5)
    T = 0.005
    t = np.arange(0.0, 3.0, T)
    ref = np.zeros((len(t), 3))
    white = rng.normal(size=(len(t), 3)) * [0.005, 0.005, 0.035]
    walked = np.cumsum(white * T, axis=0)          # a pose integrating a white-noise twist
    counts = np.round(rng.normal(size=(len(t), 3)) * 3.0) * 1e-4   # quantized position
    z_counts = np.vstack([np.zeros(3), np.diff(counts, axis=0) / T])   # its differences
    noisy = rng.normal(size=(len(t), 3)) * [0.001, 0.001, 0.002]   # another sensor's pose
    still = np.zeros((len(t), 3)) + [1.0, 2.0, 0.3]
    w = pose_at_rest(t, walked, white, ref)
    c = pose_at_rest(t, np.cumsum(z_counts * T, axis=0), z_counts, ref)
    n = pose_at_rest(t, noisy, white, ref)
    s = pose_at_rest(t, still, np.zeros_like(still), ref)
    assert w.walks and w.follows < 1e-6 and w.white > 0.5, w
    assert not c.walks and c.follows < 1e-6 and c.white < 0.2, c       # telescopes
    assert not n.walks and n.follows > 0.5, n                           # does not follow
    assert np.allclose(n.std, [0.001, 0.001, 0.002], rtol=0.1), n
    assert not s.walks and s.std == (0.0, 0.0, 0.0)
    assert "random-walks" in w.describe() and "does not random-walk" in n.describe()
    with pytest.raises(ValueError, match="rows at rest"):
        pose_at_rest(t[:50], still[:50], still[:50], ref[:50])


def test_the_integral_is_the_pose_only_where_the_pose_allows_it():
    from twomr_sim.commissioning.rest_noise import PoseAtRest
    from twomr_sim.commissioning.tuning import integral_choice
    rho, eps = [4.0, 4.0, 12.0], [0.05, 0.05, 0.2]
    good = PoseAtRest((1e-4, 1e-4, 2e-4), 1.0, 1.0, 600)
    assert integral_choice("auto", good, rho, eps)[0] == "pose"
    cases = ((None, "no rest phase"), (PoseAtRest((0.0,) * 3, 0.0, 1.0, 600), "random-walks"),
             (PoseAtRest((1e-3, 1e-3, 2e-3), 1.0, 1.0, 600), "half the dead zone"))
    for pose, why in cases:
        value, reason = integral_choice("auto", pose, rho, eps)
        assert value == "measurement" and why in reason, reason
    assert integral_choice("pose", None, rho, eps)[0] == "pose"
    assert integral_choice("measurement", good, rho, eps)[0] == "measurement"


def test_tune_honours_an_edited_identified_file(identified, tmp_path):
    import re
    text = identified.read_text()
    alpha = float(re.search(r"^    alpha: (\S+)", text, re.M).group(1))
    edited = tmp_path / "id.yaml"
    edited.write_text(re.sub(r"^    alpha: \S+", "    alpha: 1.5", text, flags=re.M))
    (tmp_path / "id.json").write_text(identified.with_suffix(".json").read_text())
    out = tmp_path / "tuned.yaml"
    r = twomr("tune", "--identified", edited, *_params(["--out", out, "--verify-runs", "0"]))
    assert r.returncode == 0, r.stderr
    assert f"alpha 1.5: edited in the file (identify: {alpha:.6g}" in r.stdout, r.stdout
    sc = load_scenario(out)
    assert sc.controller["nominal_alpha"] == 1.5 and sc.plant["alpha"] == 1.5
    # the file as identify wrote it: nothing is reported as edited
    r = twomr("tune", "--identified", identified,
              *_params(["--out", tmp_path / "plain.yaml", "--verify-runs", "0"]))
    assert r.returncode == 0 and "edited in the file" not in r.stdout, r.stdout


def test_edits_move_the_interval_and_a_hand_written_constant_is_taken_as_given():
    ident = tuning.Identified({"mass": 9.5, "alpha": 1.2345678}, {"alpha": (1.2, 1.3)},
                              (0.0, 0.0, 0.0), 0.0, 0.005)
    same, notes = ident.with_edits({"mass": 9.5, "alpha": 1.23457})   # as identify wrote it
    assert same == ident and notes == []
    moved, notes = ident.with_edits({"alpha": 1.5, "beta": 0.8, "mass": 10.0, "mu_max": True})
    assert moved.values == {"mass": 10.0, "alpha": 1.5, "beta": 0.8}
    assert moved.intervals["alpha"] == pytest.approx((1.2 + 1.5 - 1.2345678,
                                                      1.3 + 1.5 - 1.2345678))
    assert "beta" not in moved.intervals and len(notes) == 3, notes


def test_a_lag_at_the_edge_of_identifys_scan_is_not_used(identified, tmp_path):
    """identify reports a lag at its scan's edge (3 periods) as not identified: tune keeps
    the base's twist_delay_steps instead of deriving 2 from it."""
    ident = _bad_json(tmp_path, identified, lambda d: d["estimates"]["twist_lag"].update(
        value=3 * d["data"]["period"], identified=False))
    out = tmp_path / "tuned.yaml"
    r = twomr("tune", "--identified", ident, *_params(["--out", out, "--verify-runs", "0"]))
    assert r.returncode == 0, r.stderr
    base = load_scenario(ROBOT).controller["twist_delay_steps"]
    assert load_scenario(out).controller["twist_delay_steps"] == base
    assert "the twist lag was not identified (its scan's edge)" in out.read_text()


def test_the_verification_draws_unidentified_constants_over_a_wide_range():
    ident = tuning.Identified({"mass": 9.5, "alpha": 1.3, "mu_max": 0.5},
                              {"alpha": (1.2, 1.4), "mu_max": (0.45, 0.55)},
                              (0.0, 0.0, 0.0), 0.0, 0.005)
    base = {"mass": 9.0, "inertia": 0.2, "alpha": 1.0, "beta": 0.8, "mu_max": 0.3,
            "k_friction": 800.0}
    r = verification.ranges(ident, base)
    assert r == {"alpha": (1.2, 1.4), "mu_max": (0.45, 0.55), "inertia": (0.1, 0.4),
                 "beta": (0.4, 1.6), "k_friction": (400.0, 1600.0)}
    plants = verification.draw_plants(r, 200, 1)
    betas = [p["beta"] for p in plants]
    assert 0.4 <= min(betas) < 0.5 and 1.5 < max(betas) <= 1.6


def test_the_headroom_is_judged_on_every_axis():
    """A gain at its clamp on vx (not on w) is what the verification reports and tune
    acts on: ``a_hat_ratio`` is the largest axis', each axis has its own figure."""
    m = {"final_distance_to_ideal_end": 0.001, "chattering_index": [1.0, 2.0, 3.0]}
    row = verification._figures("aismc", m, lambda: [0.98, 0.1, 30.0], [1.0, 1.0, 60.0])
    assert row["a_hat_ratio"] == pytest.approx(0.98)
    assert (row["a_hat_ratio_vx"], row["a_hat_ratio_vy"], row["a_hat_ratio_w"]) == \
        pytest.approx((0.98, 0.1, 0.5))
    pid = verification._figures("pid", m, lambda: 1 / 0, [1.0, 1.0, 60.0])
    assert np.isnan(pid["a_hat_ratio"]) and np.isnan(pid["a_hat_ratio_vx"])


ROTATED = "[0.5235987755982988, 2.6179938779914944, 4.71238898038469]"   # 30, 150, 270 deg


@pytest.mark.slow
@pytest.mark.parametrize("rotated", [False, True], ids=["paper-layout", "rotated-30-150-270"])
def test_a_noisy_base_is_tuned_with_room_on_every_axis(tmp_path, rotated):
    """The new user's cases: kiwi_encoders.yaml with twist noise [0.005, 0.005, 0.035],
    on the paper's layout and with the wheels at 30, 150, 270 deg (nominal layout told).
    In translation the abs law's gain was pumped to its clamp by the noise while the
    verification looked at the yaw's only; now every axis ends below 0.8 of its clamp
    in the verification (leakage where raising and slowing did not do it), and the
    tuned AISMC ends no farther than the tuned PI, chattering less."""
    noise = tmp_path / "noise.yaml"
    text = "plant_node:\n  ros__parameters:\n    odom_twist_noise_std: [0.005, 0.005, 0.035]\n"
    if rotated:
        text += (f"    wheel_angles: {ROTATED}\ncontroller_node:\n  ros__parameters:\n"
                 f"    nominal_wheel_angles: {ROTATED}\n")
    noise.write_text(text)
    out = tmp_path / "c"
    r = twomr("commission", "--simulate", "--params", KIWI, "--params", noise, "--seeds", "2",
              "--out", out, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    tuned = json.loads((out / "summary.json").read_text())["tuned"]
    assert tuned["aismc"]["final_distance_p95"] <= tuned["pid"]["final_distance_p95"]
    assert tuned["aismc"]["chattering_max"] <= tuned["pid"]["chattering_max"]
    text = (out / "tuned.yaml").read_text()
    got = re.search(r"# AISMC a_hat / a_max p95 vx (\S+), vy (\S+), w (\S+);", text)
    assert got, text[:2000]
    assert all(float(v) <= tuner.A_HAT_ROOM for v in got.groups()), got.group(0)
    assert "NOT MET" not in text


@pytest.mark.slow
def test_a_commission_that_misses_leads_with_the_verdict_and_exits_1(tmp_path):
    """On a robot without odometry noise (kiwi_encoders.yaml alone) and a spec no run can
    meet: summary.md opens with the NOT MET verdict, the exit status is 1, the table
    says the seeds give one run instead of a p95 equal to its p50, no noise floor is
    stated, and claims that do not apply are named in the claims' own column."""
    out = tmp_path / "c"
    r = twomr("commission", "--simulate", "--params", KIWI, "--duration", "30",
              "--verify-runs", "2", "--seeds", "3", "--spec", "final_distance_p95<=0.0",
              "--out", out, timeout=900)
    assert r.returncode == 1, r.stdout[-3000:] + r.stderr[-3000:]
    md = (out / "summary.md").read_text()
    table = md[md.index("**Verdict"):]
    assert table.startswith("**Verdict: NOT MET: the spec's final_distance_p95<=0"), table
    assert "every seed gives the same run" in table and "noise floor" not in md
    assert "p50 / p95" not in table.split("\n\n## ")[0]      # the table, not the verification
    assert "once: the robot has no odometry noise" in md
    tuned = next(line for line in table.splitlines() if line.startswith("| tuned"))
    assert "held on every seed" in tuned and "of 9" in tuned
    s = json.loads((out / "summary.json").read_text())
    assert s["verdict"].startswith("NOT MET") and s["seeds_differ"] is False
    assert "NOT MET" in r.stdout.splitlines()[-1]
