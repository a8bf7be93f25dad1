"""Parameter specs and params-file validation: bad input names key, value and range."""

import pytest

from twomr_control.config import ConfigError, load_scenario
from twomr_control.params import NODES, ParamError, defaults, validate_node

from conftest import PAPER_CONFIG


def test_paper_config_loads_and_equals_spec_defaults(paper_scenario):
    # The spec defaults are the paper scenario, so a node started without a
    # params file behaves like the paper.
    for node, values in paper_scenario.by_node().items():
        assert values == defaults(node), node


def test_every_spec_is_self_consistent():
    for node, specs in NODES.items():
        for s in specs:
            assert s.description and s.accepted()
            s.validate(s.default, node)            # the default is accepted
            if s.type.startswith("double"):
                assert s.unit, f"{node}.{s.name} has no unit"


def write(tmp_path, text):
    p = tmp_path / "p.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("block,key,value,fragment", [
    ("plant_node", "mass", "-1.0", "[0.001, 10000] [kg]"),
    ("controller_node", "delta", "[0.05, 0.0, 0.6]", "every element in [1e-09, 1000]"),
    ("controller_node", "controller", "lqr", "one of 'aismc', 'ismc', 'pid'"),
    ("controller_node", "rho", "[1.0, 2.0]", "a list of 3 floats"),
    ("plant_node", "mass", "10", "decimal point"),
    ("controller_node", "gains", "[1.0]", "unknown parameter controller_node.gains"),
    ("trajectory_node", "profile", "circle", "one of 'paper_uturn'"),
])
def test_bad_values_name_key_value_and_range(tmp_path, block, key, value, fragment):
    p = write(tmp_path, f"{block}:\n  ros__parameters:\n    voltage_limit: 24.0\n"
                        f"    {key}: {value}\n" if block != "trajectory_node" else
              f"{block}:\n  ros__parameters:\n    duration: 5.0\n    {key}: {value}\n")
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert f"{p}:4:" in msg and key in msg and fragment in msg, msg


def test_unknown_node_and_bad_structure(tmp_path):
    with pytest.raises(ConfigError, match=r"p.yaml:1: unknown node 'planner'"):
        load_scenario(write(tmp_path, "planner:\n  ros__parameters: {}\n"))
    with pytest.raises(ConfigError, match="ros__parameters"):
        load_scenario(write(tmp_path, "plant_node:\n  mass: 1.0\n"))
    with pytest.raises(ConfigError, match=r"only use_sim_time"):
        load_scenario(write(tmp_path, "/**:\n  ros__parameters:\n    mass: 1.0\n"))


def test_namespaced_blocks_and_wildcard_use_sim_time(tmp_path):
    sc = load_scenario(write(tmp_path, "/**:\n  ros__parameters:\n    use_sim_time: true\n"
                                       "/robot1/plant_node:\n  ros__parameters:\n"
                                       "    mass: 12.0\n"))
    assert sc.plant["mass"] == 12.0


def test_unparsable_and_missing_files(tmp_path):
    with pytest.raises(ConfigError, match=r"p.yaml:4: not valid YAML"):
        load_scenario(write(tmp_path, "plant_node:\n  ros__parameters:\n    mass: [1.0\n"))
    with pytest.raises(ConfigError, match=r"nope.yaml: cannot read"):
        load_scenario(tmp_path / "nope.yaml")


def test_cross_parameter_checks(tmp_path):
    with pytest.raises(ConfigError, match="a_hat_initial"):
        load_scenario(write(tmp_path, "controller_node:\n  ros__parameters:\n"
                                      "    a_hat_initial: [0.5, 0.5, 99.0]\n"))
    with pytest.raises(ConfigError, match=r":3:.*integration_step.*<= step_period"):
        load_scenario(write(tmp_path, "plant_node:\n  ros__parameters:\n"
                                      "    integration_step: 0.01\n"))
    with pytest.raises(ParamError, match="strictly"):
        validate_node("trajectory_node", {"segments": (1.0, 0.0, 0.0, 0.0, 1.0, 0., 0., 0.)})


def test_paper_config_path_exists():
    assert PAPER_CONFIG.is_file()
