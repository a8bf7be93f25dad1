"""The scenario: the three nodes' typed parameters, built once from the params files.

:func:`twomr_control.parameters.config.load_scenario` validates the files against the
table and hands the result here; from then on every layer (the single run,
the batch, the commissioning loop, the bring-up) reads the same three frozen
structs of :mod:`.typed`, by attribute (``scenario.plant.mass``) or by
name (``scenario.plant["mass"]``), and none converts a dict again.  A changed
scenario is a new one (:meth:`Scenario.with_values`); nothing edits one in
place, so a scenario handed to a worker, a bag's metadata or a report cannot
change under it.

    >>> sc = Scenario()
    >>> sc.plant.mass, sc.with_values(plant={"mass": 12.0}).plant.mass
    (9.5, 12.0)

Pure module (standard library).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from .typed import ControllerParams, PlantParams, TrajectoryParams, default_params, typed

__all__ = ["Scenario"]

#: The scenario's field of each node.
_FIELDS = {"plant": "plant_node", "trajectory": "trajectory_node",
           "controller": "controller_node"}


@dataclass(frozen=True)
class Scenario:
    """Validated parameters of the three nodes, as the params files give them.

    Parameters
    ----------
    plant, trajectory, controller : typed struct or mapping
        Each node's parameters: its struct of :mod:`.typed`, or a
        complete ``{name: value}`` (every name of the node's table), typed
        here once.  Omitted: the table's defaults.

    """

    plant: PlantParams = field(default_factory=lambda: default_params("plant_node"))
    trajectory: TrajectoryParams = field(
        default_factory=lambda: default_params("trajectory_node"))
    controller: ControllerParams = field(
        default_factory=lambda: default_params("controller_node"))

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, typed(_FIELDS[f.name], getattr(self, f.name)))

    def wheel_mismatch(self) -> str | None:
        """Say why the plant and the controller cannot drive each other's wheels, or None.

        The simulated plant's layout (``wheel_angles``) and the controller's
        (``nominal_wheel_angles``) must have as many wheels: the controller sends
        one voltage per wheel of its own.  Checked wherever both run (a real
        base's driver replaces the plant: its block is not read then).
        """
        n_p = len(self.plant.wheel_angles)
        n_c = len(self.controller.nominal_wheel_angles)
        if n_p == n_c:
            return None
        return (f"plant_node.wheel_angles has {n_p} wheels and "
                f"controller_node.nominal_wheel_angles {n_c}: the controller would send "
                f"{n_c} voltages to a base of {n_p} wheels")

    def by_node(self) -> dict:
        """Return ``{node: struct}`` in the table's node order."""
        return {node: getattr(self, name) for name, node in _FIELDS.items()}

    def with_values(self, plant=None, trajectory=None, controller=None) -> "Scenario":
        """Return a new scenario with some parameters of some nodes changed.

        Each argument is ``{name: value}`` for that node (names of its table;
        an unknown one raises ``TypeError``).  The values are taken as given:
        callers change parameters they computed or validated themselves.
        """
        changes = {"plant": plant, "trajectory": trajectory, "controller": controller}
        return replace(self, **{name: getattr(self, name).replace(**values)
                                for name, values in changes.items() if values})
