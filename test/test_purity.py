"""Pure modules import only numpy and the standard library, never rclpy."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PURE = ["twomr_control/model.py", "twomr_control/controllers.py",
        "twomr_control/trajectory.py", "twomr_control/params.py",
        "twomr_sim/integrator.py", "twomr_sim/plant.py", "twomr_sim/simulator.py",
        "twomr_sim/metrics.py", "twomr_sim/claims.py", "twomr_sim/timeseries.py"]
ALLOWED = {"numpy", "twomr_control", "twomr_sim"} | set(sys.stdlib_module_names)


@pytest.mark.parametrize("path", PURE)
def test_pure_module_imports(path):
    tree = ast.parse((ROOT / path).read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module or ""] if node.level == 0 else []
        else:
            continue
        for n in names:
            assert n.split(".")[0] in ALLOWED, f"{path} imports {n}"


def test_importing_pure_modules_loads_no_rclpy():
    mods = [p[:-3].replace("/", ".") for p in PURE]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosbags')]\n"
            + "print(bad); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
