"""What a bring-up of the three nodes starts: overrides, validation, command lines.

Pure module (standard library and :mod:`twomr_control`): no rclpy.  Both
``twomr bringup`` (:mod:`twomr_sim.ros.bringup`) and the launch file
(``launch/twomr.launch.py``) call :func:`plan`, so the two start the same
system, and both refuse a bad override before any node starts, through the
same validation as the params file (:func:`twomr_control.parameters.config.load_scenario`).
"""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path
from typing import NamedTuple

import yaml

from twomr_control.parameters.config import (ConfigError, load_scenario, merged_params_text,
                                             params_paths)
from twomr_control.parameters.table import NODES
from twomr_control.parameters.scenario import Scenario

#: Where override errors are said to come from (ConfigError's "file").
OVERRIDES_SOURCE = "overrides"


def default_ros_env(env=None) -> dict:
    """Environment for the nodes: DDS on this machine unless the caller chose otherwise."""
    env = dict(os.environ if env is None else env)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def lockstep_overrides(scenario: Scenario) -> dict:
    """Parameter overrides per node that turn a params file into a lockstep simulation."""
    return {
        "plant_node": {"lockstep": True},
        # the trajectory takes its time from the /clock messages it reacts to: no
        # use_sim_time, which would subscribe /clock a second time in that node
        "trajectory_node": {"publish_on_clock": True, "stamped": True},
        "controller_node": {"use_sim_time": True, "cmd_vel_stamped": True,
                            "reference_sync_period":
                                float(scenario.trajectory["publish_period"])},
    }


def parse_param_override(text: str) -> tuple:
    """``NODE.NAME:=VALUE`` (VALUE read as YAML, as ``-p`` does) -> ``(node, name, value)``.

    Raises ValueError with what is expected.
    """
    key, sep, raw = text.partition(":=")
    node, dot, name = key.partition(".")
    if not sep or not dot or not node or not name:
        raise ValueError(f"--param {text!r}: expected NODE.NAME:=VALUE, e.g. "
                         "controller_node.rho:=[4.0,4.0,6.0] (nodes: " + ", ".join(NODES) + ")")
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ValueError(f"--param {text!r}: the value is not valid YAML") from None
    return node, name, value


class SystemPlan(NamedTuple):
    """A validated bring-up: the scenario as the nodes will see it, and the overrides."""

    params: tuple        #: the params files, in the order they are read
    scenario: Scenario   #: params file + overrides, validated
    overrides: dict      #: ``{node: {name: value}}`` set on top of the params file
    lockstep: bool
    duration: float | None


def plan(params, lockstep: bool = False, duration: float | None = None,
         extra: dict | None = None, namespace: str = "") -> SystemPlan:
    """Validate the params file(s) with the overrides bring-up adds; raises ConfigError.

    ``params``: one file or a sequence of them, read in order (later keys win).

    ``extra``: user overrides ``{node: {name: value}}`` (``--controllers``,
    ``--param``, the launch file's arguments).  In lockstep ``duration`` [s]
    becomes the plant's ``stop_time``.  ``namespace``: the nodes' (their blocks
    are matched by fully qualified name, as the nodes do).
    """
    base = load_scenario(params, namespace=namespace)
    over = lockstep_overrides(base) if lockstep else {n: {} for n in NODES}
    if lockstep and duration:
        over["plant_node"]["stop_time"] = float(duration)
    for node, kv in (extra or {}).items():
        if node not in over:
            raise ConfigError(OVERRIDES_SOURCE, 0, f"unknown node {node!r}: expected one of "
                              + ", ".join(NODES))
        over[node].update(kv)
    scenario = load_scenario(params, overrides=over, overrides_source=OVERRIDES_SOURCE,
                             namespace=namespace)
    return SystemPlan(tuple(str(f) for f in params_paths(params)), scenario, over, lockstep,
                      duration)


def run_mode(p: SystemPlan, record: bool = False) -> frozenset:
    """Return the graph mode of a bring-up of ``p`` (modes.graph_mode's flags).

    ``record``: the bring-up records (``--record``).  What decides which
    topics and services each process creates, so which policy it needs.
    """
    from twomr_control.contracts.modes import graph_mode
    s = p.scenario
    return graph_mode(s.plant, s.controller, s.trajectory, p.lockstep, record,
                      bool(p.overrides["controller_node"].get("use_sim_time", False)),
                      bool(p.overrides["trajectory_node"].get("use_sim_time", False)))


def ros_arg_text(value) -> str:
    """Write a parameter value as ``-p name:=TEXT`` needs it (ROS reads TEXT as YAML)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(ros_arg_text(v) for v in value) + "]"
    return repr(value) if isinstance(value, float) else str(value)


def executable(name: str) -> str:
    """Path of a twomr executable: next to this Python (venv), on PATH, or lib/twomr."""
    here = Path(sys.executable).parent / name
    if here.exists():
        return str(here)
    found = shutil.which(name)
    if found:
        return found
    try:
        from ament_index_python.packages import get_package_prefix
        cand = Path(get_package_prefix("twomr")) / "lib" / "twomr" / name
        if cand.exists():
            return str(cand)
    except Exception:
        pass
    raise FileNotFoundError(f"executable {name!r} not found: install the package "
                            "(make venv, or colcon build and source install/setup.bash)")


def node_commands(p: SystemPlan, namespace: str = "") -> dict:
    """``{node: argv}`` for the three nodes: the params file, then the overrides."""
    cmds = {}
    for node in NODES:
        argv = [executable(node), "--ros-args"]
        for f in p.params:
            argv += ["--params-file", f]
        if namespace:
            argv += ["-r", f"__ns:={namespace}"]
        for k, v in p.overrides[node].items():
            argv += ["-p", f"{k}:={ros_arg_text(v)}"]
        cmds[node] = argv
    return cmds


def bag_custom_data(p: SystemPlan, namespace: str = "") -> dict:
    """Return what a bag stores about itself: params, overrides, namespace, version."""
    from .. import __version__
    return {"twomr.version": __version__, "twomr.params_file": ", ".join(p.params),
            "twomr.params": merged_params_text(p.params),
            "twomr.overrides": json.dumps(p.overrides, sort_keys=True),
            "twomr.namespace": namespace or "/"}
