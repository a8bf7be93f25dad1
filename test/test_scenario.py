"""The scenario is typed once: frozen structs from the params file to the kernels."""

import dataclasses

import numpy as np
import pytest

from twomr_control.parameters import typed as typed_params
from twomr_control.parameters.config import load_scenario
from twomr_control.parameters.scenario import Scenario
from twomr_sim.engine.batch import simulate_batch
from twomr_sim.engine.simulator import simulate

from conftest import PAPER_CONFIG


def test_load_scenario_gives_the_typed_structs_read_also_by_name():
    sc = load_scenario(PAPER_CONFIG)
    assert isinstance(sc.plant, typed_params.PlantParams)
    assert isinstance(sc.trajectory, typed_params.TrajectoryParams)
    assert isinstance(sc.controller, typed_params.ControllerParams)
    assert sc.plant["mass"] == sc.plant.mass == 9.5
    assert "mass" in sc.plant and "rho" not in sc.plant
    assert dict(sc.controller)["rho"] == sc.controller.rho
    with pytest.raises(KeyError):
        sc.plant["rho"]


def test_a_scenario_cannot_be_edited_in_place_only_replaced():
    sc = load_scenario(PAPER_CONFIG)
    with pytest.raises(TypeError):
        sc.plant["mass"] = 1.0                        # not a dict any more
    with pytest.raises(dataclasses.FrozenInstanceError):
        sc.plant = sc.plant
    heavier = sc.with_values(plant={"mass": 12.0}, controller={"controller": "pi"})
    assert (heavier.plant.mass, heavier.controller.controller) == (12.0, "pi")
    assert (sc.plant.mass, sc.controller.controller) == (9.5, "aismc")
    assert heavier.trajectory is sc.trajectory
    with pytest.raises(TypeError):
        sc.with_values(plant={"not_a_parameter": 1.0})


def test_a_scenario_built_from_dicts_equals_the_loaded_one():
    sc = load_scenario(PAPER_CONFIG)
    assert Scenario(**{f: dict(getattr(sc, f)) for f in ("plant", "trajectory",
                                                         "controller")}) == sc


def test_no_layer_below_the_params_file_types_a_dict_again(monkeypatch):
    # load_scenario types each node once; a single run and both batch engines
    # then take the structs as they are (typing a dict again would raise here)
    sc = load_scenario(PAPER_CONFIG).with_values(trajectory={"duration": 1.0})

    def typed_again(cls, values):
        raise AssertionError(f"{cls.node} typed again from a {type(values).__name__}")

    for cls in typed_params.CLASSES.values():
        monkeypatch.setattr(cls, "from_values", classmethod(typed_again))
    run = simulate(sc, "aismc")
    table = {"mass": np.array([9.0, 10.0])}
    for engine in ("numpy", "numba"):
        out = simulate_batch(sc, "aismc", table, 2, engine=engine)
        assert np.all(np.isfinite(out["final_x"]))
    assert np.isfinite(run["x"][-1])
