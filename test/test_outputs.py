"""The output rule (``twomr_sim/cli/outputs.py``): an output never destroys an input, a
device or somebody else's result.  One test per class of case, through ``twomr`` itself
where the case is a command line."""

import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest

from twomr_sim.cli import main
from twomr_sim.cli.outputs import MARKER, OutputError, staged_files, staged_folder

from conftest import PAPER_CONFIG

TWOMR = str(Path(sys.executable).parent / "twomr")


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_force_never_replaces_an_input_or_writes_inside_one(tmp_path, capsys):
    out = tmp_path / "OUT"
    assert main(["sim", "--duration", "0.2", "--out", str(out)]) == 0
    params = out / "p.yaml"
    params.write_text(PAPER_CONFIG.read_text())
    capsys.readouterr()
    # the params file lies in the output folder --force would replace
    assert main(["sim", "--params", str(params), "--duration", "0.2", "--out", str(out),
                 "--force"]) == 2
    assert "holds an input of this command" in _one_line(capsys)
    assert params.read_text() == PAPER_CONFIG.read_text()
    # the output is the input itself
    assert main(["urdf", "--params", str(params), "--out", str(params), "--force"]) == 2
    assert "is also an input" in _one_line(capsys)
    assert params.read_text() == PAPER_CONFIG.read_text()
    # the output lies inside an input folder (a bag)
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: {}\n")
    assert main(["rerun", str(bag), "--out", str(bag / "metadata.yaml"), "--force"]) == 2
    assert "inside the input folder" in _one_line(capsys)
    assert (bag / "metadata.yaml").read_text() == "rosbag2_bagfile_information: {}\n"


def test_devices_fifos_and_links_are_never_replaced(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    mine = tmp_path / "mine.urdf"
    mine.write_text("<!-- twomr kept -->")
    link = tmp_path / "link.urdf"
    link.symlink_to(mine)
    for target, kind in ((Path("/dev/full"), "device"), (fifo, "FIFO"),
                         (link, "symbolic link")):
        assert main(["urdf", "--out", str(target), "--force"]) == 2
        assert f"is a {kind}" in _one_line(capsys)
    assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode) and link.is_symlink()
    assert mine.read_text() == "<!-- twomr kept -->"


def test_force_replaces_only_a_file_of_the_shape_this_command_writes(tmp_path, capsys):
    urdf = tmp_path / "base.urdf"
    assert main(["urdf", "--out", str(urdf)]) == 0
    assert main(["urdf", "--out", str(urdf), "--force"]) == 0     # its own: replaced
    notes = tmp_path / "notes.urdf"
    notes.write_text("my robot, by hand\n")
    capsys.readouterr()
    assert main(["urdf", "--out", str(notes), "--force"]) == 2
    assert "not a file this command writes" in _one_line(capsys)
    assert notes.read_text() == "my robot, by hand\n"


def test_two_writers_of_one_new_output_one_wins_the_other_is_refused(tmp_path):
    out = tmp_path / "study"
    with pytest.raises(OutputError, match="written by another command"):
        with staged_folder(out) as a:                  # started first ...
            (a / "runs.csv").write_text("first")
            with staged_folder(out) as b:              # ... the second finishes first
                (b / "runs.csv").write_text("second")
    assert (out / "runs.csv").read_text() == "second"  # the winner's result, whole
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]
    f = tmp_path / "tuned.yaml"
    staged_files({f: lambda p: p.write_text("# twomr one")})
    with pytest.raises(OutputError):
        staged_files({f: lambda p: p.write_text("# twomr two")})
    assert f.read_text() == "# twomr one"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study", "tuned.yaml"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_signal_removes_the_staging_path(tmp_path, sig):
    """Sent while the command writes its figures (the staging folder exists)."""
    out = tmp_path / "run"
    p = subprocess.Popen([TWOMR, "sim", "--controllers", "aismc,ismc,pid", "--out", str(out)],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    try:
        end = time.monotonic() + 300
        while time.monotonic() < end and p.poll() is None and \
                not any(x.name.startswith(".run.") for x in tmp_path.iterdir()):
            time.sleep(0.005)
        assert p.poll() is None, "finished before its staging folder was seen"
        p.send_signal(sig)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 128 + sig, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_the_modes_the_umask_gives(tmp_path):
    old = os.umask(0o027)
    try:
        with staged_folder(tmp_path / "run") as tmp:
            (tmp / "a.csv").write_text("x")
        staged_files({tmp_path / "t.yaml": lambda p: p.write_text("# twomr")})
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "run").st_mode) == 0o750
    assert stat.S_IMODE(os.stat(tmp_path / "t.yaml").st_mode) == 0o640
    assert (tmp_path / "run" / MARKER).is_file()
