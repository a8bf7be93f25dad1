"""The paper's robot and disturbance built from the parameter table, for unit tests.

The model classes have no defaults of their own (the table is the one source
of truth), so tests take the table's values and change what they need.
"""

from dataclasses import replace

from twomr_control.robot.model import NominalModel
from twomr_control.parameters.table import defaults
from twomr_sim.engine.plant import disturbance, robot_params

PLANT_DEFAULTS = defaults("plant_node")
CONTROLLER_DEFAULTS = defaults("controller_node")


def paper_robot(**changes):
    """:class:`RobotParams` of the table's defaults (the paper's), with ``changes``."""
    return replace(robot_params(PLANT_DEFAULTS), **changes)


def paper_disturbance(**changes):
    """The table's disturbance (the paper's n = 5 cos(t) on [15, 25) s), with ``changes``."""
    return replace(disturbance(PLANT_DEFAULTS), **changes)


def paper_nominal_model():
    return NominalModel.from_params(paper_robot())
