"""Read a ROS 2 parameters file (``<node>: ros__parameters: ...``) into a Scenario.

The same file configures the three nodes (``ros2 run ... --params-file``)
and the offline simulator, and is checked here against the specs of
:mod:`twomr_control.params`, so that a mistake is reported before anything
runs.  Errors name the file, the line, the key, the value and what would
be accepted.
"""

from __future__ import annotations

import yaml

from .params import NODES, ParamError, Scenario, check_consistency, defaults, spec_map

#: Parameters every ROS 2 node has; accepted in any block, unused offline.
ROS_COMMON = {"use_sim_time": bool}
WILDCARDS = ("/**", "**")


class ConfigError(ValueError):
    """A bad parameters file; ``str()`` says where and what to fix."""

    def __init__(self, path, line, message, param_error: ParamError | None = None):
        self.path, self.line, self.param_error = str(path), line, param_error
        at = f"{path}:{line}" if line else str(path)
        super().__init__(f"{at}: {message}")


def _lines(root) -> dict:
    """``{(node, key): line}`` (1-based) from a composed YAML document."""
    out = {}
    if not isinstance(root, yaml.MappingNode):
        return out
    for knode, vnode in root.value:
        node = knode.value
        out[(node, None)] = knode.start_mark.line + 1
        if isinstance(vnode, yaml.MappingNode):
            for k2, v2 in vnode.value:
                if k2.value == "ros__parameters" and isinstance(v2, yaml.MappingNode):
                    out[(node, "ros__parameters")] = k2.start_mark.line + 1
                    for k3, _ in v2.value:
                        out[(node, k3.value)] = k3.start_mark.line + 1
    return out


def node_name(block: str) -> str:
    """``/ns/controller_node`` -> ``controller_node``; wildcards stay as they are."""
    return block if block in WILDCARDS else block.rstrip("/").split("/")[-1]


class TextFileError(ValueError):
    """A file that cannot be read as UTF-8 text: ``line`` (0: none) and ``reason``."""

    def __init__(self, line: int, reason: str):
        self.line, self.reason = line, reason
        super().__init__(reason)


def read_utf8(path, cannot: str = "cannot read it") -> str:
    """Return a file's text as UTF-8; TextFileError saying why (and where) it cannot be.

    ``cannot`` starts the reason when the file cannot be opened (the caller's
    words for it, e.g. "cannot read parameters file").
    """
    try:
        with open(path, encoding="utf-8") as fh:
            return fh.read()
    except OSError as exc:
        raise TextFileError(0, f"{cannot}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        line = exc.object[:exc.start].count(b"\n") + 1
        raise TextFileError(line, "not a text (UTF-8) file: byte "
                            f"0x{exc.object[exc.start]:02x}") from None


def _read_text(path) -> str:
    """Return a parameters file's text; ConfigError if it cannot be read or is not text."""
    try:
        return read_utf8(path, "cannot read parameters file")
    except TextFileError as exc:
        raise ConfigError(path, exc.line, exc.reason) from None


def read_params_file(path, text: str | None = None) -> tuple:
    """Parse ``path`` (or ``text``, named ``path`` in errors); returns ``(data, lines)``.

    Raises :class:`ConfigError`.
    """
    if text is None:
        text = _read_text(path)
    try:
        data = yaml.safe_load(text)
        lines = _lines(yaml.compose(text))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(path, line, f"not valid YAML: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(path, 1, "expected a mapping of node names to "
                          "{ros__parameters: {...}}")
    return data, lines


def params_paths(path) -> tuple:
    """``path`` or a sequence of them as a tuple of paths (one or more)."""
    if isinstance(path, (list, tuple)):
        if not path:
            raise ValueError("no parameters file given")
        return tuple(path)
    return (path,)


def load_scenario(path, text: str | None = None, overrides: dict | None = None,
                  overrides_source: str = "overrides") -> Scenario:
    """Read and validate a parameters file (or its ``text``) into a :class:`Scenario`.

    ``path`` may be a sequence of files, read in order as ROS reads several
    ``--params-file``: a key set by a later file replaces the earlier value
    (``text`` is for a single path).  Blocks may be named ``plant_node``,
    ``trajectory_node``, ``controller_node`` (optionally with a namespace,
    ``/ns/plant_node``) or ``/**``; a missing block or key keeps its default.
    ``overrides`` (``{node: {name: value}}``, as bring-up or a launch file sets
    them on top of the files) go through the same checks, and the
    cross-parameter rules are checked on the result; their errors name
    ``overrides_source``.
    """
    paths = params_paths(path)
    if text is not None and len(paths) != 1:
        raise ValueError("text is for a single parameters file")
    values = {n: defaults(n) for n in NODES}
    where = {}          # (node, key) -> (file, line) that set it, for consistency errors
    for one in paths:
        _apply_file(values, where, one, text)
    for name, kv in (overrides or {}).items():
        if name not in NODES:
            raise ConfigError(overrides_source, 0, f"unknown node {name!r}: expected one of "
                              + ", ".join(NODES))
        for key, value in kv.items():
            _set(values, name, key, value, overrides_source, 0)
            where[(name, key)] = (overrides_source, 0)
    for name in NODES:
        try:
            check_consistency(name, values[name])
        except ParamError as exc:
            src, kline = where.get((name, exc.key), where.get((name, None), (paths[0], 0)))
            raise ConfigError(src, kline, str(exc), exc) from None
    return Scenario(plant=values["plant_node"], trajectory=values["trajectory_node"],
                    controller=values["controller_node"])


def _apply_file(values: dict, where: dict, path, text: str | None) -> None:
    """Validate one parameters file into ``values`` (its keys replace earlier ones)."""
    data, lines = read_params_file(path, text)
    seen = {}
    for block, body in data.items():
        name = node_name(str(block))
        line = lines.get((block, None), 0)
        if name not in NODES and name not in WILDCARDS:
            raise ConfigError(path, line, f"unknown node {block!r}: expected one of "
                              + ", ".join(list(NODES) + ["/**"]))
        if name in seen:
            raise ConfigError(path, line, f"node {name!r} configured twice "
                              f"(first at line {seen[name]})")
        seen[name] = line
        if not isinstance(body, dict) or set(body) != {"ros__parameters"} or \
                not isinstance(body["ros__parameters"], dict):
            raise ConfigError(path, line, f"{block}: expected exactly one key "
                              "'ros__parameters' holding a mapping")
        for key, value in body["ros__parameters"].items():
            kline = lines.get((block, key), line)
            if name in WILDCARDS and key not in ROS_COMMON:
                raise ConfigError(path, kline, f"{block}.{key}: only "
                                  + ", ".join(ROS_COMMON) + " may be set for all nodes; "
                                  "put node parameters in that node's block")
            _set(values, name, key, value, path, kline)
            where[(name, key)] = (path, kline)
        where.setdefault((name, None), (path, line))


def merged_params_text(paths) -> str:
    """One parameters file equal to ``paths`` read in order (a single file: its own text).

    What a bag stores as the params it was recorded with.  Raises ConfigError.
    """
    paths = params_paths(paths)
    if len(paths) == 1:
        return _read_text(paths[0])
    merged = {}
    for one in paths:
        data, _ = read_params_file(one)
        for block, body in data.items():
            merged.setdefault(node_name(str(block)), {"ros__parameters": {}})[
                "ros__parameters"].update(body["ros__parameters"])
    names = ", ".join(str(p) for p in paths)
    return f"# merged in order from: {names}\n" + yaml.safe_dump(merged, sort_keys=False)


def _set(values: dict, name: str, key: str, value, path, line) -> None:
    """Validate one ``name.key = value`` into ``values``; ROS's own keys are type-checked."""
    if key in ROS_COMMON:
        if not isinstance(value, ROS_COMMON[key]):
            raise ConfigError(path, line, f"{name}.{key} = {value!r}: accepted true or false")
        return
    specs = spec_map(name)
    if key not in specs:
        raise ConfigError(path, line, f"unknown parameter {name}.{key}; "
                          f"{name} has: " + ", ".join(sorted(specs)))
    try:
        values[name][key] = specs[key].validate(value, name)
    except ParamError as exc:
        raise ConfigError(path, line, str(exc), exc) from None
