"""``twomr sim``: outputs, columns, and bad input (exit 2, nothing written)."""

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from twomr_sim.cli import main
from twomr_sim.engine.timeseries import COLUMNS, read_csv

from conftest import PAPER_CONFIG

SHORT = ["--config", str(PAPER_CONFIG), "--duration", "2.0"]


def test_single_run_writes_csv_metrics_and_figures(tmp_path):
    out = tmp_path / "run"
    assert main(["sim", *SHORT, "--controller", "ismc", "--out", str(out)]) == 0
    with open(out / "timeseries.csv") as fh:
        header = next(csv.reader(fh))
    assert tuple(header) == COLUMNS
    run = read_csv(out / "timeseries.csv")
    assert run["t"].size == 401 and run["t"][-1] == pytest.approx(2.0)
    assert np.isnan(run["a_hat_w"]).all() and np.isfinite(run["sigma_w"]).all()
    m = json.loads((out / "metrics.json").read_text())
    assert len(m["chattering_index"]) == 3
    assert (out / "fig6_wheel_voltages.png").stat().st_size > 1000
    assert (out / "report.md").is_file()


def test_compare_writes_overlay_report(tmp_path):
    out = tmp_path / "cmp"
    assert main(["sim", *SHORT, "--compare", "aismc,pid", "--out", str(out)]) == 0
    assert (out / "aismc" / "timeseries.csv").is_file()
    assert (out / "pid" / "metrics.json").is_file()
    pid = read_csv(out / "pid" / "timeseries.csv")
    assert np.isnan(pid["sigma_vx"]).all()
    text = (out / "report.md").read_text()
    assert "| metric | aismc | pid |" in text and "fig8_xy_path.png" in text


def test_open_loop_drives_plant_with_held_voltages(tmp_path):
    v = tmp_path / "v.csv"
    v.write_text("t,u1,u2,u3\n0.0,0.0,-10.0,10.0\n1.0,0.0,0.0,0.0\n2.0,0.0,0.0,0.0\n")
    out = tmp_path / "ol"
    assert main(["sim", "--config", str(PAPER_CONFIG), "--open-loop", str(v),
                 "--out", str(out)]) == 0
    run = read_csv(out / "timeseries.csv")
    assert run["u2"][0] == -10.0 and run["u2"][-1] == 0.0
    assert np.isnan(run["e_vx"]).all() and np.isnan(run["a_hat_vx"]).all()
    assert run["x"][-1] > 0.01      # wheels 2 and 3 opposite: forward motion
    assert abs(run["y"][-1]) < 1e-3 and abs(run["theta"][-1]) < 1e-3


@pytest.mark.parametrize("content,fragment", [
    ("t,u1,u2,u3\n0.0,1.0,nan,0.0\n", "v.csv:2: column u2: 'nan' is not finite"),
    ("t,u1,u3\n0.0,1.0,0.0\n", "v.csv:1: missing column(s) u2"),
    ("t,u1,u2,u3\n0.0,1,1,1\n0.5,1,1,1\n0.5,1,1,1\n", "v.csv:4: t = 0.5 does not increase"),
    ("t,u1,u2,u3\n0.0,1,x,1\n", "v.csv:2: column u2: 'x' is not a number"),
])
def test_bad_voltage_file(tmp_path, capsys, content, fragment):
    v = tmp_path / "v.csv"
    v.write_text(content)
    out = tmp_path / "never"
    assert main(["sim", "--config", str(PAPER_CONFIG), "--open-loop", str(v),
                 "--out", str(out)]) == 2
    assert fragment in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize("yaml_text,fragment", [
    ("plant_node:\n  ros__parameters:\n    mass: -9.5\n", "plant_node.mass = -9.5"),
    ("controller_node:\n  ros__parameters:\n    delta: [0.1, 0.1, 0.0]\n", "delta"),
    ("controller_node:\n  ros__parameters:\n    controller: mpc\n", "'mpc'"),
    ("controller_node:\n  ros__parameters:\n    rho: [1.0]\n", "a list of 3 floats"),
    ("controller_node:\n  ros__parameters:\n    speed: 1.0\n", "unknown parameter"),
    ("plant_node: [\n", "not valid YAML"),
])
def test_bad_config_exit_2_nothing_written(tmp_path, capsys, yaml_text, fragment):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(yaml_text)
    out = tmp_path / "never"
    assert main(["sim", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "bad.yaml:" in err and err.count("\n") == 1
    assert not out.exists()


def test_bad_arguments(tmp_path, capsys):
    assert main(["sim", *SHORT, "--compare", "aismc,foo", "--out", str(tmp_path / "x")]) == 2
    assert "expected a comma-separated list" in capsys.readouterr().err
    assert main(["sim", "--controller", "foo", "--out", str(tmp_path / "y")]) == 2
    assert "unknown controller 'foo'" in capsys.readouterr().err
    # argparse's own errors: one line, status 2
    assert main(["sim", "--bogus", "--out", str(tmp_path / "z")]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "unrecognized arguments: --bogus" in err


def test_console_script_help():
    r = subprocess.run([sys.executable, "-m", "twomr_sim.cli", "sim", "--help"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "--open-loop" in r.stdout and "--controllers" in r.stdout


def test_a_verb_imports_its_own_module_and_help_lists_every_verb():
    from twomr_sim import cli
    for module in cli.VERBS:        # the verb's name is its module's, with - for _
        assert cli.verb(module).NAME == module.replace("_", "-")
    code = ("import sys; from twomr_sim.cli import main; main(['montecarlo', '--help']); "
            "print(sorted(m for m in sys.modules if m.startswith('twomr_sim.')))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=60)
    loaded = r.stdout.splitlines()[-1]
    assert r.returncode == 0 and "--margin" in r.stdout
    assert "twomr_sim.cli.montecarlo" in loaded
    for other in ("twomr_sim.cli.sim", "twomr_sim.cli.bringup", "twomr_sim.bags.reader",
                  "twomr_sim.commissioning.identify"):
        assert other not in loaded, other
    r = subprocess.run([sys.executable, "-m", "twomr_sim.cli", "--help"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0
    for module in cli.VERBS:
        assert module.replace("_", "-") in r.stdout
    r = subprocess.run([sys.executable, "-m", "twomr_sim.cli", "simm"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "invalid choice: 'simm'" in r.stderr


def test_sim_runs_the_files_controller_unless_the_flag_says_otherwise(tmp_path):
    cfg = tmp_path / "ismc.yaml"
    text = PAPER_CONFIG.read_text().replace("controller: aismc", "controller: ismc")
    assert "controller: ismc" in text
    cfg.write_text(text)
    args = ["sim", "--config", str(cfg), "--duration", "0.5"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    run = read_csv(tmp_path / "a" / "timeseries.csv")
    # ISMC: sigma, but no adaptive gains
    assert np.isnan(run["a_hat_w"]).all() and np.isfinite(run["sigma_w"]).all()
    assert main([*args, "--controller", "aismc", "--out", str(tmp_path / "b")]) == 0
    assert np.isfinite(read_csv(tmp_path / "b" / "timeseries.csv")["a_hat_w"]).all()


def _one_line_exit_2(argv, capsys, *needles):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    for n in needles:
        assert n in err, err
    return err


def test_demo_checks_every_controller_before_starting_anything(tmp_path, capsys):
    out = tmp_path / "demo"
    _one_line_exit_2(["demo", "--controllers", "aismc,bogus", "--out", str(out)], capsys,
                     "--controllers 'aismc,bogus'", "unknown controller 'bogus'",
                     "aismc, ismc, pid")
    assert not out.exists()                 # nothing started, nothing written
    _one_line_exit_2(["demo", "--controllers", "aismc,aismc", "--out", str(out)], capsys,
                     "named twice")
    _one_line_exit_2(["sim", *SHORT, "--compare", "pid,nope", "--out", str(out)], capsys,
                     "unknown controller 'nope'")
    assert not out.exists()


@pytest.mark.parametrize("param,needles", [
    ("controller_node.rho:=[1.0]", ("overrides: controller_node.rho = [1.0]",
                                    "a list of 3 floats")),
    # consistent alone, not with the default a_hat_initial [1, 1, 8]: the cross rule
    ("controller_node.a_max:=[0.5, 0.5, 0.5]", ("a_hat_initial",
                                                "a_min <= a_hat_initial <= a_max")),
    ("plant_node.integration_step:=0.01", ("integration_step = 0.01", "<= step_period")),
    ("nosuch_node.x:=1", ("unknown node 'nosuch_node'",)),
    ("controller_node.bogus:=1.0", ("unknown parameter controller_node.bogus",)),
    ("rho:=[1.0, 1.0, 1.0]", ("expected NODE.NAME:=VALUE",)),
])
def test_bringup_refuses_a_bad_override_before_any_node_starts(tmp_path, capsys, param,
                                                               needles):
    bag = tmp_path / "bag"
    _one_line_exit_2(["bringup", "--params", str(PAPER_CONFIG), "--lockstep", "--record",
                      str(bag), "--param", param], capsys, *needles)
    assert not bag.exists()


@pytest.mark.parametrize("verb", ["bringup", "demo", "excite"])
def test_a_bad_foreign_check_is_one_line_exit_2_from_the_option_or_the_environment(
        verb, capsys, monkeypatch, tmp_path):
    rest = ["--record", str(tmp_path / "bag")] if verb == "excite" else []
    _one_line_exit_2([verb, *rest, "--foreign-check", "-1"], capsys, ">= 0 and <= 60 [s]")
    monkeypatch.setenv("TWOMR_FOREIGN_CHECK", "soon")
    _one_line_exit_2([verb, *rest], capsys, "--foreign-check: 'soon' is not a number")


def test_bringup_override_reaches_the_node_command_lines():
    from twomr_sim.system.plan import node_commands, plan
    p = plan(PAPER_CONFIG, lockstep=True, duration=3.0,
             extra={"controller_node": {"rho": [2.0, 2.0, 2.0]}})
    assert p.scenario.controller["rho"] == (2.0, 2.0, 2.0)
    assert p.scenario.plant["stop_time"] == 3.0 and p.scenario.plant["lockstep"] is True
    argv = node_commands(p)["controller_node"]
    assert "rho:=[2.0, 2.0, 2.0]" in argv and "use_sim_time:=true" in argv


@pytest.mark.parametrize("verb", ["demo", "check-driver", "tune", "commission"])
def test_every_verb_that_reads_params_takes_p_and_checks_it_first(tmp_path, capsys, verb):
    """One vocabulary: -p NODE.NAME:=VALUE on top of the params files, checked with them
    before any work (a bad one: one line naming it, exit 2, nothing written)."""
    extra = {"tune": ["--identified", str(tmp_path / "none.yaml")],
             "commission": ["--simulate"]}.get(verb, [])
    out = tmp_path / ("out.yaml" if verb == "tune" else "out")
    outs = [] if verb == "check-driver" else ["--out", str(out)]
    assert main([verb, *extra, "-p", "plant_node.mass:=-1.0", *outs]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"twomr {verb}:") and len(err.splitlines()) == 1, err
    assert "mass" in err and not out.exists()


def test_a_p_file_is_read_last_and_named_by_its_items(capsys):
    import argparse

    from twomr_control.parameters.config import load_scenario
    from twomr_sim.cli import common
    args = argparse.Namespace(params=None, params_default=True,
                              param=["controller_node.pid_kp:=[15.0,15.0,30.0]"])
    files = common.params_with_overrides(args)
    assert list(load_scenario(files).controller["pid_kp"]) == [15.0, 15.0, 30.0]
    assert common.params_label(files).endswith(
        "paper_uturn.yaml + -p controller_node.pid_kp:=[15.0,15.0,30.0]")


def test_an_unknown_option_is_said_by_its_verb(tmp_path, capsys):
    assert main(["report", "--out", str(tmp_path / "r"), "x", "--bogus"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("twomr report: error: unrecognized arguments: --bogus") and \
        "(see twomr report --help)" in err


def test_the_namespace_message_matches_what_is_accepted():
    import argparse

    from twomr_sim.cli.common import namespace
    assert namespace("robot1") == namespace("/robot1") == "/robot1"
    with pytest.raises(argparse.ArgumentTypeError, match="with or without a leading /"):
        namespace("1robot")


@pytest.mark.dds
@pytest.mark.slow
def test_demo_force_replaces_only_an_earlier_demo(tmp_path):
    """--out as every command has it: refused when it exists, replaced with --force once the
    new runs are complete, never a folder twomr did not write; the report names the bags
    where they lie."""
    from ros_helpers import BIN, next_domain, ros_env
    out, env = tmp_path / "demo", ros_env(next_domain())
    argv = [str(BIN / "twomr"), "demo", "-p", "trajectory_node.duration:=1.0",
            "--controllers", "aismc", "--out", str(out)]
    first = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert first.returncode == 0, first.stderr[-2000:]
    again = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 2 and "--force" in again.stderr
    forced = subprocess.run(argv + ["--force"], env=env, capture_output=True, text=True,
                            timeout=300)
    assert forced.returncode == 0, forced.stderr[-2000:]
    report = (out / "report" / "report.md").read_text()
    assert str(out / "bags" / "aismc") in report
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no staging left
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("not twomr's\n")
    refused = subprocess.run(argv[:-1] + [str(other), "--force"], env=env,
                             capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2 and (other / "notes.txt").is_file()
