"""Parameter specs and params-file validation: bad input names key, value and range."""

import pytest

from twomr_control.parameters.config import ConfigError, load_scenario
from twomr_control.parameters.table import NODES, ParamError, defaults, validate_node
from twomr_control.parameters.typed import typed

from conftest import PAPER_CONFIG


def test_paper_config_loads_and_equals_spec_defaults(paper_scenario):
    # The spec defaults are the paper scenario, so a node started without a
    # params file behaves like the paper.
    for node, values in paper_scenario.by_node().items():
        assert values == typed(node, defaults(node)), node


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
    f = write(tmp_path, "/**:\n  ros__parameters:\n    use_sim_time: true\n"
                        "/robot1/plant_node:\n  ros__parameters:\n    mass: 12.0\n")
    assert load_scenario(f, namespace="/robot1").plant["mass"] == 12.0
    assert load_scenario(f).plant["mass"] == 9.5       # the root node: not its block


def test_blocks_apply_by_fully_qualified_name_as_ros_2_matches_them(tmp_path):
    """A normal multi-robot file: each robot's block, shared ones by wildcard, in order."""
    from twomr_control.parameters.config import matches
    f = write(tmp_path, "controller_node:\n  ros__parameters:\n    rho: [1.0, 1.0, 1.0]\n"
                        "/robot1/controller_node:\n  ros__parameters:\n"
                        "    rho: [2.0, 2.0, 2.0]\n"
                        "/**/plant_node:\n  ros__parameters:\n    mass: 11.0\n"
                        "/robot2/*:\n  ros__parameters:\n    use_sim_time: true\n"
                        "/robot2/plant_node:\n  ros__parameters:\n    mass: 13.0\n")
    root, r1, r2 = (load_scenario(f, namespace=ns) for ns in ("", "/robot1", "/robot2"))
    assert root.controller["rho"] == (1.0, 1.0, 1.0) and root.plant["mass"] == 11.0
    assert r1.controller["rho"] == (2.0, 2.0, 2.0) and r1.plant["mass"] == 11.0
    assert r2.controller["rho"] == defaults("controller_node")["rho"]
    assert r2.plant["mass"] == 13.0                    # the later block wins
    for pattern, fqn, ok in (("/**", "/a/b/c", True), ("/**/plant_node", "/plant_node", True),
                             ("/*/plant_node", "/plant_node", False),
                             ("/a/*", "/a/plant_node", True), ("/a/*", "/a/b/plant_node", False),
                             ("/plant_node", "/a/plant_node", False)):
        assert matches(pattern, fqn) is ok, (pattern, fqn)
    # another robot's block is checked too, and one name twice is refused
    with pytest.raises(ConfigError, match=r":4:.*rho"):
        load_scenario(write(tmp_path, "controller_node: {ros__parameters: {}}\n"
                                      "/robot9/controller_node:\n  ros__parameters:\n"
                                      "    rho: [1.0]\n"))
    with pytest.raises(ConfigError, match="configured twice"):
        load_scenario(write(tmp_path, "controller_node: {ros__parameters: {}}\n"
                                      "/controller_node: {ros__parameters: {}}\n"))


def test_a_key_given_twice_and_an_empty_file_are_refused(tmp_path):
    with pytest.raises(ConfigError, match=r":4: key 'rho' given twice.*first at line 3"):
        load_scenario(write(tmp_path, "controller_node:\n  ros__parameters:\n"
                                      "    rho: [1.0, 1.0, 1.0]\n    rho: [2.0, 2.0, 2.0]\n"))
    with pytest.raises(ConfigError, match="holds no parameters"):
        load_scenario(write(tmp_path, "# nothing here\n"))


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
