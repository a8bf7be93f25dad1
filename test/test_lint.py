"""Packaging and style: flake8 and pep257 clean, package.xml and setup.py agree."""

import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_flake8_clean():
    pytest.importorskip("flake8")
    paths = [p for p in ("twomr_control", "twomr_sim", "test", "bench", "launch", "setup.py")
             if (ROOT / p).exists()]
    r = subprocess.run([sys.executable, "-m", "flake8", *paths], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr


def test_docstrings_follow_pep257():
    """ament_pep257 (package.xml's test_depend) on the source folders, with the ament
    convention except one choice: the summary goes on the docstring's first line
    (D212, as numpydoc and python-control write it) instead of the second (D213)."""
    paths = [p for p in ("twomr_control", "twomr_sim", "launch") if (ROOT / p).exists()]
    r = subprocess.run([sys.executable, "-m", "ament_pep257.main", *paths, "--add-ignore",
                        "D213", "--add-select", "D212"], cwd=ROOT, capture_output=True,
                       text=True)
    assert r.returncode == 0 and "No problems found" in r.stdout, r.stdout[-4000:] + r.stderr


def test_package_xml_declares_every_ros_package_the_code_imports():
    import ast
    root = ET.parse(ROOT / "package.xml").getroot()
    deps = {e.text for e in root.findall("exec_depend")}
    used = set()
    for path in list((ROOT / "twomr_control").rglob("*.py")) + \
            list((ROOT / "twomr_sim").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level \
                else []
            used |= {n.split(".")[0] for n in names}
    ros = {n for n in used if n.startswith("rcl") or n.endswith("_msgs")
           or n == "ament_index_python"}
    assert ros and ros <= deps, f"not in package.xml exec_depend: {sorted(ros - deps)}"


def test_package_xml_is_format_3_ament_python_with_runtime_deps():
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == "twomr"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "nav_msgs", "geometry_msgs", "std_msgs", "rosgraph_msgs",
            "python3-numpy"} <= deps
    version = root.findtext("version")
    assert f'version="{version}"' in (ROOT / "setup.py").read_text()


def test_setup_cfg_installs_scripts_where_ros2_run_looks():
    text = (ROOT / "setup.cfg").read_text()
    assert "script_dir=$base/lib/twomr" in text and "install_scripts=$base/lib/twomr" in text
    assert (ROOT / "resource" / "twomr").is_file()


def test_ci_runs_exactly_the_readme_test_command():
    readme = (ROOT / "README.md").read_text().splitlines()
    assert any(line.startswith("make demo") for line in readme[:6])
    assert any(line.startswith("make test") for line in readme[:6])
    ci = [ln.strip() for ln in (ROOT / ".ci" / "run").read_text().splitlines()
          if ln.strip() and not ln.strip().startswith("#")]
    assert ci[-1] == "make test"


def test_generated_docs_are_up_to_date():
    r = subprocess.run([sys.executable, "-m", "twomr_control.contracts.gen_docs", "--check"],
                       cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def _launch_with_stand_ins(monkeypatch, arguments: dict):
    """Run launch/twomr.launch.py's node factory with stand-ins for launch and launch_ros.

    ``ros2 launch`` is not installed here; the stand-ins record what the file
    asks launch_ros to start, so the test checks the file's own logic: the
    same validation and overrides as ``twomr bringup``.
    """
    import importlib.util
    import types

    class Recorder:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class LaunchConfiguration(Recorder):
        def perform(self, context):
            return context[self.args[0]]

    fakes = {"launch": {"LaunchDescription": Recorder},
             "launch.actions": {"DeclareLaunchArgument": Recorder, "OpaqueFunction": Recorder},
             "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration,
                                      "PathJoinSubstitution": Recorder},
             "launch_ros.actions": {"Node": Recorder},
             "launch_ros.substitutions": {"FindPackageShare": Recorder}}
    for name, attrs in fakes.items():
        monkeypatch.setitem(sys.modules, name, types.SimpleNamespace(**attrs))
    spec = importlib.util.spec_from_file_location("twomr_launch", ROOT / "launch" /
                                                  "twomr.launch.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    desc = mod.generate_launch_description()
    opaque = [a for a in desc.args[0] if "function" in a.kwargs][0]
    return opaque.kwargs["function"](arguments)


def test_launch_file_starts_what_bringup_starts(monkeypatch):
    from twomr_sim.system.plan import plan
    cfg = str(ROOT / "config" / "paper_uturn.yaml")
    nodes = _launch_with_stand_ins(monkeypatch, {"params_file": cfg, "lockstep": "true",
                                                 "controller": "ismc"})
    expected = plan(cfg, lockstep=True, extra={"controller_node": {"controller": "ismc"}})
    assert [n.kwargs["executable"] for n in nodes] == list(expected.overrides)
    for n in nodes:
        assert n.kwargs["parameters"] == [cfg, expected.overrides[n.kwargs["executable"]]]
    assert nodes[2].kwargs["parameters"][1]["controller"] == "ismc"
    assert nodes[0].kwargs["parameters"][1] == {"lockstep": True}


def test_launch_file_refuses_a_bad_override_before_starting(monkeypatch):
    from twomr_control.parameters.config import ConfigError
    cfg = str(ROOT / "config" / "paper_uturn.yaml")
    with pytest.raises(ConfigError, match=r"controller_node.controller = 'bogus' is refused: "
                       r"expected one of 'aismc', 'ismc', 'pid'"):
        _launch_with_stand_ins(monkeypatch, {"params_file": cfg, "lockstep": "false",
                                             "controller": "bogus"})


def test_the_readme_is_a_front_door():
    """Short, with the two commands, one figure that exists, and links into the docs;
    the detail lives in ``twomr_msgs_docs/`` (whose paths test_layout.py checks)."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 160
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(figures) == 1 and (ROOT / figures[0]).is_file(), figures
    links = re.findall(r"\]\((twomr_msgs_docs/[^)]+\.md)\)", text)
    assert "twomr_msgs_docs/usage.md" in links and "twomr_msgs_docs/layout.md" in links
    assert all((ROOT / link).is_file() for link in links), links
