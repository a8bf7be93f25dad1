"""ROS glue shared by the nodes: parameters from the specs, throttled logs, --help.

A node's process (entry point, spin, bounded shutdown) is :mod:`.node_process`.

Parameters (:class:`NodeParameters`) come from :mod:`twomr_control.parameters.table`.

Every node declares its parameters from the specs (description with unit,
range, read-only flag in the ``ParameterDescriptor``), checks the values
it starts with, and checks every run-time change: a bad request is refused
with the reason the spec gives, and the node keeps its previous value.  A
bad value in a params file is reported in one log line and replaced by the
default, so the node still starts.
"""

from __future__ import annotations

import argparse
import sys
import time

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.parameter import Parameter

from ..parameters import config as params_file
from ..parameters.spec import BOOL, DOUBLE, DOUBLE_ARRAY, INTEGER, STRING, STRING_ARRAY, ParamError
from ..parameters.rules import check_consistency
from ..parameters.table import NODES, spec_map

_ROS_TYPE = {DOUBLE: ParameterType.PARAMETER_DOUBLE,
             DOUBLE_ARRAY: ParameterType.PARAMETER_DOUBLE_ARRAY,
             STRING: ParameterType.PARAMETER_STRING, BOOL: ParameterType.PARAMETER_BOOL,
             INTEGER: ParameterType.PARAMETER_INTEGER,
             STRING_ARRAY: ParameterType.PARAMETER_STRING_ARRAY}


def descriptor(spec) -> ParameterDescriptor:
    """``ParameterDescriptor`` for one spec: description, unit, range, read-only."""
    d = ParameterDescriptor(name=spec.name, type=_ROS_TYPE[spec.type],
                            read_only=spec.read_only)
    unit = f" [{spec.unit}]" if spec.unit else ""
    d.description = f"{spec.description}{unit} Run-time change: {spec.change_text()}."
    d.additional_constraints = "accepted: " + spec.accepted()
    if spec.type == DOUBLE and spec.low is not None and spec.high is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.low),
                                                     to_value=float(spec.high), step=0.0)]
    elif spec.type == INTEGER and spec.low is not None and spec.high is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.low), to_value=int(spec.high),
                                        step=1)]
    return d


def _py(value):
    """Parameter value in the spec's Python form (arrays as tuples of float)."""
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, list):
        return tuple(value)
    return value


def params_files_in(argv) -> list:
    """Return the ``--params-file`` paths among the ROS arguments of ``argv``."""
    out, ros = [], False
    for i, a in enumerate(argv):
        if a == "--ros-args":
            ros = True
        elif a == "--" and ros:
            ros = False
        elif ros and a == "--params-file" and i + 1 < len(argv):
            out.append(argv[i + 1])
    return out


class NodeParameters:
    """Declares ``node``'s parameters from its specs and keeps ``values`` valid.

    ``on_change(changed: dict)`` is called after a run-time change has been
    accepted, with the new values of the changed parameters.
    """

    def __init__(self, node, spec_node: str, on_change=None, argv=None):
        self.node, self.spec_node = node, spec_node
        self.specs = spec_map(spec_node)
        self.on_change = on_change
        log = node.get_logger()
        self._check_params_files(sys.argv if argv is None else argv)
        self.values = {}
        for name, spec in self.specs.items():
            self.values[name] = self._declare(name, spec, log)
        while True:  # cross-parameter rules: fall back to defaults, say which
            try:
                check_consistency(spec_node, self.values)
                break
            except ParamError as exc:
                log.error(f"parameter {exc}; using the default "
                          f"{self.specs[exc.key].default!r} instead")
                self._redeclare_default(exc.key)
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._applied)

    def _declare(self, name, spec, log):
        try:
            p = self.node.declare_parameter(name, spec.default, descriptor(spec))
            value = _py(p.value)
            return spec.validate(value, self.spec_node)
        except (InvalidParameterTypeException, InvalidParameterValueException,
                ParamError) as exc:
            reason = str(exc) if isinstance(exc, ParamError) else \
                f"{self.spec_node}.{name}: {exc}; accepted {spec.accepted()}"
            log.error(f"parameter {reason}; using the default {spec.default!r} instead")
            return self._redeclare_default(name)

    def _redeclare_default(self, name):
        spec = self.specs[name]
        if self.node.has_parameter(name):
            self.node.undeclare_parameter(name)
        self.node.declare_parameter(name, spec.default, descriptor(spec), ignore_override=True)
        self.values[name] = spec.validate(spec.default, self.spec_node)
        return self.values[name]

    def _check_params_files(self, argv):
        """One log line per problem in a params file that rclpy would pass over silently."""
        log = self.node.get_logger()
        for path in params_files_in(argv):
            try:
                data, lines = params_file.read_params_file(path)
            except params_file.ConfigError as exc:
                log.error(f"params file {exc}")
                continue
            for block, body in data.items():
                name = params_file.node_name(str(block))
                line = lines.get((block, None), 0)
                if name not in NODES and name not in params_file.WILDCARDS:
                    log.warning(f"params file {path}:{line}: unknown node {block!r} "
                                f"(twomr nodes: {', '.join(NODES)}); its block is ignored")
                    continue
                if name != self.spec_node or not isinstance(body, dict):
                    continue
                for key in (body.get("ros__parameters") or {}):
                    if key not in self.specs and key not in params_file.ROS_COMMON:
                        log.warning(f"params file {path}:{lines.get((block, key), line)}: "
                                    f"unknown parameter {name}.{key}; ignored")

    def _validate(self, params) -> SetParametersResult:
        """Accept a run-time change only if the table allows it and the value is valid.

        rclpy already refuses read-only parameters after declaration; the
        checks here are the table's: ranges and types, cross-parameter rules,
        and (controller) parameters the running law does not use.
        """
        proposed = dict(self.values)
        law = self.values.get("controller")
        for p in params:
            spec = self.specs.get(p.name)
            if spec is None:   # use_sim_time and other rclpy parameters
                continue
            if p.type_ == Parameter.Type.NOT_SET:
                return SetParametersResult(successful=False,
                                           reason=f"{p.name} cannot be undeclared")
            if spec.read_only:   # (rclpy refuses these too; this says what to do)
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} is read-only: set it in the params file and restart the node"))
            if law is not None and not spec.used_by(law):
                return SetParametersResult(successful=False, reason=(
                    f"{p.name} is used by {', '.join(spec.laws)}, not by the running "
                    f"controller {law!r}: the change would do nothing"))
            try:
                proposed[p.name] = spec.validate(_py(p.value), self.spec_node)
            except ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        try:
            check_consistency(self.spec_node, proposed)
        except ParamError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _applied(self, params) -> None:
        changed = {}
        for p in params:
            if p.name in self.specs:
                self.values[p.name] = self.specs[p.name].validate(_py(p.value),
                                                                  self.spec_node)
                changed[p.name] = self.values[p.name]
        if changed and self.on_change is not None:
            self.on_change(changed)


#: Name prefixes of nodes that only record or watch a topic (twomr bringup, whose node is
#: twomr_bringup_<pid>, and its recorder; ros2 bag record): they follow no reference and
#: drive no motors.
OBSERVER_NODES = ("twomr_bringup", "rosbag2_recorder")


def endpoint_node(info) -> str:
    """``/ns/name`` of the node behind a graph endpoint (``TopicEndpointInfo``)."""
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


class PublisherWatch:
    """Topics that must have one publisher: who publishes when there are more.

    ``topics`` maps a label to a resolved topic name.  :meth:`check` returns
    ``{label: [publishing node, ...]}`` for every topic with more than one
    publisher (a second controller, a teleop, another system on the domain)
    and logs once per change, with the node names rclpy's graph gives (two
    copies of one system have the same names: then the count says it).
    """

    #: How often the nodes look at the graph [s] (their own clock).
    PERIOD = 0.5

    def __init__(self, node, topics: dict):
        self.node, self.topics = node, dict(topics)
        self.extra = {}

    def check(self) -> dict:
        """Look at the graph now; log if the set of extra publishers changed."""
        extra = {}
        for label, topic in self.topics.items():
            if self.node.count_publishers(topic) > 1:
                extra[label] = sorted(
                    endpoint_node(i) for i in self.node.get_publishers_info_by_topic(topic))
        if extra != self.extra:
            log = self.node.get_logger()
            if extra:
                log.warning("more than one publisher: " + self.describe(extra))
            else:
                log.info("one publisher again on " + ", ".join(self.topics.values()))
            self.extra = extra
        return extra

    def describe(self, extra: dict | None = None) -> str:
        """``"topic (n publishers: /a, /b)"``, for logs and diagnostics."""
        extra = self.extra if extra is None else extra
        return "; ".join(f"{self.topics[k]} ({len(v)} publishers: {', '.join(v)})"
                         for k, v in extra.items())


class Interleave:
    """Messages on one topic from more than one live publisher, seen in the messages.

    Each publisher numbers its messages 1, 2, 3...; two publishing at once make the
    numbers go back and forth.  The graph alone cannot tell a live second
    publisher from the endpoint of a killed node that DDS has not removed yet
    (its lease, ~20 s), so holding 0 V waits for this evidence.  ``saw(info)``
    takes rclpy's message info; :meth:`active` is True if the numbering went
    back at least twice within ``window`` seconds (one restart is one step back).
    """

    def __init__(self, window: float = 1.0):
        self.window, self.last, self.backs = window, None, []

    def saw(self, info) -> None:
        seq = info.get("publication_sequence_number") if info else None
        if seq is None:
            return
        if self.last is not None and seq <= self.last:
            self.backs.append(time.monotonic())
        self.last = seq

    def active(self) -> bool:
        now = time.monotonic()
        self.backs = [t for t in self.backs if now - t <= self.window]
        return len(self.backs) >= 2


def diagnostic_array(node, name: str, level, message: str, values: dict):
    """Build a ``DiagnosticArray`` with one status for ``/diagnostics``, stamped now."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    st = DiagnosticStatus(level=level, name=f"{node.get_fully_qualified_name()}: {name}",
                          message=message, hardware_id=name,
                          values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    msg = DiagnosticArray(status=[st])
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


class ThrottledLog:
    """At most one log line per ``kind`` every ``period`` seconds (steady clock).

    The message says how many were suppressed since the last line, so a
    flood of bad messages gives a handful of clear lines, not thousands.
    """

    def __init__(self, logger, period: float = 5.0):
        self.logger, self.period = logger, period
        self.counts, self._last, self._quiet = {}, {}, {}

    def __call__(self, kind: str, message: str, level: str = "warning") -> None:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        now = time.monotonic()
        last = self._last.get(kind)
        if last is not None and now - last < self.period:
            self._quiet[kind] = self._quiet.get(kind, 0) + 1
            return
        quiet = self._quiet.pop(kind, 0)
        more = f" ({quiet} more since the last report)" if quiet else ""
        self._emit(level, f"{message}{more}")
        self._last[kind] = now

    def _emit(self, level: str, text: str) -> None:
        # one call site per severity: rclpy's logger raises "Logger severity cannot be
        # changed between calls" when one source line logs at two severities
        if level == "info":
            self.logger.info(text)
        elif level == "error":
            self.logger.error(text)
        else:
            self.logger.warning(text)


def help_and_exit_if_asked(argv, prog: str, description: str, spec_node: str) -> None:
    """``<node> --help``: usage, and the node's parameters with units and ranges."""
    from rclpy.utilities import remove_ros_args
    plain = remove_ros_args(args=list(argv))[1:]
    lines = [f"  {s.name} ({s.type}, default {s.default!r}; run-time change: "
             f"{s.change_text()}): {s.description} Accepted: {s.accepted()}."
             for s in NODES[spec_node]]
    ap = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog="ROS arguments go after --ros-args, e.g. --ros-args --params-file "
               "config/paper_uturn.yaml -r __ns:=/robot1 -p use_sim_time:=true\n\n"
               "parameters:\n" + "\n".join(lines),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.parse_args(plain)
