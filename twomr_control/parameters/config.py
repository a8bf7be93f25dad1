"""Read a ROS 2 parameters file (``<node>: ros__parameters: ...``) into a Scenario.

The same file configures the three nodes (``ros2 run ... --params-file``)
and the offline simulator, and is checked here against the specs of
:mod:`twomr_control.parameters.table`, so that a mistake is reported before anything
runs.  Errors name the file, the line, the key, the value and what would
be accepted.
"""

from __future__ import annotations

import yaml

from .rules import check_consistency
from .table import NODES, ParamError, defaults, spec_map
from .scenario import Scenario

#: Parameters every ROS 2 node has; accepted in any block, unused offline.
ROS_COMMON = {"use_sim_time": bool}
WILDCARDS = ("/**", "**")
#: Wildcard tokens of a block's node name (ROS 2: ``*`` one token, ``**`` any number).
WILDCARD_TOKENS = ("*", "**")


def block_fqn(block: str) -> str:
    """Return the fully qualified node name (pattern) a block key stands for, as ROS reads it.

    ``controller_node`` and ``/controller_node`` are the node in the root
    namespace; ``/robot1/controller_node`` the one in ``/robot1``; ``/**``,
    ``/**/controller_node``, ``/robot1/*`` are patterns.
    """
    return "/" + block.strip("/")


def matches(pattern: str, fqn: str) -> bool:
    """Tell whether a block's node-name ``pattern`` applies to the node ``fqn``.

    ROS 2's rule (design article "ROS command line arguments"): ``*`` matches
    one token of the name, ``**`` zero or more; tokens match whole.
    """
    def match(p, f):
        if not p:
            return not f
        if p[0] == "**":
            return any(match(p[1:], f[i:]) for i in range(len(f) + 1))
        return bool(f) and (p[0] == "*" or p[0] == f[0]) and match(p[1:], f[1:])
    return match([t for t in pattern.split("/") if t], [t for t in fqn.split("/") if t])


def node_fqn(namespace: str, node: str) -> str:
    """``/ns/node`` (``/node`` in the root namespace)."""
    ns = namespace.strip("/")
    return f"/{ns}/{node}" if ns else f"/{node}"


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
    """``/ns/controller_node`` -> ``controller_node``; a name ending in a wildcard stays whole."""
    last = block.rstrip("/").split("/")[-1]
    return block if last in WILDCARD_TOKENS else last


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
        data = yaml.load(text, Loader=_UniqueKeyLoader)
        lines = _lines(yaml.compose(text))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(path, line, f"not valid YAML: {problem}") from None
    except _DuplicateKey as exc:
        raise ConfigError(path, exc.line, str(exc)) from None
    if data is None:
        raise ConfigError(path, 0, "holds no parameters (an empty file): expected blocks "
                          "like 'controller_node: {ros__parameters: {...}}'")
    if not isinstance(data, dict):
        raise ConfigError(path, 1, "expected a mapping of node names to "
                          "{ros__parameters: {...}}")
    return data, lines


class _DuplicateKey(ValueError):
    def __init__(self, key, line, first):
        self.line = line
        super().__init__(f"key {key!r} given twice in one mapping (first at line {first}); "
                         "YAML keeps only the last, so remove one")


class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses a key given twice in one mapping (YAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.get(key)
            except TypeError:        # an unhashable key: the base class says so
                break
            if first is not None:
                raise _DuplicateKey(key, key_node.start_mark.line + 1, first)
            seen[key] = key_node.start_mark.line + 1
        return super().construct_mapping(node, deep)


def params_paths(path) -> tuple:
    """``path`` or a sequence of them as a tuple of paths (one or more)."""
    if isinstance(path, (list, tuple)):
        if not path:
            raise ValueError("no parameters file given")
        return tuple(path)
    return (path,)


def load_scenario(path, text: str | None = None, overrides: dict | None = None,
                  overrides_source: str = "overrides", namespace: str = "") -> Scenario:
    """Read and validate a parameters file (or its ``text``) into a :class:`Scenario`.

    ``path`` may be a sequence of files, read in order as ROS reads several
    ``--params-file``: a key set by a later file replaces the earlier value
    (``text`` is for a single path).  Blocks may be named ``plant_node``,
    ``trajectory_node``, ``controller_node``, with a namespace
    (``/ns/plant_node``) or wildcards (``/**``, ``/**/plant_node``,
    ``/ns/*``): a block applies to the nodes of ``namespace`` its name
    matches, by ROS 2's rule (:func:`matches`), in the order of the file, as
    the nodes themselves apply it; a block for another namespace is checked but
    not applied.  A missing block or key keeps its default.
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
        _apply_file(values, where, one, text, namespace)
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


def _apply_file(values: dict, where: dict, path, text: str | None, namespace: str) -> None:
    """Validate one parameters file into ``values`` (its keys replace earlier ones).

    Each block goes to the nodes of ``namespace`` it matches; one that matches
    none (another robot's) is validated against its node's table all the same.
    """
    data, lines = read_params_file(path, text)
    seen = {}
    for block, body in data.items():
        fqn = block_fqn(str(block))
        last = fqn.split("/")[-1]
        line = lines.get((block, None), 0)
        if last not in NODES and last not in WILDCARD_TOKENS:
            raise ConfigError(path, line, f"unknown node {block!r}: expected one of "
                              + ", ".join(list(NODES) + ["/**"])
                              + " (optionally under a namespace, /ns/controller_node)")
        if fqn in seen:
            raise ConfigError(path, line, f"node {fqn!r} configured twice "
                              f"(first at line {seen[fqn]})")
        seen[fqn] = line
        if not isinstance(body, dict) or set(body) != {"ros__parameters"} or \
                not isinstance(body["ros__parameters"], dict):
            raise ConfigError(path, line, f"{block}: expected exactly one key "
                              "'ros__parameters' holding a mapping")
        targets = [n for n in NODES if matches(fqn, node_fqn(namespace, n))]
        for key, value in body["ros__parameters"].items():
            kline = lines.get((block, key), line)
            if last in WILDCARD_TOKENS:
                if key not in ROS_COMMON:
                    raise ConfigError(path, kline, f"{block}.{key}: only "
                                      + ", ".join(ROS_COMMON) + " may be set for all "
                                      "nodes; put node parameters in that node's block")
                _set(values, last, key, value, path, kline)
                continue
            if not targets:             # another namespace's: checked, not applied
                _set({last: {}}, last, key, value, path, kline)
                continue
            _set(values, last, key, value, path, kline)
            where[(last, key)] = (path, kline)
        for name in targets:
            where.setdefault((name, None), (path, line))


def merged_params_text(paths) -> str:
    """One parameters file equal to ``paths`` read in order (a single file: its own text).

    What a bag stores as the params it was recorded with.  Raises ConfigError.
    """
    paths = params_paths(paths)
    if len(paths) == 1:
        return _read_text(paths[0])
    merged = {}                  # by the block's node name as ROS reads it, namespace kept
    for one in paths:
        data, _ = read_params_file(one)
        for block, body in data.items():
            merged.setdefault(block_fqn(str(block)), {"ros__parameters": {}})[
                "ros__parameters"].update(body["ros__parameters"])
    names = ", ".join(str(p) for p in paths)
    return f"# merged in order from: {names}\n" + yaml.safe_dump(merged, sort_keys=False)


def _set(values: dict, name: str, key: str, value, path, line) -> None:
    """Validate one ``name.key = value`` into ``values``; ROS's own keys are type-checked."""
    if key in ROS_COMMON:
        if not isinstance(value, ROS_COMMON[key]):
            raise ConfigError(path, line,
                              f"{name}.{key} = {value!r} is refused: expected true or false")
        return
    specs = spec_map(name)
    if key not in specs:
        raise ConfigError(path, line, f"unknown parameter {name}.{key}; "
                          f"{name} has: " + ", ".join(sorted(specs)))
    try:
        values[name][key] = specs[key].validate(value, name)
    except ParamError as exc:
        raise ConfigError(path, line, str(exc), exc) from None
