"""The ``grind/reference`` carrier: a position-orientation-force reference as a PointCloud2.

No common_interfaces message holds "pose plus normal force per sample", so a reference travels
as a ``sensor_msgs/PointCloud2`` with named fields, one point per sample, in time order:

=====  =======  ==========================================================================
field  type     meaning
=====  =======  ==========================================================================
t      float64  time of the sample, s (strictly increasing; the demonstrated timing)
x      float64  tool position in ``header.frame_id`` (``world``), m
y      float64
z      float64
qw     float64  tool orientation, unit quaternion; named fields, so there is no xyzw/wxyz
qx     float64  question here (the core is wxyz)
qy     float64
qz     float64
fn     float64  normal force the tool presses with along +z_tool, N (positive = press)
=====  =======  ==========================================================================

``height`` is 1, ``width`` the number of samples, little-endian, ``point_step`` 72 bytes,
``is_dense`` true. Viewers (RViz) show it as a cloud along the path with ``fn`` as a
colour channel. Readers (:func:`cloud_to_reference`) look fields up by *name*, accept float32 or
float64 fields in any order, either byte order, padding and extra fields (e.g. a progress ``s``),
and validate the values through :meth:`Demonstration.from_arrays`.

Publish it reliable + transient local (depth 1, :data:`REFERENCE_QOS`) so a stepper that
starts later still receives the latest reference.
"""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import PointCloud2, PointField

from ..core.demonstration import Demonstration
from .qos import LATCHED

#: Field names, in the order this module writes them.
REFERENCE_FIELDS: tuple[str, ...] = ("t", "x", "y", "z", "qw", "qx", "qy", "qz", "fn")

#: QoS of ``grind/reference``: reliable, transient local, depth 1 (the latest reference).
REFERENCE_QOS = LATCHED

_NUMPY_OF_FIELD = {
    PointField.INT8: "i1", PointField.UINT8: "u1", PointField.INT16: "i2", PointField.UINT16: "u2",
    PointField.INT32: "i4", PointField.UINT32: "u4", PointField.FLOAT32: "f4", PointField.FLOAT64: "f8",
}


def reference_to_cloud(demo: Demonstration, stamp: Time, frame_id: str = "world",
                       msg: PointCloud2 | None = None) -> PointCloud2:
    """A reference (or demonstration) as a ``grind/reference`` PointCloud2.

    Parameters
    ----------
    demo : Demonstration
        ``t`` (N,) s, ``p`` (N, 3) m, ``q`` (N, 4) wxyz, ``fn`` (N,) N.
    stamp : builtin_interfaces/Time
        Header stamp.
    frame_id : str
        Frame of the positions and orientations.
    msg : PointCloud2, optional
        Message to fill (a new one by default).

    Returns
    -------
    PointCloud2
        One float64 point per sample with the fields of :data:`REFERENCE_FIELDS`.
    """
    data = np.column_stack([demo.t, demo.p, demo.q, demo.fn]).astype("<f8", copy=False)
    n = data.shape[0]
    out = PointCloud2() if msg is None else msg
    out.header.stamp = stamp
    out.header.frame_id = frame_id
    out.height = 1
    out.width = n
    out.fields = [PointField(name=name, offset=8 * i, datatype=PointField.FLOAT64, count=1)
                  for i, name in enumerate(REFERENCE_FIELDS)]
    out.is_bigendian = False
    out.point_step = 8 * len(REFERENCE_FIELDS)
    out.row_step = out.point_step * n
    out.data = np.ascontiguousarray(data).tobytes()
    out.is_dense = True
    return out


def cloud_to_reference(msg: PointCloud2, min_samples: int = 3) -> Demonstration:
    """Read a ``grind/reference`` PointCloud2 back into a validated :class:`Demonstration`.

    Parameters
    ----------
    msg : PointCloud2
        A cloud with (at least) the fields of :data:`REFERENCE_FIELDS`, float32 or float64,
        ``count`` 1, any order and offsets.
    min_samples : int
        Fewer points than this are refused.

    Returns
    -------
    Demonstration
        Quaternions renormalized and made sign-continuous.

    Raises
    ------
    ValueError
        If a field is missing, not a float or has ``count`` != 1, the layout does not match the
        data size, or the values are invalid (NaN, non-increasing t, non-unit quaternion: see
        :meth:`Demonstration.from_arrays`). The message says which.
    """
    by_name = {f.name: f for f in msg.fields}
    missing = [name for name in REFERENCE_FIELDS if name not in by_name]
    if missing:
        raise ValueError(f"reference cloud lacks field(s) {', '.join(missing)} "
                         f"(needs {', '.join(REFERENCE_FIELDS)}; has {', '.join(by_name) or 'none'})")
    n = int(msg.width) * int(msg.height)
    step = int(msg.point_step)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for name in REFERENCE_FIELDS:
        f = by_name[name]
        if f.datatype not in (PointField.FLOAT32, PointField.FLOAT64):
            code = _NUMPY_OF_FIELD.get(f.datatype, f"datatype {f.datatype}")
            raise ValueError(f"reference cloud field {name!r} must be float32 or float64, got {code}")
        if f.count != 1:
            raise ValueError(f"reference cloud field {name!r} must have count 1, got {f.count}")
        size = 4 if f.datatype == PointField.FLOAT32 else 8
        if f.offset + size > step:
            raise ValueError(f"reference cloud field {name!r} (offset {f.offset}, {size} bytes) "
                             f"lies outside the point_step {step}")
        names.append(name)
        formats.append(order + ("f4" if size == 4 else "f8"))
        offsets.append(int(f.offset))
    if msg.height > 1 and int(msg.row_step) != step * int(msg.width):
        raise ValueError(f"reference cloud row_step {msg.row_step} != point_step {step} x width {msg.width} "
                         "(padded rows are not supported)")
    raw = memoryview(msg.data).cast("B") if not isinstance(msg.data, (bytes, bytearray)) else msg.data
    if len(raw) != n * step:
        raise ValueError(f"reference cloud holds {len(raw)} bytes, expected {n} points x {step} bytes = {n * step}")
    if n < min_samples:
        raise ValueError(f"reference cloud has {n} points, at least {min_samples} needed")
    dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": step})
    rec = np.frombuffer(raw, dtype=dtype, count=n)
    col = {name: rec[name].astype(np.float64) for name in names}
    try:
        return Demonstration.from_arrays(
            col["t"], np.column_stack([col["x"], col["y"], col["z"]]),
            np.column_stack([col["qw"], col["qx"], col["qy"], col["qz"]]), col["fn"], min_samples=min_samples)
    except ValueError as exc:
        raise ValueError(f"reference cloud: {exc}") from None
