"""The layers on a coated part: paint over putty over the part (the paper's Figs. 14 and 17).

The paper's free-form experiment covers its part with about 2.5 mm of grey putty, then black
paint about 2 mm thick on the left half and 1 mm on the right. The craftsman presses harder where
the paint is thicker; grinding should take all the paint off and leave the putty intact.

A :class:`Coating` holds the layer thicknesses as functions of the part's *local* (x, y) (metres,
relative to the part's centre, as :class:`~geo_dmp_ros.core.parts.FreeFormPart` uses them), and
the force the craftsman presses with over a given paint thickness. The thickness is measured
along the surface normal; the part's surface (``FreeFormPart.height``) is the top of the paint,
which is what the tool touches before grinding.

Paint maps are given by a spec string (:func:`parse_paint_map`):

- ``halves:LEFT_MM,RIGHT_MM``: LEFT_MM on the left half as seen from the robot's base (local
  y > 0), RIGHT_MM on the right (y < 0) (the paper: ``halves:2,1``). The boundary runs along x,
  the way the robot reaches across the part, so every pass along y crosses it;
- ``uniform:MM``;
- a path to a ``.csv`` file with columns ``x_mm, y_mm, paint_mm`` on a regular grid (local
  coordinates), interpolated bilinearly and held constant beyond its edge.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

ThicknessFn = Callable[[Array, Array], Array]

#: The paper's coating: 2.5 mm putty; paint 2 mm on the left half, 1 mm on the right.
PAPER_PUTTY_MM = 2.5
PAPER_PAINT_MAP = "halves:2,1"

#: Width of the paint's step between halves (a tanh over +-STEP_WIDTH), metres: sharp on the
#: scale of the tool (the disc's pad touches over ~30 mm) yet smooth for the force design.
STEP_WIDTH = 0.001

#: The craftsman's force over paint: FORCE_AT_0 + FORCE_PER_MM * paint_mm, newtons. 1 mm -> 12 N,
#: 2 mm -> 20 N: the same pair as the built-in gentle part's force map.
FORCE_AT_0 = 4.0
FORCE_PER_MM = 8.0


def _halves(left: float, right: float) -> ThicknessFn:
    def paint(x: Array, y: Array) -> Array:
        w = 0.5 * (1.0 + np.tanh(np.asarray(y, float) / STEP_WIDTH))  # 1 on the left (y > 0)
        return np.broadcast_to(right + (left - right) * w, np.broadcast(x, y).shape).copy()
    return paint


def _uniform(value: float) -> ThicknessFn:
    def paint(x: Array, y: Array) -> Array:
        return np.full(np.broadcast(x, y).shape, value)
    return paint


def _grid_map(path: Path) -> ThicknessFn:
    from scipy.interpolate import RegularGridInterpolator

    try:
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise ValueError(f"paint map {path}: cannot read it as CSV 'x_mm,y_mm,paint_mm' ({exc})") from None
    if data.shape[1] != 3 or len(data) < 4:
        raise ValueError(f"paint map {path}: need columns x_mm,y_mm,paint_mm and at least a 2x2 grid, got shape {data.shape}")
    xs, ys = np.unique(data[:, 0]), np.unique(data[:, 1])
    if len(xs) * len(ys) != len(data) or len(xs) < 2 or len(ys) < 2:
        raise ValueError(f"paint map {path}: the points are not a full regular grid ({len(xs)} x {len(ys)} != {len(data)} rows)")
    grid = np.full((len(xs), len(ys)), np.nan)
    grid[np.searchsorted(xs, data[:, 0]), np.searchsorted(ys, data[:, 1])] = data[:, 2]
    if not np.all(np.isfinite(grid)) or grid.min() < 0:
        raise ValueError(f"paint map {path}: thickness must be finite and >= 0 mm")
    interp = RegularGridInterpolator((xs / 1000.0, ys / 1000.0), grid / 1000.0, bounds_error=False, fill_value=None)

    def paint(x: Array, y: Array) -> Array:
        xx, yy = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float))
        pts = np.stack([np.clip(xx, xs[0] / 1000, xs[-1] / 1000), np.clip(yy, ys[0] / 1000, ys[-1] / 1000)], axis=-1)
        return interp(pts.reshape(-1, 2)).reshape(xx.shape)
    return paint


def parse_paint_map(spec: str) -> ThicknessFn:
    """A paint thickness function (local x, y in m -> m) from a spec (see the module docstring).

    Raises
    ------
    ValueError
        If the spec is not one of the forms, or a thickness is negative or not finite.
    """
    if spec.endswith(".csv"):
        return _grid_map(Path(spec))  # its own errors say what is wrong with the file
    kind, _, rest = spec.partition(":")
    try:
        if kind == "halves":
            left, right = (float(v) for v in rest.split(","))
            values = [left, right]
            fn = _halves(left / 1000.0, right / 1000.0)
        elif kind == "uniform":
            values = [float(rest)]
            fn = _uniform(values[0] / 1000.0)
        else:
            raise ValueError
    except ValueError:
        raise ValueError(
            f"paint map {spec!r}: give 'halves:LEFT_MM,RIGHT_MM', 'uniform:MM' or a CSV file "
            "with columns x_mm,y_mm,paint_mm"
        ) from None
    if not all(np.isfinite(v) and v >= 0 for v in values):
        raise ValueError(f"paint map {spec!r}: thickness must be finite and >= 0 mm")
    return fn


@dataclass(frozen=True)
class Coating:
    """Paint over putty over the part.

    Attributes
    ----------
    putty : float
        Putty thickness, metres (uniform).
    paint : callable
        Paint thickness in metres of local (x, y) arrays in metres (broadcast).
    spec : str
        The paint map's spec, for files and messages.
    """

    putty: float
    paint: ThicknessFn
    spec: str

    @classmethod
    def from_spec(cls, paint_map: str = PAPER_PAINT_MAP, putty_mm: float = PAPER_PUTTY_MM) -> "Coating":
        """A coating from a paint map spec and a putty thickness in millimetres."""
        if not (np.isfinite(putty_mm) and putty_mm > 0):
            raise ValueError(f"putty thickness must be positive, got {putty_mm} mm")
        return cls(putty_mm / 1000.0, parse_paint_map(paint_map), paint_map)

    def paint_at(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Paint thickness at local (x, y), metres."""
        return np.asarray(self.paint(np.asarray(x, float), np.asarray(y, float)), float)

    def layers(self, x: ArrayLike, y: ArrayLike) -> Array:
        """Thicknesses (paint, putty) at local (x, y), metres, shape (..., 2), top layer first."""
        paint = self.paint_at(x, y)
        return np.stack([paint, np.full_like(paint, self.putty)], axis=-1)

    def craftsman_force(self, x: ArrayLike, y: ArrayLike) -> Array:
        """The normal force the craftsman presses with over the paint at local (x, y), newtons."""
        return FORCE_AT_0 + FORCE_PER_MM * 1000.0 * self.paint_at(x, y)


#: Layer names, top first, as :meth:`Coating.layers` orders them.
LAYERS = ("paint", "putty")
