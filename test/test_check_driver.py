"""``twomr check-driver``: the analysis on synthetic responses (unit tier), then the tool
over DDS against plant_node (passes) and against broken drivers (each fails, named)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twomr_control.robot.kinematics import body_jacobian
from twomr_sim.commissioning import busy_machine
from twomr_sim.commissioning import driver_check

from conftest import PAPER_CONFIG
from ros_helpers import BIN, Proc, next_domain, ros_env, start_node


def _rad(deg):
    """Degrees as the radians the parameters take."""
    return tuple(math.radians(d) for d in deg)


J = body_jacobian(0.17)
#: per-wheel steady-state gains v_i / u_i [(m/s)/V]: any positive numbers (friction law)
GAINS = np.diag([2.0e-4, 2.5e-4, 1.8e-4])


def _response(J_true=J, A=np.eye(3), perm=(0, 1, 2), signs=(1, 1, 1)):
    """R of a base with true layout J_true whose command channel i drives wheel
    perm[i] with sign signs[i], publishing A nu: v = G P u, nu = J^-1 v."""
    P = np.zeros((3, 3))
    for i in range(3):
        P[perm[i], i] = signs[i]
    return A @ np.linalg.solve(J_true, GAINS @ P)


@pytest.mark.parametrize("case,R,fault", [
    ("correct", _response(), None),
    ("wheels 1, 2 swapped", _response(perm=(1, 0, 2)), "wheels 1 and 2 swapped"),
    ("wheel 3 inverted", _response(signs=(1, 1, -1)), "wheel 3 inverted"),
    ("order rotated", _response(perm=(1, 2, 0)), "wheel order rotated"),
    ("vy sign", _response(A=np.diag([1.0, -1.0, 1.0])), "vy has the wrong sign"),
    ("w sign", _response(A=np.diag([1.0, 1.0, -1.0])), "w has the wrong sign"),
    ("vx, vy swapped", _response(A=np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, 1]])),
     "vx and vy are swapped"),
    ("layout rotated 60 deg", _response(J_true=body_jacobian(
        0.17, [math.radians(d) for d in (60.0, 180.0, 300.0)])),
     "[1.0472, 3.1416, 5.2360] rad ([60.0, 180.0, 300.0] deg)"),
])
def test_diagnosis_names_the_fault(case, R, fault):
    d = driver_check.diagnose_wiring(R, J)
    if fault is None:
        assert d["ok"] and not d["faults"]
    else:
        assert not d["ok"] and fault in "; ".join(d["faults"]), d


def test_a_wrong_vx_sign_and_swapped_wheels_2_3_are_reported_as_alike():
    """On the paper's layout rows 2 and 3 of J_b differ only in vx's sign, so the two
    faults give the same response: the tool says so instead of guessing."""
    d = driver_check.diagnose_wiring(_response(A=np.diag([-1.0, 1.0, 1.0])), J)
    text = "; ".join(d["faults"] + d["alternatives"])
    assert "wheels 2 and 3 swapped" in text and "vx has the wrong sign" in text


@pytest.mark.parametrize("angles,dists,signs", [
    (_rad((60.0, 180.0, 300.0)), (0.17, 0.17, 0.17), (1.0, 1.0, 1.0)),
    (_rad((10.0, 130.0, 255.0)), (0.15, 0.17, 0.2), (1.0, -1.0, 1.0)),
])
def test_fit_layout_recovers_angles_distances_and_signs(angles, dists, signs):
    R = _response(J_true=body_jacobian(0.17, angles, dists, signs))
    fit = driver_check.fit_layout(R)
    np.testing.assert_allclose(fit["wheel_angles"], angles, atol=1e-9)
    np.testing.assert_allclose(fit["wheel_distances"], dists, atol=1e-12)
    assert fit["wheel_signs"] == list(signs)


def _samples(n=200, period=0.005, stamp_step=None, frame="odom"):
    step = int(period * 1e9) if stamp_step is None else stamp_step
    return [{"rx": k * period, "stamp": 10**9 + k * step, "frame": frame,
             "child": "base_link", "twist": (0.0, 0.0, 0.0), "pose": (0.0, 0.0, 0.0)}
            for k in range(n)]


def test_stream_checks_pass_a_good_stream_and_name_what_is_wrong():
    ok = {c.name: c.ok for c in driver_check.stream_checks(_samples(), 0.005)}
    assert all(ok.values()), ok
    stale = {c.name: c for c in driver_check.stream_checks(_samples(stamp_step=0), 0.005)}
    assert not stale["stamps increase"].ok and "not later" in stale["stamps increase"].detail
    frames = {c.name: c for c in driver_check.stream_checks(_samples(frame="map"), 0.005)}
    assert not frames["frame ids"].ok and "'map'" in frames["frame ids"].detail
    slow = {c.name: c for c in driver_check.stream_checks(_samples(period=0.02), 0.005)}
    assert not slow["odometry rate"].ok


def test_dead_man_check_times_the_stop():
    moving = np.array([0.0, 0.0, 0.01])
    s = [{"rx": 1.0 + 0.01 * k, "twist": (0.0, 0.0, 0.01 if k < 12 else 0.0)}
         for k in range(100)]
    c = driver_check.dead_man_check(s, 1.0, moving, 0.3)
    assert c.ok and "0.120 s" in c.detail
    never = [{"rx": 1.0 + 0.01 * k, "twist": (0.0, 0.0, 0.01)} for k in range(100)]
    assert not driver_check.dead_man_check(never, 1.0, moving, 0.3).ok


def _phases_and_stream(rx_gap=None, stamp_gap=None, send_gap=None):
    """A 1-s push sampled every 5 ms (stamps on the same grid), sends every 20 ms;
    one gap of each kind where asked [s]."""
    rx = [1.0 + 0.005 * k for k in range(200)]
    stamps = [int(r * 1e9) for r in rx]
    if rx_gap:                          # delivered late, in a burst: rx jumps, stamps do not
        rx = [r if r < 1.5 else max(r, 1.5 + rx_gap) for r in rx]
    if stamp_gap:                       # the driver skipped publishing
        keep = [i for i, st in enumerate(stamps) if not 1.5e9 < st < (1.5 + stamp_gap) * 1e9]
        rx, stamps = [rx[i] for i in keep], [stamps[i] for i in keep]
    samples = [{"rx": r, "stamp": st} for r, st in zip(rx, stamps)]
    sends = [1.0 + 0.02 * k for k in range(50)]
    if send_gap:
        sends = [t for t in sends if not 1.5 < t < 1.5 + send_gap]
    return samples, {"wheel 1": (1.0, 2.0)}, sends


def test_busy_verdict_names_late_sends_bursts_and_sparse_stamps():
    samples, phases, sends = _phases_and_stream()
    assert busy_machine.busy_verdict(samples, phases, sends, 0.005) is None
    v = busy_machine.busy_verdict(*_phases_and_stream(send_gap=0.1), 0.005)
    assert v is not None and "own voltage messages came up to 1" in v
    v = busy_machine.busy_verdict(*_phases_and_stream(rx_gap=0.3), 0.005)
    assert "in bursts up to 30" in v and "stamps" not in v
    v = busy_machine.busy_verdict(*_phases_and_stream(stamp_gap=0.2), 0.005)
    assert "odometry stamps were up to 20" in v
    assert "CPUs were 97% busy" in busy_machine.busy_verdict(samples, phases, sends, 0.005, 0.97)
    assert busy_machine.busy_verdict(samples, phases, sends, 0.005, 0.5) is None
    before = busy_machine.proc_stat_times("cpu  100 0 50 800 50 0 0 0 0 0\ncpu0 1 2 3 4\n")
    after = busy_machine.proc_stat_times("cpu  280 0 60 820 50 0 0 0 0 0\n")
    assert before == (150, 1000) and busy_machine.cpu_busy_fraction(before, after) == 190 / 210


def test_only_timing_and_motion_failures_are_put_down_to_a_busy_machine():
    fail = driver_check.Check("layout fit", False, "")
    frames = driver_check.Check("frame ids", False, "")
    ok = driver_check.Check("stamps increase", True, "")
    assert busy_machine.judged_busy([ok, fail], "late sends")
    assert not busy_machine.judged_busy([ok, fail], None)
    assert not busy_machine.judged_busy([ok, fail, frames], "late sends")   # a real fault
    assert not busy_machine.judged_busy([ok], "late sends")                 # a pass stays one


# ------------------------------------------------------------------- over DDS

FAKE = Path(__file__).with_name("fake_drivers.py")


def _check(tmp_path, driver_args=(), fault=None, tool_args=()):
    """Start a driver (plant_node in real time, or a fake one), run check-driver on it."""
    d = next_domain()
    if fault is None:
        drv = start_node("plant_node", d, tmp_path, PAPER_CONFIG, ros_args=driver_args)
    else:
        drv = Proc([sys.executable, str(FAKE), fault, "--ros-args", "--params-file",
                    str(PAPER_CONFIG), *driver_args], d, tmp_path, "fake_driver")
    try:
        r = subprocess.run([str(BIN / "twomr"), "check-driver", *tool_args],
                           env=ros_env(d), capture_output=True, text=True, timeout=120)
    finally:
        drv.stop()
    return r


def _assert_passes(r, names):
    """PASS (exit 0); or, where a neighbour saturated the CPUs (the suite runs two
    workers), the tool's honest exit 3 TOO BUSY TO JUDGE: then only load-sensitive rows
    may fail, each named in the verdict, and every other row of ``names`` passes."""
    assert r.returncode in (0, 3), r.stdout + r.stderr
    if r.returncode == 0:
        assert "result: PASS" in r.stdout, r.stdout
    assert_rows_pass(r, names)


def test_check_driver_passes_the_simulated_plant(tmp_path):
    _assert_passes(_check(tmp_path), ("odometry rate", "stamps increase", "frame ids",
                                      "wiring", "dead-man", "combination [4.0, 4.0, 4.0] V"))


def test_check_driver_passes_the_mujoco_plant(tmp_path):
    """The contract holds on physics nobody here wrote: plant_node on MuJoCo in real
    time, its odometry wheel odometry from the joints, checked as a real driver is."""
    _assert_passes(_check(tmp_path, driver_args=["-p", "physics:=mujoco"]),
                   ("stamps increase", "frame ids", "wiring", "dead-man"))


@pytest.mark.slow
def test_check_driver_beside_a_hog_passes_or_says_too_busy(tmp_path):
    """Three busy loops beside a good plant: PASS, or "too busy" with exit 3; never a
    wiring or motion FAIL (exit 1)."""
    from ros_helpers import cpu_hog
    with cpu_hog(3):
        r = _check(tmp_path)
    assert r.returncode in (0, 3), r.stdout + r.stderr
    assert ("result: PASS" in r.stdout) if r.returncode == 0 else \
        ("result: TOO BUSY TO JUDGE" in r.stdout)
    print(r.stdout.splitlines()[-1])


def test_check_driver_checks_a_ros2_control_base_on_joint_states(tmp_path):
    """plant_node as a ros2_control base (joint_states only, commands on the forward
    controller's topic): the same pushes, judged through the wheel odometry."""
    cmds = "/wheel_voltage_controller/commands"
    params = tmp_path / "ctrl.yaml"
    params.write_text("controller_node:\n  ros__parameters:\n    measurement: joint_states\n"
                      f"    commands_topic: {cmds}\n")
    # the base reports wheel 1's joint under wheel 2's name and back: the first command
    # moves what joint_states calls wheel 2 (a mix-up of the controllers YAML's joints)
    r = _check(tmp_path, ["-p", "publish_odom:=false", "-p", f"commands_topic:={cmds}",
                          "-p", "wheel_joint_names:=[wheel_2_joint, wheel_1_joint, "
                          "wheel_3_joint]"],
               tool_args=["--params", str(PAPER_CONFIG), "--params", str(params)])
    assert "wheels 1 and 2 swapped" in _assert_failed(r, "wiring")
    assert_rows_pass(r, ("odometry rate", "stamps increase", "wheel joints", "dead-man"))


def test_check_driver_says_when_nothing_answers(tmp_path):
    d = next_domain()
    r = subprocess.run([str(BIN / "twomr"), "check-driver", "--discovery-timeout", "1"],
                       env=ros_env(d), capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "no publisher on odom" in r.stderr


def _assert_failed(r, name):
    """Exit 1 naming ``name``'s FAIL; or, on a machine whose CPUs were all busy during the
    test, exit 3 with that FAIL in the table and named "not judged" (the tool does not
    fail a base on what a starved machine measured)."""
    verdict = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    if r.returncode == 3:
        assert verdict.startswith("result: TOO BUSY TO JUDGE (") and name in \
            verdict.split("(")[1].split(" not judged")[0].split(", "), r.stdout + r.stderr
    else:
        assert r.returncode == 1, r.stdout + r.stderr
    return _failed_line(r.stdout, name)


def assert_rows_pass(r, names):
    """Each row of ``names`` passes; on a run judged too busy (exit 3) a load-sensitive row
    (busy_machine.LOAD_SENSITIVE) may instead fail, named "not judged" in the verdict."""
    verdict = r.stdout.strip().splitlines()[-1] if r.stdout.strip() else ""
    busy = verdict.split("(")[1].split(" not judged")[0].split(", ") \
        if r.returncode == 3 and verdict.startswith("result: TOO BUSY TO JUDGE (") else []
    for name in names:
        rows = [line for line in r.stdout.splitlines() if line.startswith(name)]
        ok = any(" pass " in line for line in rows) or (
            name.startswith(busy_machine.LOAD_SENSITIVE) and name in busy)
        assert ok, (name, r.stdout)


def _failed_line(stdout, name):
    lines = [ln for ln in stdout.splitlines() if ln.startswith(name)]
    assert lines, stdout
    assert " FAIL " in lines[0], stdout
    return lines[0]


def test_check_driver_names_swapped_wheels(tmp_path):
    # the base's wheels 1 and 2 sit where the configuration expects 2 and 1
    r = _check(tmp_path, ["-p", "wheel_angles:=[2.0943951023931953, 0.0, 4.1887902047863905]"])
    assert "wheels 1 and 2 swapped" in _assert_failed(r, "wiring")


@pytest.mark.slow
@pytest.mark.parametrize("driver_args,fault,check,expected", [
    (["-p", "wheel_signs:=[1.0, 1.0, -1.0]"], None, "wiring", "wheel 3 inverted"),
    (["-p", "wheel_angles:=[1.0471975511965976, 3.141592653589793, 5.235987755982989]"], None,
     "wiring", "[1.0472, 3.1416, 5.2360] rad"),
    (["-p", "input_timeout:=60.0"], None, "dead-man", "applied_voltages never went to 0 V"),
    (["-p", "odom_frame:=map"], None, "frame ids", "'map'"),
    ([], "stale_stamps", "stamps increase", "not later than the one before"),
    ([], "vy_sign", "wiring", "vy has the wrong sign"),
], ids=["inverted", "layout", "no-dead-man", "frames", "stale-stamps", "vy-sign"])
def test_check_driver_fails_a_broken_driver_with_the_right_message(
        tmp_path, driver_args, fault, check, expected):
    r = _check(tmp_path, driver_args, fault)
    assert expected in _assert_failed(r, check)


def test_ctrl_c_sends_zero_volts_and_exits(tmp_path):
    """SIGINT while a wheel is pushed: 0 V goes out (the plant's applied command ends
    at zero, not at the test voltage) and the tool exits 130."""
    import signal

    from ros_helpers import ros_node
    from std_msgs.msg import Float64MultiArray
    d = next_domain()
    drv = start_node("plant_node", d, tmp_path, PAPER_CONFIG)
    seen = []
    try:
        with ros_node(d) as (node, spin):
            node.create_subscription(Float64MultiArray, "wheel_voltages",
                                     lambda m: seen.append(list(m.data)), 50)
            tool = subprocess.Popen([str(BIN / "twomr"), "check-driver"], env=ros_env(d),
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            spin(30.0, until=lambda: any(u[0] > 0 for u in seen))   # the wheel-1 push
            assert any(u[0] > 0 for u in seen), "the push never came"
            tool.send_signal(signal.SIGINT)
            out, err = tool.communicate(timeout=20)
            spin(0.5)
    finally:
        drv.stop()
    assert tool.returncode == 130, out + err
    assert "sent 0 V" in err
    assert seen[-1] == [0.0, 0.0, 0.0]


def _stream(t0, t1, speed, dt=0.005):
    return [{"rx": t, "twist": (speed, 0.0, 0.0)} for t in np.arange(t0, t1, dt)]


def test_the_dead_man_is_judged_by_what_the_driver_says_it_applied():
    """A base pushed on by an outside force after the last command: the driver that says it
    applied 0 V (applied_voltages) passes; without that, the check says it cannot tell
    when the base also moved unbidden, and blames the driver only when it did not."""
    from twomr_sim.commissioning.driver_check import dead_man_check
    moving = np.array([0.1, 0.0, 0.0])
    samples = _stream(10.0, 11.5, 0.08)                       # still moving at 80 %
    applied = [{"rx": t, "u": (4.0,) * 3 if t < 10.1 else (0.0,) * 3}
               for t in np.arange(10.0, 11.5, 0.005)]
    c = dead_man_check(samples, 10.0, moving, 0.3, applied)
    assert c.ok and "applied 0 V 0.10" in c.detail and "outside force" in c.detail, c
    held = [{"rx": t, "u": (4.0,) * 3} for t in np.arange(10.0, 11.5, 0.005)]
    c = dead_man_check(samples, 10.0, moving, 0.3, held)
    assert not c.ok and "never went to 0 V" in c.detail, c
    c = dead_man_check(samples, 10.0, moving, 0.3, (), unbidden=0.05)
    assert c.ok is None and "cannot tell" in c.detail and "must apply" not in c.detail, c
    c = dead_man_check(samples, 10.0, moving, 0.3, (), unbidden=0.001)
    assert not c.ok and "the driver must apply 0 V" in c.detail, c
    stops = _stream(10.0, 10.1, 0.1) + _stream(10.1, 11.5, 0.0)
    assert dead_man_check(stops, 10.0, moving, 0.3).ok


def test_check_driver_judges_the_stop_of_a_pushed_plant_by_its_applied_voltages(tmp_path):
    """The package's own plant with its disturbance acting all along (a slope, a push):
    the dead-man passes by the voltages the plant says it applied, whatever the motion."""
    # one run: a force that never stops leaves every run as unjudged as the first (the
    # runs again have their own test)
    r = _check(tmp_path, driver_args=["-p", "disturbance_t_start:=0.0", "-p",
                                      "disturbance_t_end:=1000.0", "-p",
                                      "disturbance_omega:=0.0"], tool_args=["--attempts", "1"])
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("dead-man"))
    assert " pass " in line and "by its applied_voltages" in line, r.stdout
    # and nothing is blamed on the driver: what the force spoils is not judged (exit 3)
    assert r.returncode in (0, 3) and "result: FAIL" not in r.stdout, r.stdout
    assert "running the sequence again" not in r.stdout


def _protocol(response, unbidden_at=lambda t: np.zeros(3), dt=0.005):
    """Samples and phases of check-driver's sequence on a synthetic base.

    ``response(u)``: the steady twist a push ``u`` gives; ``unbidden_at(t)``: the twist
    the base has with no command at time t (an outside force), added everywhere.
    """
    V, pulse, rest = 4.0, 1.0, 0.5
    seq = [("stream", (0.0, 0.0, 0.0), 2.0)]
    for name, u in (("wheel 1", (V, 0, 0)), ("wheel 2", (0, V, 0)), ("wheel 3", (0, 0, V)),
                    ("combination a", (V, V, V)), ("combination b", (V, -V, 0))):
        seq += [(name, u, pulse), (name + " rest", (0.0, 0.0, 0.0), rest)]
    seq += [("dead-man push", (V, V, V), pulse), ("dead-man silence", None, 1.5)]
    phases, samples, t = {}, [], 100.0
    for name, u, length in seq:
        phases[name] = (t, t + length)
        for k in range(int(round(length / dt))):
            tk = t + k * dt
            tw = np.zeros(3) if u is None or not any(u) else np.asarray(response(u), float)
            samples.append({"rx": tk, "stamp": int(tk * 1e9), "twist": tw + unbidden_at(tk),
                            "pose": (0.0, 0.0, 0.0), "frame": "odom", "child": "base_link"})
        t += length
    return samples, phases, phases["dead-man push"][1]


def test_an_outside_force_makes_failed_motion_checks_not_judged_never_a_fault():
    """A base pushed by an outside force (its motion with no command in the rests) whose
    pushes do not add up: the motion checks are not judged (n/j), never FAIL; a steady
    force on a linear base is judged against the rests and passes; the same broken
    superposition without any outside force is a FAIL, as before."""
    from twomr_sim.commissioning.checks import failed, unjudged
    from twomr_control.parameters.config import load_scenario
    opts = driver_check.options_from(load_scenario(PAPER_CONFIG).controller, "odom",
                                     "wheel_voltages", 4.0, 1.0, 5.0, 0.3,
                                     ("odom", "base_link"))
    from twomr_control.robot.kinematics import layout_jacobian
    J = np.asarray(layout_jacobian(opts.layout), float)
    linear = lambda u: 0.05 * np.linalg.pinv(J) @ np.asarray(u, float)   # noqa: E731
    broken = lambda u: linear(u) * (2.0 if sum(1 for x in u if x) > 1 else 1.0)  # noqa: E731
    steady = lambda t: np.array([0.0, 0.0, 0.02])                         # noqa: E731
    varying = lambda t: np.array([0.0, 0.0, 0.3 * np.cos(t)])             # noqa: E731

    def analyse(response, unbidden_at=lambda t: np.zeros(3)):
        samples, phases, t_last = _protocol(response, unbidden_at)
        return driver_check.analyse(samples, phases, opts, t_last)

    names = {c.name: c for c in analyse(linear, steady)}
    assert not failed(names.values()) and not unjudged(names.values()), names
    assert "judged against the motion with no command" in names["wiring"].detail
    checks = analyse(broken, varying)
    assert not failed(checks) and unjudged(checks), checks
    assert all("outside force" in c.detail for c in checks if c.ok is None)
    checks = analyse(broken)
    assert [n for n in failed(checks) if n.startswith("combination")] == [
        "combination [4.0, 4.0, 4.0] V", "combination [4.0, -4.0, 0.0] V"], checks


def test_the_sequence_runs_again_while_an_outside_force_leaves_checks_not_judged(monkeypatch):
    """Run 1 not judged (the base moved with no command), run 2 judged: the table is run
    2's with an 'attempts' row; a failed check, a busy verdict or the last attempt ends
    the runs at once."""
    from dataclasses import replace
    from twomr_control.parameters.config import load_scenario
    from twomr_sim.commissioning.checks import Check
    from twomr_sim.ros import check_driver as ros_check
    opts = replace(driver_check.options_from(load_scenario(PAPER_CONFIG).controller, "odom",
                                             "wheel_voltages", 4.0, 1.0, 5.0, 0.3,
                                             ("odom", "base_link")), attempts=3)
    n_j, ok, bad = (Check("wiring", None, "not judged"), Check("wiring", True, ""),
                    Check("wiring", False, "wheels 1 and 2 swapped"))

    def runs(*results):
        it = iter(results)
        calls = []
        monkeypatch.setattr(ros_check, "_one_run",
                            lambda r, o, s: calls.append(1) or next(it))
        monkeypatch.setattr(ros_check, "_cpu_times", lambda: None)
        return calls

    class Runner:
        phases = {}
    calls = runs(([n_j], False, None), ([ok], False, None))
    checks, stopped, busy = ros_check._sequence(Runner(), opts, lambda: False)
    assert len(calls) == 2 and [c.name for c in checks] == ["attempts", "wiring"]
    assert checks[0].ok and "run 2 of at most 3" in checks[0].detail
    for first in (([bad], False, None), ([n_j], False, "the CPUs were 100% busy"),
                  ([ok], False, None)):
        calls = runs(first, ([ok], False, None))
        checks, _, _ = ros_check._sequence(Runner(), opts, lambda: False)
        assert len(calls) == 1 and checks == first[0]
    calls = runs(*[([n_j], False, None)] * 3)
    checks, _, _ = ros_check._sequence(Runner(), opts, lambda: False)
    assert len(calls) == 3 and checks[-1].ok is None and "run 3 of at most 3" in \
        checks[0].detail
