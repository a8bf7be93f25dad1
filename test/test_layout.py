"""README's layout table mirrors the tree: every module is named in its folder's row."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("twomr_control", "twomr_sim")


def layout_rows() -> dict:
    """``{folder: text of its row}`` from README's ``| where | what |`` table."""
    text = (ROOT / "README.md").read_text()
    table = text[text.index("| where | what |"):].split("\n\n", 1)[0]
    rows = {}
    for line in table.splitlines()[2:]:
        m = re.match(r"\| `([^`]+)` \|(.*)\|$", line)
        assert m, f"README layout row not understood: {line!r}"
        rows[m.group(1).rstrip("/")] = m.group(2)
    return rows


MODULES = sorted(p.relative_to(ROOT) for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
                 if p.name != "__init__.py")


def missing(rows: dict, module: Path) -> str | None:
    """Why ``module`` is not in the layout ``rows``, or None when its row names it."""
    folder = str(module.parent)
    if folder not in rows:
        return f"README's layout table has no row for {folder}/"
    if f"`{module.name}`" not in rows[folder]:
        return f"README's layout table does not name {module} in the {folder}/ row"
    return None


@pytest.mark.parametrize("module", MODULES, ids=str)
def test_every_module_is_in_the_readme_layout_table(module):
    problem = missing(layout_rows(), module)
    assert problem is None, problem


def test_every_row_names_a_folder_or_file_that_exists():
    for where in layout_rows():
        assert (ROOT / where).exists(), f"README's layout table names {where}, not in the tree"


def test_the_check_catches_a_module_left_out():
    rows = {"twomr_sim/engine": "the plant (`plant.py`)"}
    assert missing(rows, Path("twomr_sim/engine/plant.py")) is None
    assert "does not name" in missing(rows, Path("twomr_sim/engine/batch.py"))
    assert "no row" in missing(rows, Path("twomr_sim/bags/reader.py"))
