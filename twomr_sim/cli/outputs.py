"""The one output rule of every ``twomr`` command: outputs never destroy inputs.

Pure module (standard library).  A command checks each output before it
works (:func:`check_out`), writes it under a staging name beside it and
renames it into place at the end (:func:`staged_folder`,
:func:`staged_files`):

* ``--force`` replaces only what a twomr command wrote before: a folder with
  :data:`MARKER` in it, a regular file (that the command's ``ours`` test
  recognises, where it has one); never one of the command's inputs, a
  folder holding one, a path inside an input folder, a device, a FIFO, a
  socket or a symbolic link;
* two commands writing one new output at once: the first to finish wins, the
  other is refused (exit 2) and leaves the winner's result as it is;
* an error, Ctrl-C, SIGTERM or SIGHUP removes the staging path (the signals
  arrive as :class:`Terminated` from :func:`twomr_sim.cli.main`);
* what is written gets the modes the umask gives a new file or folder.
"""

from __future__ import annotations

import os
import shutil
import stat
import tempfile
from contextlib import contextmanager
from pathlib import Path

#: Marks a folder written by the twomr command line, so ``--force`` may replace it.
MARKER = ".twomr-output"


class OutputError(ValueError):
    """An output that may not be written (or replaced); exit status 2, nothing done."""


class Terminated(KeyboardInterrupt):
    """SIGTERM or SIGHUP, raised in the main thread: unwinds (and cleans up) as Ctrl-C does."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum    #: the signal's number: exit status 128 + signum


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _kind_of(p: Path) -> str | None:
    """Name what ``p`` is when --out may not be it (link, device, FIFO, socket), or None."""
    try:
        mode = os.lstat(p).st_mode
    except OSError:              # missing, or below a file: nothing there to refuse
        return None
    if stat.S_ISLNK(mode):
        return "symbolic link"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "device"
    if stat.S_ISFIFO(mode):
        return "FIFO"
    if stat.S_ISSOCK(mode):
        return "socket"
    return None


def _inside(a: Path, b: Path) -> bool:
    """Tell whether ``a`` is ``b`` or lies below it (both resolved)."""
    return a == b or b in a.parents


def written_by_twomr(path: Path) -> bool:
    """Tell whether a file has the shape of what a twomr command writes under its name.

    By its suffix: a params file (``.yaml``/``.yml``) whose first line is a
    ``# twomr`` comment, a URDF (``.urdf``/``.xml``) with the ``<!-- twomr``
    comment, a JSON object (``.json``), a PNG (``.png``), Markdown starting with
    a heading (``.md``), a CSV with a header row (``.csv``).  Anything else is
    not (``--force`` will not replace it).
    """
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    suffix = Path(path).suffix.lower()
    if suffix == ".png":
        return head.startswith(b"\x89PNG\r\n\x1a\n")
    text = head.decode("utf-8", errors="replace")
    if suffix in (".yaml", ".yml"):
        return text.startswith("# twomr")
    if suffix in (".urdf", ".xml"):
        return "<!-- twomr" in text[:300]
    if suffix == ".md":
        return text.startswith("#")
    if suffix == ".csv":
        return text[:1].isalpha()
    if suffix == ".json":
        import json
        try:
            return isinstance(json.loads(Path(path).read_text()), dict)
        except (ValueError, OSError, UnicodeDecodeError):
            return False
    return False


def check_inputs(out: Path, inputs, kind: str) -> None:
    """Refuse an output that is, holds, or lies inside one of the command's ``inputs``."""
    o = out.resolve()
    for given in inputs:
        if given is None:
            continue
        i = Path(given).resolve()
        if o == i:
            raise OutputError(f"--out {out}: is also an input of this command ({given}); "
                              "write the result to another path")
        if _inside(i, o):
            raise OutputError(f"--out {out}: holds an input of this command ({given}); "
                              "writing there would replace it: choose another path")
        if i.is_dir() and _inside(o, i):
            raise OutputError(f"--out {out}: lies inside the input folder {given}; "
                              "write the result outside it")


def check_out(path, force: bool, kind: str = "folder", inputs=(), ours=None) -> Path:
    """Refuse an output that cannot, or may not, be written, before any work.

    ``kind``: ``"folder"`` or ``"file"``; ``inputs``: the paths the command
    reads (params files, bags, ...); ``ours(path)``: for a file output, tells
    whether an existing file is one this command writes (``--force`` replaces
    only such a file; default :func:`written_by_twomr`).  An existing output is
    refused unless ``force``; its parent must be a folder this process can
    write (created later if missing).
    Raises :class:`OutputError`.
    """
    out = Path(path)
    odd = _kind_of(out)
    if odd is not None:
        raise OutputError(f"--out {out}: is a {odd}; twomr writes only new files and "
                          "folders (or replaces its own): name a regular path")
    check_inputs(out, inputs, kind)
    if out.exists():
        if kind == "folder" and not out.is_dir():
            raise OutputError(f"--out {out}: exists and is not a folder; name a folder")
        if kind == "file" and out.is_dir():
            raise OutputError(f"--out {out}: is a folder; name a file")
        if not force:
            raise OutputError(f"--out {out}: exists; choose a new one, or --force to "
                              "replace it")
        if kind == "folder" and any(out.iterdir()) and not (out / MARKER).is_file():
            raise OutputError(f"--out {out}: not a twomr output folder (no {MARKER}); "
                              "--force replaces only those")
        if kind == "file" and not (ours or written_by_twomr)(out):
            raise OutputError(f"--out {out}: not a file this command writes; --force "
                              "replaces only those")
    anc = out.absolute().parent
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"--out {out}: {anc} is a file, not a folder")
    try:                         # a real probe: access() says yes to root everywhere
        tempfile.TemporaryDirectory(dir=anc, prefix=".twomr-probe-").cleanup()
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write in {anc} ({exc.strerror})") from None
    return out


def _taken(out: Path) -> OutputError:
    return OutputError(f"--out {out}: was written by another command while this one ran; "
                       "its result is kept, this one's is not: run again with a new --out")


@contextmanager
def staged_folder(out: Path, replace: bool = False):
    """Write into a staging folder beside ``out``, renamed to ``out`` on success.

    On an error, Ctrl-C or a signal the staging folder is removed and ``out``
    is as it was.  ``replace`` (``--force``): an ``out`` that exists at the end
    is replaced if it is still a twomr output folder; otherwise an ``out``
    that appeared meanwhile (a second command with the same ``--out``) wins,
    and :class:`OutputError` says so.
    """
    out = Path(out)
    out.absolute().parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.absolute().parent))
    try:
        os.chmod(tmp, 0o777 & ~_umask())
        (tmp / MARKER).write_text("written by the twomr command line\n")
        yield tmp
        if not replace or not out.exists():
            try:
                os.rename(tmp, out)      # onto a folder with files in it: refused
            except OSError:
                raise _taken(out) from None
            return
        if _kind_of(out) is not None or not (out / MARKER).is_file():
            raise _taken(out)
        old = tmp.with_name(tmp.name + ".old")
        out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def staged_file(out: Path, text: str, replace: bool = False) -> None:
    """Write ``text`` to ``out`` through a staging file in the same folder (atomic)."""
    staged_files({out: lambda tmp: tmp.write_text(text)}, replace)


def staged_files(writers: dict, replace: bool = False) -> None:
    """Write several files together: ``{path: write(tmp_path)}``, all or none.

    Each writer fills a staging file in its target's folder; only when every
    one succeeded are they moved onto their targets.  ``replace`` false (no
    ``--force``): a target that appeared meanwhile is not replaced
    (:class:`OutputError`), whatever the others did.
    """
    tmps, placed = {}, []
    mode = 0o666 & ~_umask()
    try:
        for out, write in writers.items():
            out = Path(out)
            out.absolute().parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=out.suffix,
                                       dir=out.absolute().parent)
            os.close(fd)
            tmps[out] = Path(tmp)
            os.chmod(tmp, mode)
            write(tmps[out])
        for out, tmp in tmps.items():
            if _kind_of(out) is not None:
                raise _taken(out)
            if replace:
                os.replace(tmp, out)
            else:
                try:
                    os.link(tmp, out)    # never onto an existing name
                except FileExistsError:
                    raise _taken(out) from None
                tmp.unlink()
                placed.append(out)
    except BaseException:
        for tmp in tmps.values():
            tmp.unlink(missing_ok=True)
        for out in placed:           # all or none: take back what this call placed
            out.unlink(missing_ok=True)
        raise


__all__ = ["MARKER", "OutputError", "Terminated", "check_inputs", "check_out", "staged_file",
           "staged_files", "staged_folder", "written_by_twomr"]
