"""colcon build in a fresh workspace: what `ros2 run` and `ros2 launch` rely on."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).parent / "colcon"
IGNORE = shutil.ignore_patterns(".venv", ".git", "build", "install", "log", "out",
                                "*.egg-info", "__pycache__", ".pytest_cache", ".hypothesis")


@pytest.mark.slow
def test_colcon_build_installs_executables_and_share_files(tmp_path):
    if not COLCON.exists():
        pytest.skip("colcon is not installed in this environment (requirements/dev.txt)")
    src = tmp_path / "ws" / "src" / "twomr"
    shutil.copytree(ROOT, src, ignore=IGNORE)
    ws = tmp_path / "ws"
    r = subprocess.run([str(COLCON), "build"], cwd=ws, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    lib = ws / "install" / "twomr" / "lib" / "twomr"
    for exe in ("plant_node", "trajectory_node", "controller_node", "twomr"):
        assert os.access(lib / exe, os.X_OK), exe
    # what `source install/setup.sh` gives a shell, then what ros2 run/launch look up
    script = (
        f". {ws}/install/setup.sh && "
        "python -c \"from ament_index_python.packages import get_package_share_directory, "
        "get_package_prefix; import os; s = get_package_share_directory('twomr'); "
        "print(s); print(get_package_prefix('twomr')); "
        "print(sorted(os.listdir(os.path.join(s, 'config')))); "
        "print(sorted(os.listdir(os.path.join(s, 'launch'))))\" && "
        f"{lib}/plant_node --help > /dev/null && {lib}/controller_node --help > /dev/null && "
        f"{lib}/trajectory_node --help > /dev/null && echo HELP-OK")
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}:{os.environ['PATH']}")
    r = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=120,
                       env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == str(ws / "install" / "twomr" / "share" / "twomr")
    assert "paper_uturn.yaml" in lines[2] and "twomr.launch.py" in lines[3]
    assert lines[-1] == "HELP-OK"
    # the installed executables run the installed package, not this checkout
    r = subprocess.run(["bash", "-c", f". {ws}/install/setup.sh && cd / && python -c "
                        "\"import twomr_sim; print(twomr_sim.__file__)\""],
                       capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().startswith(str(ws / "install")), r.stdout
