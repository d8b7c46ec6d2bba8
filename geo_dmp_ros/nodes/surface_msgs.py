"""Carriers for surface models and point fields over ROS (common_interfaces types only).

- A surface model travels as ``std_msgs/UInt8MultiArray`` holding the bytes of its versioned
  model file (``io/surface_model_file.py``): one self-describing format on disk and on the wire.
- Point fields (the encoded surface with its force field, for viewers) travel as
  ``sensor_msgs/PointCloud2`` with one FLOAT64 field per named column.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
from builtin_interfaces.msg import Time
from numpy.typing import ArrayLike
from sensor_msgs.msg import PointCloud2, PointField

from ..core.surface_model import SurfaceModel
from ..io.surface_model_file import load_surface_model, save_surface_model


def model_to_bytes(model: SurfaceModel) -> bytes:
    """The model file's bytes (written through the file format, so both stay one format)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = save_surface_model(Path(tmp) / "model.npz", model)
        return path.read_bytes()


def model_from_bytes(blob: bytes | bytearray | ArrayLike, what: str = "surface/model") -> SurfaceModel:
    """Rebuild a model from :func:`model_to_bytes` output; ValueError naming ``what`` if corrupt."""
    data = bytes(np.asarray(blob, dtype=np.uint8)) if not isinstance(blob, (bytes, bytearray)) else bytes(blob)
    if not data:
        raise ValueError(f"{what}: empty surface model")
    fd, tmp = tempfile.mkstemp(suffix=".npz")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        return load_surface_model(tmp)
    except ValueError as exc:
        raise ValueError(f"{what}: {exc}") from None
    finally:
        Path(tmp).unlink(missing_ok=True)


def cloud_from_fields(fields: dict[str, ArrayLike], frame_id: str, stamp: Time) -> PointCloud2:
    """PointCloud2 with one FLOAT64 field per column (all columns of equal length)."""
    names = list(fields)
    cols = [np.asarray(fields[n], dtype=np.float64).reshape(-1) for n in names]
    n = len(cols[0]) if cols else 0
    if any(len(c) != n for c in cols):
        raise ValueError("cloud_from_fields: columns of different lengths")
    msg = PointCloud2()
    msg.header.frame_id = frame_id
    msg.header.stamp = stamp
    msg.height, msg.width = 1, n
    msg.fields = [PointField(name=nm, offset=8 * i, datatype=PointField.FLOAT64, count=1) for i, nm in enumerate(names)]
    msg.is_bigendian = False
    msg.point_step = 8 * len(names)
    msg.row_step = msg.point_step * n
    msg.is_dense = True
    msg.data = np.column_stack(cols).astype("<f8").tobytes() if n else b""
    return msg
