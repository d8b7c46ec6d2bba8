"""A triangle mesh of an encoded surface over its demonstrated support, with the force field.

For viewers (the ``surface/marker`` of ``surface_encoder``): a square grid in the metric
coordinates of the model's projection plane, over the support's bounding box, lifted onto the
encoded height field. Only grid points in the support (:meth:`Support.contains`) become
vertices and only triangles whose three vertices are all in it are kept: the mesh never shows
the fit where it would extrapolate. ROS-free.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .surface_model import SurfaceModel

Array = NDArray[np.float64]

#: Default number of grid cells along the longer side of the support's bounding box.
DEFAULT_MAX_CELLS = 48


@dataclass(frozen=True)
class SurfaceMesh:
    """Triangles on an encoded surface, with the encoded force at each vertex.

    Attributes
    ----------
    vertices : ndarray, shape (N, 3)
        World positions on the encoded surface, metres (every one in the support and used by
        at least one triangle).
    triangles : ndarray of int, shape (M, 3)
        Vertex indices, counter-clockwise seen from the outward side (the tool's side).
    force : ndarray, shape (N,)
        Encoded normal force at each vertex, newtons.
    normals : ndarray, shape (N, 3)
        Outward unit normals of the encoded surface at the vertices.
    cell : float
        Grid spacing in the projection plane, metres.
    """

    vertices: Array
    triangles: NDArray[np.int64]
    force: Array
    normals: Array
    cell: float

    @property
    def force_range(self) -> tuple[float, float]:
        """(min, max) of the vertex forces, newtons."""
        return float(self.force.min()), float(self.force.max())


def surface_mesh(model: SurfaceModel, cell: float | None = None, max_cells: int = DEFAULT_MAX_CELLS) -> SurfaceMesh:
    """Mesh the encoded surface of ``model`` over its support.

    Parameters
    ----------
    model : SurfaceModel
    cell : float, optional
        Grid spacing in the projection plane, metres. Default: the longer side of the
        support's bounding box (its points plus the support radius) / ``max_cells``.
    max_cells : int
        Cells along the longer side when ``cell`` is omitted (>= 2).

    Returns
    -------
    SurfaceMesh
        A grid cell with all four corners in the support gives two triangles, one with three
        corners gives the triangle of those three.

    Raises
    ------
    ValueError
        If ``cell`` is not positive or no triangle lies in the support (a cell too coarse for
        a narrow support).
    """
    scale = np.asarray(model.frame.scale, float)
    sup = model.support
    x = sup.uv / scale  # metric plane coordinates
    r = sup.radius / float(scale.min())
    lo, hi = x.min(axis=0) - r, x.max(axis=0) + r
    if cell is None:
        if max_cells < 2:
            raise ValueError(f"surface_mesh: max_cells must be >= 2, got {max_cells}")
        cell = float((hi - lo).max()) / max_cells
    if not (np.isfinite(cell) and cell > 0):
        raise ValueError(f"surface_mesh: cell must be positive, got {cell}")
    nu = int(np.floor((hi[0] - lo[0]) / cell)) + 1
    nv = int(np.floor((hi[1] - lo[1]) / cell)) + 1
    gu = lo[0] + 0.5 * (hi[0] - lo[0] - (nu - 1) * cell) + cell * np.arange(nu)
    gv = lo[1] + 0.5 * (hi[1] - lo[1] - (nv - 1) * cell) + cell * np.arange(nv)
    grid = np.stack(np.meshgrid(gu, gv, indexing="ij"), axis=-1).reshape(-1, 2)
    inside = sup.contains(grid * scale).reshape(nu, nv)

    # Corners of cell (i, j): a (i, j), b (i+1, j), c (i+1, j+1), d (i, j+1); counter-clockwise in (u, v).
    index = np.arange(nu * nv).reshape(nu, nv)
    ids = {k: index[sl].ravel() for k, sl in (("a", np.s_[:-1, :-1]), ("b", np.s_[1:, :-1]),
                                                ("c", np.s_[1:, 1:]), ("d", np.s_[:-1, 1:]))}
    ins = {k: inside.ravel()[v] for k, v in ids.items()}
    count = sum(ins[k].astype(int) for k in "abcd")
    tris = []
    full = count == 4
    tris += [np.column_stack([ids["a"], ids["b"], ids["c"]])[full], np.column_stack([ids["a"], ids["c"], ids["d"]])[full]]
    three = count == 3
    for missing, corners in (("a", "bcd"), ("b", "acd"), ("c", "abd"), ("d", "abc")):
        sel = three & ~ins[missing]
        tris.append(np.column_stack([ids[k] for k in corners])[sel])
    tri = np.concatenate(tris).astype(np.int64)
    if len(tri) == 0:
        raise ValueError(f"surface_mesh: no grid cell of {1000 * cell:.1f} mm lies in the support "
                         f"(support radius {1000 * sup.radius:.1f} mm); use a smaller cell")

    used = np.unique(tri)
    remap = np.full(nu * nv, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    tri = remap[tri]
    uv = grid[used] * scale
    vertices, normals = model.lift(uv)
    force = np.asarray(model.force(uv), float).reshape(-1)

    # Wind every triangle counter-clockwise seen from the outward side.
    e1 = vertices[tri[:, 1]] - vertices[tri[:, 0]]
    e2 = vertices[tri[:, 2]] - vertices[tri[:, 0]]
    facing = np.einsum("ij,ij->i", np.cross(e1, e2), normals[tri].mean(axis=1))
    flip = facing < 0
    tri[flip] = tri[flip][:, [0, 2, 1]]
    return SurfaceMesh(vertices, tri, force, normals, float(cell))


__all__ = ["DEFAULT_MAX_CELLS", "SurfaceMesh", "surface_mesh"]
