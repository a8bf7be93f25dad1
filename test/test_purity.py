"""The layout keeps ROS in its own rooms: rclpy and messages only under ``ros/``.

The rule follows the folders, not a list: every module of ``twomr_control``
and ``twomr_sim`` outside a ``ros/`` subpackage must not import rclpy, rcl
packages or ROS message packages (not even lazily inside a function), and
each package may use only the third-party libraries named here.  A new
module is checked the moment it is added.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("twomr_control", "twomr_sim")
#: Third-party imports allowed outside ros/, per package (standard library always).
ALLOWED = {
    # the math, the parameter table and the params-file reader
    "twomr_control": {"numpy", "yaml"},
    # plant, offline loop, metrics, figures, bags read with rosbags (not rclpy)
    # + the optional helpers (requirements/optional.txt): twomr montecarlo's batch
    # scheduler and progress bar, the compiled plant stepper (twomr_sim/engine/jit.py),
    # Sobol' indices (twomr_sim/analysis/sobol.py), the SROS2 keystore (system/keystore.py)
    "twomr_sim": {"numpy", "yaml", "matplotlib", "rosbags", "ament_index_python", "dask",
                  "tqdm", "numba", "SALib", "cryptography", "mujoco"},
}
OURS = set(PACKAGES)


def _is_ros(top: str) -> bool:
    """rclpy, rcl_interfaces, rosidl..., or a message package (``*_msgs``, ``*_srvs``)."""
    return top.startswith(("rclpy", "rcl", "rosidl", "rmw", "launch")) or \
        top.endswith(("_msgs", "_srvs", "_interfaces"))


def modules(ros: bool):
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            in_ros = "ros" in path.relative_to(ROOT / pkg).parts[:-1]
            if in_ros == ros:
                yield pkg, path


def imports(path: Path):
    """Absolute imported module names of ``path``, wherever they stand in it."""
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module or ""


PURE = list(modules(ros=False))


@pytest.mark.parametrize("pkg,path", PURE, ids=[str(p.relative_to(ROOT)) for _, p in PURE])
def test_modules_outside_ros_import_no_ros(pkg, path):
    allowed = ALLOWED[pkg] | OURS | set(sys.stdlib_module_names)
    for name in imports(path):
        top = name.split(".")[0]
        assert not _is_ros(top), f"{path.relative_to(ROOT)} imports {name}: move it to ros/"
        assert top in allowed, f"{path.relative_to(ROOT)} imports {name}, not allowed in {pkg}"


@pytest.mark.parametrize("pkg,path", list(modules(ros=True)),
                         ids=[str(p.relative_to(ROOT)) for _, p in modules(ros=True)])
def test_ros_folder_holds_only_ros_glue(pkg, path):
    """The converse: a module in ros/ that needs no ROS belongs one folder up."""
    if path.name == "__init__.py":
        return
    assert any(_is_ros(n.split(".")[0]) for n in imports(path)), \
        f"{path.relative_to(ROOT)} imports nothing from ROS: move it out of ros/"


def test_a_ros_import_outside_ros_is_caught(tmp_path):
    """The check itself fails on the mistake it is for (a lazy import included)."""
    bad = tmp_path / "bad.py"
    bad.write_text("def f():\n    from nav_msgs.msg import Odometry\n    return Odometry\n")
    assert any(_is_ros(n.split(".")[0]) for n in imports(bad))
    assert not _is_ros("numpy") and not _is_ros("rosbags")


def test_importing_every_module_outside_ros_loads_no_rclpy():
    mods = [".".join(p.relative_to(ROOT).with_suffix("").parts).replace(".__init__", "")
            for _, p in PURE if p.name != "__main__.py"]     # (a script: it would run)
    code = ("import sys\n" + "".join(f"import {m}\n" for m in mods)
            + "bad = sorted(m for m in sys.modules if m.split('.')[0].startswith('rclpy') "
            "or m.split('.')[0].endswith('_msgs'))\n"
            + "print(bad); sys.exit(1 if bad else 0)\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_no_module_imports_another_modules_private_names():
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.ImportFrom) and (
                        node.level > 0 or (node.module or "").split(".")[0] in OURS):
                    private = [a.name for a in node.names if a.name.startswith("_")
                               and a.name != "__version__"]
                    assert not private, f"{path.relative_to(ROOT)} imports {private} " \
                                        f"from {node.module}"
