"""The optional compiled plant stepper (twomr_sim.engine.jit) gives the pure path's numbers.

Skipped where numba is not installed (it is optional: requirements/optional.txt,
which ``make venv`` installs, so CI runs these).
"""

from dataclasses import replace

import numpy as np
import pytest

from twomr_sim.engine import jit
from twomr_sim.engine.plant import Plant
from twomr_sim.engine.simulator import simulate


def _runs(scenario, monkeypatch, controller="aismc", duration=None):
    out = {}
    for mode in ("0", "1"):
        monkeypatch.setenv(jit.ENV, mode)
        out[mode] = simulate(scenario, controller, duration=duration)
    return out["0"], out["1"]


def _plant_uses_jit(values):
    return Plant(values)._advance is not None


def test_default_is_pure_python(paper_scenario, monkeypatch):
    monkeypatch.delenv(jit.ENV, raising=False)
    assert not _plant_uses_jit(paper_scenario.plant)


def test_bad_value_names_the_variable(paper_scenario, monkeypatch):
    monkeypatch.setenv(jit.ENV, "yes")
    with pytest.raises(ValueError, match="TWOMR_JIT='yes': use auto, 0"):
        Plant(paper_scenario.plant)


def test_required_but_missing_says_how_to_install(paper_scenario, monkeypatch):
    monkeypatch.setattr(jit, "_compiled", False)       # as if numba were not installed
    monkeypatch.setenv(jit.ENV, "1")
    with pytest.raises(RuntimeError, match="pip install numba"):
        Plant(paper_scenario.plant)
    monkeypatch.setenv(jit.ENV, "auto")                # auto falls back to pure Python
    assert not _plant_uses_jit(paper_scenario.plant)


pytest.importorskip("numba")


def test_paper_run_bit_for_bit(paper_scenario, monkeypatch):
    # the whole paper U-turn, disturbance included: every column identical,
    # since the compiled loop performs rk4_step6's float operations in its order
    pure, fast = _runs(paper_scenario, monkeypatch)
    monkeypatch.setenv(jit.ENV, "1")
    assert _plant_uses_jit(paper_scenario.plant)
    for col in pure:
        np.testing.assert_array_equal(pure[col], fast[col], err_msg=col)


def test_general_layout_and_substeps_bit_for_bit(paper_scenario, monkeypatch):
    # a layout off the paper's (rhs_layout), wheels at unequal distances, one
    # inverted, three RK4 sub-steps per period, a disturbance along one wheel
    plant = dict(paper_scenario.plant,
                 wheel_angles=[1.5707963267948966, 3.490658503988659, 5.846852994181004],
                 wheel_distances=[0.17, 0.15, 0.19], wheel_signs=[1, -1, 1],
                 step_period=0.003, integration_step=0.001,
                 disturbance_t_start=1.0, disturbance_t_end=3.0,
                 disturbance_direction=[1.0, 0.0, 0.0])
    traj = dict(paper_scenario.trajectory, publish_period=0.003)
    sc = replace(paper_scenario, plant=plant, trajectory=traj)
    pure, fast = _runs(sc, monkeypatch, controller="pid", duration=12.0)
    assert np.ptp(pure["x"]) > 0.1                     # it moved: the comparison means something
    for col in pure:
        np.testing.assert_array_equal(pure[col], fast[col], err_msg=col)


def test_encoders_stay_on_the_pure_path(paper_scenario, monkeypatch):
    # encoders add up rim travel per sub-step: that loop is not compiled, and
    # its result must not depend on the switch
    plant = dict(paper_scenario.plant, encoder_counts_per_rev=64, gear_ratio=50.0,
                 wheel_radius=0.05)
    sc = replace(paper_scenario, plant=plant)
    pure, fast = _runs(sc, monkeypatch, duration=5.0)
    for col in pure:
        np.testing.assert_array_equal(pure[col], fast[col], err_msg=col)
