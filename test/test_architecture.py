"""The house's import graph: no circles, and every import goes down the layers.

Read from the source (``ast``), imports inside functions included: a lazy
import is still a dependency.  The layers, bottom up (``twomr_msgs_docs/layout.md``):

===============================================================  =====
room                                                             rank
===============================================================  =====
``twomr_control.robot`` (layout, dynamics, odometry, URDF)       0
``twomr_control.parameters`` (the table, typed structs, YAML)    1
``twomr_control.laws``, ``.reference``, ``.contracts``           2
``twomr_control.ros``, ``twomr_sim.engine``, ``twomr_sim.system``  3
``twomr_sim.analysis``                                           4
``twomr_sim.commissioning``, ``twomr_sim.bags``                  5
``twomr_sim.ros``                                                6
``twomr_sim.cli``                                                7
===============================================================  =====

A module may import its own room and any room of a lower rank, never a room
of its own rank or above (the engine needs nothing of what reads its results;
the laws know the parameter table, the table knows no law).
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

RANKS = {"twomr_control": 0, "twomr_control.robot": 0, "twomr_control.parameters": 1,
         "twomr_control.laws": 2, "twomr_control.reference": 2, "twomr_control.contracts": 2,
         "twomr_control.ros": 3, "twomr_sim.engine": 3, "twomr_sim.system": 3,
         "twomr_sim": 0, "twomr_sim.analysis": 4, "twomr_sim.commissioning": 5,
         "twomr_sim.bags": 5, "twomr_sim.ros": 6, "twomr_sim.cli": 7}


def _modules(folders=("twomr_control", "twomr_sim", "bench")) -> dict:
    out = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if folder == "bench":                # scripts that import each other by name
                parts = parts[1:]
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            out[name] = path
    return out


def _imports(name: str, path: Path, known) -> set:
    """The known modules ``name`` imports (``from a import b`` counts b if it is one)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            found.add(mod)
            found.update(f"{mod}.{a.name}" for a in node.names)
    return {m for m in found if m in known and m != name}


def graph() -> dict:
    """``{module: {modules it imports}}`` over the package and the benchmarks."""
    mods = _modules()
    return {name: _imports(name, path, mods) for name, path in mods.items()}


def circles(edges: dict) -> list:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return sorted(out)


def room(module: str) -> str | None:
    """The layer room of a package module (None for a benchmark script)."""
    parts = module.split(".")
    for n in (2, 1):                      # the longest prefix that is a room
        if ".".join(parts[:n]) in RANKS:
            return ".".join(parts[:n])
    return None


def upward(edges: dict) -> list:
    """``(importer, imported)`` pairs that go to a room of the same rank or above."""
    bad = []
    for a, targets in edges.items():
        ra = room(a)
        if ra is None:
            continue
        for b in targets:
            rb = room(b)
            if rb is not None and rb != ra and RANKS[rb] >= RANKS[ra]:
                bad.append((a, b))
    return sorted(bad)


def test_the_circle_finder_finds_circles_and_nothing_else():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert circles(edges) == [["a", "b", "c"]]
    assert upward({"twomr_sim.engine.batch": {"twomr_sim.analysis.metrics",
                                              "twomr_control.robot.model"}}) == \
        [("twomr_sim.engine.batch", "twomr_sim.analysis.metrics")]
    assert room("twomr_control.ros.node_common") == "twomr_control.ros"
    assert room("twomr_sim") == "twomr_sim" and room("run_all") is None


def test_no_module_imports_itself_back_through_others():
    edges = graph()
    assert len(edges) > 100                     # the walk found the house
    assert circles(edges) == []


@pytest.mark.parametrize("folder", ["twomr_control", "twomr_sim"])
def test_every_package_module_has_a_room(folder):
    assert [m for m in graph() if m.startswith(folder) and room(m) is None] == []


def test_every_import_goes_down_the_layers():
    assert upward(graph()) == []


@pytest.mark.parametrize("folder", ["twomr_control", "twomr_sim"])
def test_no_module_sits_outside_a_room(folder):
    """Only the package's ``__init__.py`` stands at its top; every module is in a room."""
    loose = [p.name for p in (ROOT / folder).glob("*.py") if p.name not in ("__init__.py",)]
    assert loose == []


def test_the_laws_know_the_table_and_the_table_knows_no_law():
    edges = graph()
    assert "twomr_control.parameters.typed" in edges["twomr_control.laws.controllers"]
    assert not [b for a, bs in edges.items() if a.startswith("twomr_control.parameters")
                for b in bs if b.startswith(("twomr_control.laws", "twomr_control.ros"))]
