"""twomr's controller side: the robot, its parameters, the laws, the reference, the contracts.

The rooms, bottom up (an import goes only to a room below, or to its own:
``test/test_architecture.py`` holds it):

=====================  ====  ==================================================
room                   rank  what it holds
=====================  ====  ==================================================
``robot``              0     the layout's Jacobians, the dynamics, odometry, URDF
``parameters``         1     the parameter table, typed structs, YAML reading
``laws``               2     AISMC, ISMC, PI, their estimators and rules
``reference``          2     the desired-twist profiles
``contracts``          2     topics, services, SROS2 policy, environment, docs
``ros``                3     the nodes: rclpy and messages only here
=====================  ====  ==================================================

Everything outside ``ros/`` imports numpy and the standard library only.

Until 0.9 the modules sat side by side in this folder (``twomr_control.law``,
``twomr_control.params``, ...).  Those paths still import for one release, as
the same module objects as their new homes, with a :class:`DeprecationWarning`
naming the new path; see ``twomr_msgs_docs/layout.md``.
"""

import importlib
import importlib.abc
import importlib.util
import sys
import warnings

__all__ = ["MOVED"]

#: Old module name (before the rooms) -> its module path now, inside this package.
MOVED = {
    "kinematics": "robot.kinematics", "model": "robot.model",
    "wheel_odometry": "robot.wheel_odometry", "description": "robot.description",
    "param_spec": "parameters.spec", "param_rows": "parameters.rows",
    "param_controller": "parameters.controller_rows", "param_rules": "parameters.rules",
    "params": "parameters.table", "typed_params": "parameters.typed",
    "scenario": "parameters.scenario", "config": "parameters.config",
    "law": "laws.law", "controller_base": "laws.controller_base",
    "sliding_mode": "laws.sliding_mode", "pid": "laws.pid", "estimators": "laws.estimators",
    "pose_integral": "laws.pose_integral", "reference_limits": "laws.reference_limits",
    "extremes": "laws.extremes", "controllers": "laws.controllers",
    "trajectory": "reference.trajectory",
    "interfaces": "contracts.interfaces", "security_policy": "contracts.security_policy",
    "environment": "contracts.environment", "gen_docs": "contracts.gen_docs",
}


class _OldPaths(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports ``twomr_control.<old>`` as the module now at ``twomr_control.<new>``."""

    def find_spec(self, fullname, path=None, target=None):
        package, _, name = fullname.rpartition(".")
        if package != __name__ or name not in MOVED:
            return None
        return importlib.util.spec_from_loader(fullname, self)

    def create_module(self, spec):
        new = f"{__name__}.{MOVED[spec.name.rpartition('.')[2]]}"
        warnings.warn(f"{spec.name} is now {new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module):
        """Nothing to run: the module is the new one, already imported."""


if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
    sys.meta_path.append(_OldPaths())


def __getattr__(name):
    """``from twomr_control import law`` (old style): the moved module, with the warning."""
    if name in MOVED:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
