"""Surface model files: an encoded free-form surface saved to disk and loaded back.

Format (version 1): a NumPy ``.npz`` archive (zip, no pickles) holding the model's arrays plus a
``__meta__`` member with UTF-8 JSON::

    {"format": "geo_dmp_ros.surface_model", "version": 1, "model": {...parameters...}}

The parameters include the projection frame (origin, axes, scales: the parameterization of
eq. 2), both kernel grids, the fit methods, the support and orientation radii and the encoding
statistics. Writes are atomic (temporary file in the same folder, fsync, rename), so a reader
never sees a half-written model. A missing file raises FileNotFoundError; a truncated, corrupt,
foreign or too-new file raises ValueError saying so.
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from ..core.surface_model import SurfaceModel
from .atomic_file import write_atomic

FORMAT = "geo_dmp_ros.surface_model"
VERSION = 1
_META = "__meta__"


def save_surface_model(path: str | os.PathLike[str], model: SurfaceModel) -> Path:
    """Write ``model`` to ``path`` atomically; returns the path.

    Raises
    ------
    OSError
        If the folder cannot be created or written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta, arrays = model.to_state()
    header = {"format": FORMAT, "version": VERSION, "model": meta}
    blob = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    write_atomic(path, lambda fh: np.savez(fh, **{_META: blob}, **arrays))
    return path


def load_surface_model(path: str | os.PathLike[str]) -> SurfaceModel:
    """Read a model written by :func:`save_surface_model`.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        If the file is not a surface model, is truncated or corrupt, has a newer version than
        this code reads, or its contents are inconsistent; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such surface model file")
    try:
        with np.load(path, allow_pickle=False) as data:
            if _META not in data.files:
                raise ValueError("no model header (not a geo_dmp_ros surface model)")
            header = json.loads(bytes(data[_META]).decode("utf-8"))
            arrays = {k: np.asarray(data[k]) for k in data.files if k != _META}
    except (zipfile.BadZipFile, EOFError, OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: corrupt or not a surface model file ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:
        raise ValueError(f"{path}: corrupt or not a surface model file ({exc})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ValueError(f"{path}: not a geo_dmp_ros surface model (format {header.get('format') if isinstance(header, dict) else None!r})")
    version = header.get("version")
    if not isinstance(version, int) or version < 1:
        raise ValueError(f"{path}: bad model version {version!r}")
    if version > VERSION:
        raise ValueError(f"{path}: model version {version} is newer than this geo_dmp_ros reads ({VERSION}); upgrade")
    try:
        return SurfaceModel.from_state(header["model"], arrays)
    except (KeyError, ValueError) as exc:
        raise ValueError(f"{path}: inconsistent surface model ({exc})") from None
