"""CSV demonstrations and references: header ``t,x,y,z,qw,qx,qy,qz,fn``.

Seconds, metres, unit quaternion (w, x, y, z), newtons of normal force. Extra columns are
allowed and ignored; column order is free.
"""
from __future__ import annotations

import csv
import os
import tempfile
from pathlib import Path

import numpy as np

from ..core.demonstration import Demonstration

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "fn")


def read_demo_csv(path: str | os.PathLike[str]) -> Demonstration:
    """Read a demonstration CSV.

    Raises
    ------
    FileNotFoundError
        If the file does not exist.
    ValueError
        If a required column is missing, a cell is not a number, or the data are invalid
        (see :meth:`Demonstration.from_arrays`). The message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = [h.strip() for h in next(reader)]
        except StopIteration:
            raise ValueError(f"{path}: empty file (expected a header row {','.join(COLUMNS)})") from None
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise ValueError(f"{path}: missing column(s) {', '.join(missing)} (header must contain {','.join(COLUMNS)})")
        idx = [header.index(c) for c in COLUMNS]
        rows = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            try:
                rows.append([float(row[i]) for i in idx])
            except (ValueError, IndexError):
                raise ValueError(f"{path}:{lineno}: expected numbers in columns {','.join(COLUMNS)}") from None
    data = np.asarray(rows, dtype=float).reshape(-1, len(COLUMNS))
    try:
        return Demonstration.from_arrays(data[:, 0], data[:, 1:4], data[:, 4:8], data[:, 8])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def write_demo_csv(path: str | os.PathLike[str], demo: Demonstration) -> None:
    """Write a demonstration CSV atomically (temporary file, then rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = np.column_stack([demo.t, demo.p, demo.q, demo.fn])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(",".join(COLUMNS) + "\n")
            np.savetxt(fh, data, delimiter=",", fmt="%.9g")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
