"""check-driver's wiring diagnosis on N != 3 wheels (twomr_sim.commissioning.wiring).

The responses come from the simulated plant itself (paper friction, no noise), pushed
as check-driver pushes it, with the motor channels swapped or inverted: every single
fault must be named, a look-alike listed beside it where the pushes cannot tell them
apart, and the configured wiring pass (an X-drive and a "+" base; check-driver itself on
an X-drive over DDS: test_omni_wheels.py).
"""

import itertools
import math
import subprocess

import numpy as np
import pytest

from twomr_control.parameters.config import load_scenario
from twomr_control.robot.kinematics import layout_jacobian
from twomr_sim.commissioning import driver_check
from twomr_sim.commissioning.wiring import (AXES, body_pushes, diagnose_wiring_wheels,
                                            predicted_twists, unequal_push)
from twomr_sim.engine.plant import Plant

from conftest import PAPER_CONFIG
from ros_helpers import BIN

XDRIVE = PAPER_CONFIG.parent / "xdrive.yaml"
#: A "+" base: four wheels at 0, 90, 180, 270 deg, one motor mounted reversed.
PLUS = {"wheel_angles": [0.0, math.pi / 2, math.pi, 3 * math.pi / 2],
        "wheel_distances": [0.0] * 4, "wheel_signs": [1.0, 1.0, -1.0, 1.0]}


def _base(plus: bool):
    over = {"plant_node": {"disturbance_amplitude": 0.0}}
    if plus:
        over["plant_node"].update(PLUS)
        over["controller_node"] = {"nominal_" + k: v for k, v in PLUS.items()}
    sc = load_scenario([PAPER_CONFIG, XDRIVE], overrides=over)
    layout = {k: sc.controller["nominal_" + k]
              for k in ("r_o", "wheel_angles", "wheel_distances", "wheel_signs")}
    return sc.plant, layout


def _response(values, S, U, seconds=0.8):
    """Steady twists of the plant driven through the wiring S: one column per push."""
    cols = []
    for u in U.T:
        p = Plant(values)
        n = int(round(seconds / values["step_period"]))
        tw = []
        for i in range(n):
            p.step(tuple(S @ u))
            if i >= n // 2:
                tw.append(p.measure()[1])
        cols.append(np.mean(tw, axis=0))
    return np.column_stack(cols)


def _single_faults(n):
    eye = np.eye(n)
    yield "", eye
    for i in range(n):
        S = eye.copy()
        S[i, i] = -1.0
        yield f"wheel {i + 1} inverted", S
    for i, j in itertools.combinations(range(n), 2):
        S = eye.copy()
        S[[i, j]] = S[[j, i]]
        yield f"wheels {i + 1} and {j + 1} swapped", S


@pytest.mark.parametrize("plus", [False, True], ids=["xdrive", "plus"])
def test_every_single_wiring_fault_is_named(plus):
    values, layout = _base(plus)
    J = layout_jacobian(layout)
    U = np.column_stack(list(body_pushes(4.0, J).values()))
    for fault, S in _single_faults(len(J)):
        d = diagnose_wiring_wheels(_response(values, S, U), J, U, layout["r_o"])
        if not fault:
            assert d["ok"] and not d["faults"], d
            continue
        named = d["faults"] + d["alternatives"]
        assert not d["ok"] and any(f.startswith(fault) for f in named), (fault, d)
        assert len(d["faults"]) == 1, d              # one fault, not a guess of two


def test_the_xdrive_s_look_alikes_are_listed_together():
    """J^+ S J is the same for wheels 1-2 and 3-4 swapped on an X-drive (and for 1-4 and
    2-3): the pushes cannot tell them apart, so the finding names both."""
    values, layout = _base(False)
    J = layout_jacobian(layout)
    U = np.column_stack(list(body_pushes(4.0, J).values()))
    S = np.eye(4)[[1, 0, 2, 3]]
    d = diagnose_wiring_wheels(_response(values, S, U), J, U, layout["r_o"])
    said = d["faults"] + d["alternatives"]
    assert {"wheels 1 and 2 swapped", "wheels 3 and 4 swapped"} <= set(said), d
    P12 = predicted_twists(J, S, U)
    P34 = predicted_twists(J, np.eye(4)[[0, 1, 3, 2]], U)
    np.testing.assert_allclose(P12, P34, atol=1e-12)


def test_no_single_fault_looks_like_the_configured_wiring():
    """Whatever the pushes cannot tell apart, a miswired base never passes as wired."""
    for plus in (False, True):
        _, layout = _base(plus)
        J = layout_jacobian(layout)
        U = np.column_stack(list(body_pushes(4.0, J).values()))
        ok = predicted_twists(J, np.eye(len(J)), U)
        for fault, S in list(_single_faults(len(J)))[1:]:
            d = diagnose_wiring_wheels(ok, J, U, layout["r_o"])
            assert d["ok"], fault
            d = diagnose_wiring_wheels(predicted_twists(J, S, U), J, U, layout["r_o"])
            assert not d["ok"], fault


def test_a_response_no_single_fault_explains_says_so():
    _, layout = _base(False)
    J = layout_jacobian(layout)
    U = np.column_stack(list(body_pushes(4.0, J).values()))
    R = np.array([[1.0, 0.3, -0.2], [0.5, -0.1, 0.9], [2.0, 1.0, 0.4]]) * 1e-3
    d = diagnose_wiring_wheels(R, J, U, layout["r_o"])
    assert not d["ok"] and "no single swapped or inverted wheel" in d["faults"][0], d


def test_the_pushes_of_n_wheels_drive_the_body_axes():
    _, layout = _base(False)
    J = layout_jacobian(layout)
    pushes = driver_check.push_voltages(4.0, J)
    assert tuple(pushes) == AXES == driver_check.single_pushes(4)
    for k, name in enumerate(AXES):
        u = np.array(pushes[name])
        assert np.max(np.abs(u)) == pytest.approx(4.0)
        nu = np.linalg.pinv(J) @ u                    # along axis k alone
        assert abs(nu[k]) > 0 and np.allclose(np.delete(nu, k), 0.0, atol=1e-12)
    assert driver_check.dead_man_push(4.0, J) == pushes["body w"] == (4.0,) * 4
    # three wheels keep their pushes and dead-man push
    J3 = layout_jacobian({"r_o": 0.17, "wheel_angles": [0.0, 2.0943951023931953,
                                                        4.1887902047863905],
                          "wheel_distances": [0.0] * 3, "wheel_signs": [1.0] * 3})
    assert driver_check.push_voltages(4.0, J3) == driver_check.push_voltages(4.0)
    assert driver_check.dead_man_push(4.0, J3) == (4.0, 4.0, 4.0)


def test_pushes_at_unequal_wheel_speeds_are_refused_before_any_work():
    """Five wheels on a circle, a hexagon, an X-drive with one wheel further out: some
    push would drive its wheels at unequal speeds, where friction bends the response
    (on five wheels a correctly wired base then fitted no explanation), so check-driver
    refuses them in one line, exit 2, before it starts rclpy."""
    for n, off in ((5, 0.0), (6, 0.0)):
        J = layout_jacobian({"r_o": 0.2, "wheel_angles": [math.radians(off + 360.0 * i / n)
                                                          for i in range(n)],
                             "wheel_distances": [0.0] * n, "wheel_signs": [1.0] * n})
        assert "unequal speeds" in unequal_push(J)
    for plus in (False, True):
        assert unequal_push(layout_jacobian(_base(plus)[1])) is None
    r = subprocess.run([str(BIN / "twomr"), "check-driver", "--params", str(PAPER_CONFIG),
                        "--params", str(XDRIVE), "-p",
                        "controller_node.nominal_wheel_distances:=[0.2, 0.2, 0.25, 0.2]"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "body w push would drive the wheels at unequal speeds (0.80, 1.00" in r.stderr
