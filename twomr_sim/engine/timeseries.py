"""The run record: one row per control period, and its CSV form.

Pure module (numpy and the standard library).  A run is a dict of numpy
arrays keyed by :data:`COLUMNS` (NaN where a column does not apply, e.g.
``a_hat_*`` for ISMC); in the CSV such cells are empty.  A base of N wheels
has the voltage columns ``u1 .. uN`` (:func:`columns`).
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from twomr_control.parameters.config import TextFileError, read_utf8

#: Column order of ``timeseries.csv``; SI units: s, m, rad, m/s, rad/s, V.
COLUMNS = ("t", "x", "y", "theta", "vx", "vy", "w", "vx_d", "vy_d", "w_d",
           "e_vx", "e_vy", "e_w", "sigma_vx", "sigma_vy", "sigma_w",
           "a_hat_vx", "a_hat_vy", "a_hat_w", "u1", "u2", "u3")

CHANNELS = ("vx", "vy", "w")


def voltage_columns(n_wheels: int = 3) -> tuple:
    """Return the names of the voltage columns of ``n_wheels`` wheels: ``u1 .. uN``."""
    return tuple(f"u{i + 1}" for i in range(n_wheels))


def columns(n_wheels: int = 3) -> tuple:
    """Return the column order of a run of ``n_wheels`` wheels (:data:`COLUMNS` for three)."""
    return COLUMNS[:-3] + voltage_columns(n_wheels)


def wheel_count(run: dict) -> int:
    """Return N, the wheels whose voltages ``run`` holds (``u1 .. uN``; at least 3)."""
    n = 3
    while f"u{n + 1}" in run:
        n += 1
    return n


#: The true pose and twist a run may hold beside :data:`COLUMNS`: a simulated run's
#: plant state, a bag's ``ground_truth/odom`` (NaN where it has none); not in the CSV.
TRUTH_COLUMNS = ("x_true", "y_true", "theta_true", "vx_true", "vy_true", "w_true")


class InputFileError(ValueError):
    """A problem with a user's file; ``str()`` names the file and line."""

    def __init__(self, path, line, what):
        self.path, self.line, self.what = str(path), line, what
        at = f"{path}:{line}" if line else f"{path}"
        super().__init__(f"{at}: {what}")


def empty_run(n: int, n_wheels: int = 3) -> dict:
    """Return a run of ``n`` rows of ``n_wheels`` wheels, every cell NaN."""
    return {c: np.full(n, np.nan) for c in columns(n_wheels)}


def write_csv(run: dict, path, rows_per_write: int = 20_000, closed_loop: bool = False) -> None:
    """Write ``run`` as CSV with the :data:`COLUMNS` header; NaN cells empty.

    ``closed_loop``: the last row's voltages are the answer to the last
    measurement, computed as the run ended and never applied to the robot;
    they are left empty (a figure or a metric of the applied voltages would
    otherwise show a sample that never was).

    Numbers are written as ``repr`` writes them (the shortest text that reads
    back to the same float).  Rows go out ``rows_per_write`` at a time,
    formatted column by column (``repr`` in C, not cell by cell), so an hour's
    run costs the memory of a block of text, not of all its cells.
    """
    names = columns(wheel_count(run))
    cols = [np.asarray(run[c], dtype=float) for c in names]
    n = len(cols[0])
    if closed_loop and n:
        for c in voltage_columns(wheel_count(run)):
            j = names.index(c)
            cols[j] = cols[j].copy()
            cols[j][-1] = np.nan
    with open(path, "w", newline="") as fh:
        # what csv.writer writes (numbers and empty cells need no quoting)
        fh.write(",".join(names) + "\r\n")
        for i in range(0, n, rows_per_write):
            cells = []
            for col in cols:
                part = col[i:i + rows_per_write]
                text = list(map(repr, part.tolist()))
                for j in np.flatnonzero(np.isnan(part)).tolist():
                    text[j] = ""
                cells.append(text)
            fh.writelines(",".join(row) + "\r\n" for row in zip(*cells))


def read_csv(path) -> dict:
    """Read a ``timeseries.csv`` back into a run (empty cells become NaN)."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    n_wheels = len(rows[0]) - len(COLUMNS) + 3 if rows else 3
    names = columns(max(n_wheels, 3))
    if not rows or tuple(rows[0]) != names:
        raise InputFileError(path, 1, "header must be " + ",".join(COLUMNS)
                             + " (u4, u5, ... after u3 for more wheels)")
    run = empty_run(len(rows) - 1, len(names) - len(COLUMNS) + 3)
    for i, row in enumerate(rows[1:]):
        for c, cell in zip(names, row):
            if cell != "":
                run[c][i] = float(cell)
    return run


def read_voltage_csv(path):
    """Read an open-loop voltage file with header ``t,u1,u2,u3`` (``u4 ..`` for more wheels).

    Returns ``(t, u)`` numpy arrays, ``u`` of shape (n, N), N the columns
    ``u1 .. uN`` the header has (at least three).  Raises
    :class:`InputFileError` naming the file and line for a missing file, a
    missing column, a cell that is not a finite number, or ``t`` that does
    not increase strictly.
    """
    try:
        text = read_utf8(path, "cannot open voltage file")
    except TextFileError as exc:
        raise InputFileError(path, exc.line, exc.reason) from None
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:
        raise InputFileError(path, 1, "empty file; expected header t,u1,u2,u3")
    header = [h.strip() for h in header]
    missing = [c for c in ("t", "u1", "u2", "u3") if c not in header]
    if missing:
        raise InputFileError(path, 1, "missing column(s) " + ", ".join(missing)
                             + f" in header {','.join(header)}; expected t,u1,u2,u3")
    names = ("t",) + voltage_columns(wheel_count(dict.fromkeys(header)))
    idx = [header.index(c) for c in names]
    ts, us = [], []
    for lineno, row in enumerate(reader, start=2):
        if not row or all(not c.strip() for c in row):
            continue
        vals = []
        for name, j in zip(names, idx):
            cell = row[j].strip() if j < len(row) else ""
            try:
                v = float(cell)
            except ValueError:
                raise InputFileError(path, lineno, f"column {name}: {cell!r} is not a "
                                     "number") from None
            if not math.isfinite(v):
                raise InputFileError(path, lineno, f"column {name}: {cell!r} is not "
                                     "finite")
            vals.append(v)
        if ts and vals[0] <= ts[-1]:
            raise InputFileError(path, lineno, f"t = {vals[0]:g} does not increase "
                                 f"(previous t = {ts[-1]:g})")
        ts.append(vals[0])
        us.append(vals[1:])
    if not ts:
        raise InputFileError(path, 2, "no data rows")
    return np.array(ts), np.array(us)
