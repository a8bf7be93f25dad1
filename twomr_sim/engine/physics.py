"""The plant a ``physics`` parameter names: the paper's model, or MuJoCo.

Pure module (standard library; MuJoCo only when a MuJoCo plant is made).
"""

from __future__ import annotations

from twomr_control.parameters.typed import typed

from .plant import Plant

__all__ = ["make_plant"]


def make_plant(values):
    """Return the plant ``plant_node``'s ``physics`` names, for its parameters ``values``.

    ``paper``: :class:`~twomr_sim.engine.plant.Plant` (the paper's model by RK4);
    ``mujoco``: :class:`~twomr_sim.engine.mujoco_plant.MujocoPlant` (raises
    :class:`~twomr_sim.engine.mujoco_plant.MujocoUnavailable` saying what to do when
    MuJoCo is missing or refuses the model).
    """
    if typed("plant_node", values).physics == "mujoco":
        from .mujoco_plant import MujocoPlant
        return MujocoPlant(values)
    return Plant(values)
