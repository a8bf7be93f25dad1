"""What one parameter is: its kind, default, unit, range, meaning and change policy.

:class:`ParamSpec` validates a value against all of that and says in words
what it accepts; :class:`ParamError` is what it raises.  The table of every
node's parameters is :mod:`twomr_control.parameters.table`.  Pure module (standard
library).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

DOUBLE, DOUBLE_ARRAY, STRING, BOOL, INTEGER, STRING_ARRAY = (
    "double", "double[]", "string", "bool", "integer", "string[]")

# What a run-time change of a parameter does: the one notion the nodes' declaration
# (read-only or not), their set-parameters callback, --help and the docs all read.
#: Read at start-up only; read-only in ROS (physical constants, wiring, modes).
FIXED = "fixed"
#: Taken into use from the next step on (timeouts, disturbance, noise, pause).
LIVE = "live"
#: The controller rebuilds its law with the new value; integral(e), a_hat and the
#: previous reference are carried over.
REBUILD = "rebuild"
#: The controller rebuilds its law and sets its state from the new value (a_hat := it).
RESET = "reset"
CHANGES = {FIXED: "read-only (set at start-up)", LIVE: "next step",
           REBUILD: "rebuilds the law, state kept", RESET: "rebuilds the law, a_hat reset"}


class ParamError(ValueError):
    """A parameter value outside what its spec accepts.

    ``str()`` names the node, the key, the value and the accepted range, so
    it can be shown to a user as it is.
    """

    def __init__(self, key: str, value, accepted: str, node: str = ""):
        self.key, self.value, self.accepted, self.node = key, value, accepted, node
        where = f"{node}.{key}" if node else key
        super().__init__(f"{where} = {value!r} is refused: expected {accepted}")


@dataclass(frozen=True)
class ParamSpec:
    """Name, type, default, unit, range and meaning of one parameter.

    ``low``/``high`` bound a number (or every element of an array);
    ``low_open`` makes the lower bound strict (``> low``).  ``length`` fixes
    an array's length (``multiple_of`` asks for a multiple instead, ``min_length``
    a shortest one: a wheel array takes one entry per wheel, three or more).
    ``change`` says what a run-time change does (:data:`FIXED`: refused, the
    parameter is read-only; :data:`LIVE`, :data:`REBUILD`, :data:`RESET`).
    ``laws`` names the controllers that use a controller parameter (empty:
    every one); a run-time change of one the running law does not use is
    refused, since it would do nothing.  ``angle`` marks an angle in radians
    (REP 103): a value beyond the range that reads as degrees is refused with
    its radian value.
    """

    name: str
    type: str
    default: object
    unit: str
    description: str
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    choices: tuple = ()
    length: int | None = None
    multiple_of: int | None = None
    min_length: int | None = None
    change: str = LIVE
    laws: tuple = ()
    angle: bool = False

    def __post_init__(self):
        if self.change not in CHANGES:
            raise ValueError(f"{self.name}: change {self.change!r} not in {sorted(CHANGES)}")

    @property
    def read_only(self) -> bool:
        """Tell whether a run-time change is refused (the parameter is fixed at start-up)."""
        return self.change == FIXED

    def change_text(self) -> str:
        """Say what a run-time change does, in words (``--help``, descriptors, docs)."""
        text = CHANGES[self.change]
        if self.laws and not self.read_only:
            text += " (used by " + ", ".join(self.laws) + ")"
        return text

    def used_by(self, law: str) -> bool:
        """Whether controller ``law`` uses this parameter (always, for other nodes)."""
        return not self.laws or law in self.laws

    def accepted(self) -> str:
        """Human-readable statement of what values are accepted."""
        if self.type == STRING and self.choices:
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type == BOOL:
            return "true or false"
        parts = []
        if self.low is not None or self.high is not None:
            lo = "-inf" if self.low is None else _fmt(self.low)
            hi = "inf" if self.high is None else _fmt(self.high)
            parts.append(f"{'(' if self.low_open else '['}{lo}, {hi}]")
        kind = {DOUBLE: "a float", INTEGER: "an integer", DOUBLE_ARRAY: "a list of floats",
                STRING: "a string", STRING_ARRAY: "a list of strings"}[self.type]
        if self.type == STRING_ARRAY:
            if self.min_length is not None:
                return f"a list of {self.min_length} or more different, non-empty strings"
            return kind if self.length is None else \
                f"a list of {self.length} different, non-empty strings"
        if self.length is not None:
            kind = f"a list of {self.length} floats"
        elif self.min_length is not None:
            kind = f"a list of {self.min_length} or more floats"
        elif self.multiple_of is not None:
            kind = f"a list of floats, length a multiple of {self.multiple_of}"
        if parts:
            kind += (" with every element in " if self.type == DOUBLE_ARRAY else " in ") + parts[0]
        if self.unit:
            kind += f" [{self.unit}]"
        return kind

    def validate(self, value, node: str = ""):
        """Return ``value`` normalised (arrays as tuples) or raise :class:`ParamError`."""
        err = ParamError(self.name, value, self.accepted(), node)
        if self.type == BOOL:
            if not isinstance(value, bool):
                raise err
            return value
        if self.type == STRING:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise err
            return value
        if self.type == INTEGER:
            if isinstance(value, bool) or not isinstance(value, int):
                raise err
            self._check_range(float(value), err)
            return value
        if self.type == DOUBLE:
            # ROS 2 parameters are typed: 10 is an integer, 10.0 a double.
            if not isinstance(value, float):
                raise ParamError(self.name, value, self.accepted()
                                 + " (write floats with a decimal point, e.g. 10.0)", node) \
                    if isinstance(value, int) and not isinstance(value, bool) else err
            try:
                self._check_range(value, err)
            except ParamError:
                raise self._degrees_hint([value], node, scalar=True) or err
            return value
        if self.type == STRING_ARRAY:
            if not isinstance(value, (list, tuple)) or not all(
                    isinstance(v, str) and v for v in value) or len(set(value)) != len(value) \
                    or (self.length is not None and len(value) != self.length) \
                    or len(value) < (self.min_length or 0):
                raise err
            return tuple(value)
        # DOUBLE_ARRAY
        if not isinstance(value, (list, tuple)) or not all(
                isinstance(v, float) for v in value):
            raise ParamError(self.name, value, self.accepted()
                             + " (every element a float with a decimal point, e.g. [1.0, 0.0])",
                             node)
        if (self.length is not None and len(value) != self.length) \
                or len(value) < (self.min_length or 0):
            raise err
        if self.multiple_of is not None and len(value) % self.multiple_of:
            raise err
        try:
            for v in value:
                self._check_range(v, err)
        except ParamError:
            raise self._degrees_hint(value, node) or err
        return tuple(value)

    def _degrees_hint(self, values, node: str, scalar: bool = False):
        """For an angle: the error that gives the radian value of what reads as degrees."""
        if not self.angle or not all(math.isfinite(v) and abs(v) <= 360.0 for v in values):
            return None
        rad = [round(math.radians(v), 6) for v in values]
        shown = rad[0] if scalar else rad
        return ParamError(self.name, values[0] if scalar else list(values),
                          f"{self.accepted()}: angles are in radians (REP 103); "
                          f"read as degrees that is {shown}", node)

    def _check_range(self, v: float, err: ParamError):
        if not math.isfinite(v):
            raise err
        if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
            raise err
        if self.high is not None and v > self.high:
            raise err


def _fmt(x: float) -> str:
    return f"{x:g}"


__all__ = ["BOOL", "CHANGES", "DOUBLE", "DOUBLE_ARRAY", "FIXED", "INTEGER", "LIVE", "REBUILD",
           "RESET", "STRING", "STRING_ARRAY", "ParamError", "ParamSpec"]
