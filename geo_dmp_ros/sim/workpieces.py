"""Workpiece geometry for the MuJoCo scene, generated from the analytic design models in
:mod:`geo_dmp_ros.core.parts` (one module owns the shapes; this one only samples them).

- Free-form parts become height fields: MuJoCo collides meshes as their convex hulls, so a
  curved surface must be an hfield. A 2 mm grid keeps the triangulation within 10 um of the
  analytic surface on the curved dome (sag h^2 / 8R with R = 0.1 m) and contact cheap.
- The C-shaped chamfer plate becomes a ring of small convex prisms (one convex mesh per
  angular segment), each carrying the plate's cross-section with its 45-degree chamfer; 2-degree
  segments keep the faceted chamfer within 15 um of the true cone.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..core.parts import ChamferPart, FreeFormPart

Array = NDArray[np.float64]


@dataclass(frozen=True)
class HeightFieldData:
    """A sampled free-form surface in MuJoCo's hfield layout.

    Attributes
    ----------
    elevation : ndarray, shape (nrow, ncol)
        Normalized heights in [0, 1]; row index runs along +y, column index along +x.
    size : tuple of float
        MuJoCo hfield size (radius_x, radius_y, elevation_z, base_z), m.
    pos : ndarray, shape (3,)
        World position of the hfield geom (centre; z of elevation 0), m.
    """

    elevation: Array
    size: tuple[float, float, float, float]
    pos: Array


def heightfield(part: FreeFormPart, spacing: float = 0.002, margin: float = 0.02, base: float = 0.03) -> HeightFieldData:
    """Sample ``part`` on a regular grid covering its rectangle plus ``margin`` on every side.

    Parameters
    ----------
    part : FreeFormPart
    spacing : float
        Grid spacing, m.
    margin : float
        Extra extent beyond the part's demonstrable half size, m.
    base : float
        Thickness of the solid below the lowest surface point, m.
    """
    if spacing <= 0 or margin < 0 or base <= 0:
        raise ValueError(f"heightfield: spacing, base must be > 0 and margin >= 0 (got {spacing}, {margin}, {base})")
    rx = part.half_size[0] + margin
    ry = part.half_size[1] + margin
    ncol = int(np.ceil(2 * rx / spacing)) + 1
    nrow = int(np.ceil(2 * ry / spacing)) + 1
    xs = part.center[0] + np.linspace(-rx, rx, ncol)
    ys = part.center[1] + np.linspace(-ry, ry, nrow)
    xx, yy = np.meshgrid(xs, ys)  # rows along y, columns along x: MuJoCo's layout
    z = part.height(xx, yy)
    zmin, zmax = float(z.min()), float(z.max())
    span = max(zmax - zmin, 1e-6)
    elevation = (z - zmin) / span
    return HeightFieldData(elevation, (rx, ry, span, base), np.array([part.center[0], part.center[1], zmin]))


def chamfer_segments(part: ChamferPart, segment_deg: float = 2.0) -> list[Array]:
    """Vertices of the convex prisms that make up the C-shaped plate.

    Parameters
    ----------
    part : ChamferPart
    segment_deg : float
        Angular size of one prism, degrees.

    Returns
    -------
    list of ndarray, each shape (10, 3)
        World-frame vertices of one prism (two copies of :meth:`ChamferPart.cross_section`).

    Raises
    ------
    ValueError
        If the part's inner radius leaves no plate.
    """
    section = part.cross_section()
    n = max(1, int(np.ceil(np.rad2deg(part.sweep) / segment_deg)))
    phis = np.linspace(part.phi_start, part.phi_end(), n + 1)
    cx, cy = part.center
    prisms = []
    for a0, a1 in zip(phis[:-1], phis[1:]):
        verts = []
        for a in (a0, a1):
            for r, z in section:
                verts.append([cx + r * np.cos(a), cy + r * np.sin(a), z])
        prisms.append(np.asarray(verts))
    return prisms
