"""Files a reader sees either as they were or whole: write beside, fsync, rename, fsync the folder.

A crash (even a power loss) never leaves a half-written file under the final name, which is
what keeps a recorded bag's metadata and a saved surface model readable.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Callable


def write_atomic(path: str | os.PathLike[str], fill: Callable[[BinaryIO], object]) -> Path:
    """Have ``fill`` write the new content to a binary file beside ``path``, then make it ``path``.

    The data is fsynced before the rename and the folder after it. On any error the temporary
    file is removed and the old ``path`` (if any) is untouched. Returns ``path``.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as fh:
            fill(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """:func:`write_atomic` of ``text`` as UTF-8."""
    return write_atomic(path, lambda fh: fh.write(text.encode("utf-8")))
