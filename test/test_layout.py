"""The layout table (``twomr_msgs_docs/layout.md``) mirrors the tree: every module is named in
its folder's row; and every module path the README and the docs name exists."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("twomr_control", "twomr_sim")
LAYOUT = ROOT / "twomr_msgs_docs" / "layout.md"


def layout_rows() -> dict:
    """``{folder: text of its row}`` from the layout page's ``| where | what |`` table."""
    text = LAYOUT.read_text()
    table = text[text.index("| where | what |"):].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        m = re.match(r"\| `([^`]+)` \|(.*)\|$", line)
        assert m, f"layout.md row not understood: {line!r}"
        rows[m.group(1).rstrip("/")] = m.group(2)
    return rows


MODULES = sorted(p.relative_to(ROOT) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
                 if p.name != "__init__.py")


def missing(rows: dict, module: Path) -> str | None:
    """Why ``module`` is not in the layout ``rows``, or None when its row names it."""
    folder = str(module.parent)
    if folder not in rows:
        return f"layout.md's table has no row for {folder}/"
    if f"`{module.name}`" not in rows[folder]:
        return f"layout.md's table does not name {module} in the {folder}/ row"
    return None


@pytest.mark.parametrize("module", MODULES, ids=str)
def test_every_module_is_in_the_layout_table(module):
    problem = missing(layout_rows(), module)
    assert problem is None, problem


def test_every_row_names_a_folder_or_file_that_exists():
    for where in layout_rows():
        assert (ROOT / where).exists(), f"layout.md's table names {where}, not in the tree"


def test_the_check_catches_a_module_left_out():
    rows = {"twomr_sim/engine": "the plant (`plant.py`)"}
    assert missing(rows, Path("twomr_sim/engine/plant.py")) is None
    assert "does not name" in missing(rows, Path("twomr_sim/engine/batch.py"))
    assert "no row" in missing(rows, Path("twomr_sim/bags/reader.py"))


TOP = ("twomr_control", "twomr_sim", "twomr_msgs_docs", "test", "bench", "config", "launch",
       "requirements", ".ci", "resource")
PATH_RE = re.compile(r"(?<![\w./-])((?:%s)/[\w./-]*\w)" % "|".join(re.escape(t) for t in TOP))
DOTTED_RE = re.compile(r"(?<![\w./-])((?:twomr_control|twomr_sim)(?:\.\w+)+)")


def named_paths(text: str) -> set:
    """The repository paths and dotted module names a document names."""
    return set(PATH_RE.findall(text)) | set(DOTTED_RE.findall(text))


def dangling(name: str) -> bool:
    """True when ``name`` (a path, or a dotted module with perhaps an attribute after it)
    names nothing in the tree."""
    if "/" in name:
        return not (ROOT / name).exists() and not (ROOT / name.rstrip(".")).exists()
    from twomr_control import MOVED
    parts = name.split(".")
    if parts[1] in MOVED:                       # an old path, named as such
        return False
    base = ROOT / parts[0]
    for part in parts[1:]:
        if (base / part).is_dir():
            base = base / part
        elif (base / f"{part}.py").is_file():
            return False                        # a module; what follows is an attribute
        else:
            return base == ROOT / parts[0] or not (base / "__init__.py").is_file()
    return False


DOCS = [ROOT / "README.md", *sorted((ROOT / "twomr_msgs_docs").glob("*.md")),
        ROOT / "bench" / "README.md"]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_path_a_document_names_exists(doc):
    bad = sorted(n for n in named_paths(doc.read_text()) if "*" not in n and dangling(n))
    assert not bad, f"{doc.relative_to(ROOT)} names what is not in the tree: {bad}"


def test_the_path_check_catches_a_moved_module():
    assert dangling("twomr_control/law.py") and dangling("twomr_control.sliding")
    assert not dangling("twomr_control/laws/law.py")
    assert not dangling("twomr_control.robot.model.stable_step")
    assert named_paths("see `twomr_sim/engine/plant.py`, and twomr_control.laws.law.") == \
        {"twomr_sim/engine/plant.py", "twomr_control.laws.law"}
