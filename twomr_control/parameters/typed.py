"""Typed parameters: one frozen dataclass per node, generated from the parameter table.

As ros2_controllers' generate_parameter_library hands its controllers a
``Params`` struct built from one YAML table, this module builds
:class:`PlantParams`, :class:`TrajectoryParams` and :class:`ControllerParams`
from :data:`twomr_control.parameters.table.NODES`: one field per parameter, of the
parameter's Python type (arrays are tuples), with its spec (unit, range,
change policy) in the field's metadata.  A struct is frozen and reads also
as a mapping (``p["rho"]``, ``dict(p)``), so code written for the validated
dicts takes it unchanged.  The laws, the plant and the reference take these
structs, and :class:`twomr_control.parameters.scenario.Scenario` holds one per node;
the table stays the one source, so a new parameter appears here, in
``--help``, in the ROS descriptors and in ``parameters.md`` at once.

    >>> p = typed("controller_node", defaults("controller_node"))
    >>> p.rho, p.voltage_limit
    ((4.0, 4.0, 8.0), 24.0)

Pure module (standard library).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

from .spec import BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING, STRING_ARRAY
from .table import NODES, defaults

#: Python type of each parameter kind of the table.
PY_TYPES = {DOUBLE: float, DOUBLE_ARRAY: tuple, STRING: str, BOOL: bool, INTEGER: int,
            STRING_ARRAY: tuple}


def _class_name(node: str) -> str:
    """``plant_node`` -> ``PlantParams``."""
    return node.removesuffix("_node").title().replace("_", "") + "Params"


def _from_values(cls, values):
    """Build the struct from a validated ``{name: value}`` (every name, nothing else)."""
    names = cls.__dataclass_fields__
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names and n != "use_sim_time"]
    if missing or extra:
        raise KeyError(f"{cls.node}: " + (f"missing {', '.join(missing)}" if missing else "")
                       + ("; " if missing and extra else "")
                       + (f"unknown {', '.join(extra)}" if extra else ""))
    return cls(**{n: tuple(values[n]) if isinstance(values[n], list) else values[n]
                  for n in names})


def _as_dict(self) -> dict:
    """Return ``{name: value}``, as the table's validation and the ROS nodes keep them."""
    return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def _getitem(self, name: str):
    """Return the value of parameter ``name`` (``KeyError`` for a name the node lacks)."""
    if name not in self.__dataclass_fields__:
        raise KeyError(name)
    return getattr(self, name)


def _iter(self):
    return iter(self.__dataclass_fields__)


def _len(self) -> int:
    return len(self.__dataclass_fields__)


def _make(node: str) -> type:
    specs = NODES[node]
    doc = [f"``{node}``'s parameters (generated from the table).", "", "Attributes", "-" * 10]
    for s in specs:
        doc.append(f"{s.name} : {PY_TYPES[s.type].__name__}")
        doc.append(f"    {s.description} [{s.unit or '-'}]")
    cls = dataclasses.make_dataclass(
        _class_name(node),
        [(s.name, PY_TYPES[s.type], dataclasses.field(metadata={"spec": s})) for s in specs],
        bases=(Mapping,), frozen=True,
        namespace={"node": node, "from_values": classmethod(_from_values),
                   "as_dict": _as_dict, "replace": dataclasses.replace,
                   "__getitem__": _getitem, "__iter__": _iter, "__len__": _len})
    cls.__doc__ = "\n".join(doc)
    cls.__module__ = __name__
    return cls


PlantParams = _make("plant_node")
TrajectoryParams = _make("trajectory_node")
ControllerParams = _make("controller_node")
#: The struct class of each node.
CLASSES = {c.node: c for c in (PlantParams, TrajectoryParams, ControllerParams)}


def typed(node: str, values):
    """Return ``values`` (a validated dict, or already the struct) as ``node``'s struct."""
    cls = CLASSES[node]
    return values if isinstance(values, cls) else cls.from_values(values)


def default_params(node: str):
    """Return the struct of ``node``'s defaults."""
    return typed(node, defaults(node))


__all__ = ["CLASSES", "ControllerParams", "PY_TYPES", "PlantParams", "TrajectoryParams",
           "default_params", "typed"]
