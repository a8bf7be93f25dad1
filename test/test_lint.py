"""Packaging and style: flake8 clean, package.xml and setup.py agree."""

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
    r = subprocess.run([sys.executable, "-m", "twomr_control.gen_docs", "--check"], cwd=ROOT,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_launch_file_compiles_and_mirrors_bringup():
    import py_compile
    path = ROOT / "launch" / "twomr.launch.py"
    py_compile.compile(str(path), doraise=True)
    text = path.read_text()
    assert "lockstep_overrides" in text and "params_file" in text
