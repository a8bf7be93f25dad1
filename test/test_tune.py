"""``twomr tune`` and ``twomr commission``: derived settings, verification, bad input.

The identification comes from a simulated excitation of the heavy kiwi base
(config/kiwi_heavy.yaml over kiwi_encoders.yaml), as twomr commission makes it.
"""

import json
import subprocess

import pytest

from twomr_control.config import load_scenario
from twomr_sim.commissioning.identification_report import report_json
from twomr_sim.commissioning import loop, tuning, verification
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
    text = out.read_text()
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
    assert "delta x 0.5" in r.stdout and "delta x 1:" in r.stdout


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
    ("spec", "--spec: spec item 'final_distance<=1'"),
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
    assert verification.parse_spec("final_distance_p95<=0.01, chattering_p50<=20") == [
        verification.Bound("final_distance", 95, 0.01), verification.Bound("chattering", 50,
                                                                           20.0)]
    for bad in ("final_distance_p90<=1", "speed_p95<=1", "final_distance_p95<=-1"):
        with pytest.raises(ValueError, match="spec item"):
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
    assert load_scenario(out / "tuned.yaml").controller["integral_error"] == "measurement"
    for name in ("identified.yaml", "identified.md", "identified_validation.png",
                 "summary.md"):
        assert (out / name).is_file(), name
