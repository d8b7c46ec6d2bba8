"""The tool orientation over a surface: distance-weighted intrinsic means on S3 (eqs. 5-7).

For a query position y take the (at most K) demonstration points within radius d, weigh them
by w_j = (d - |y - y_j|) / d and take their weighted intrinsic mean. Two variants:

* ``mean`` (the paper): average the demonstrated orientations q_j themselves. Where the surface
  curves, neighbours a few centimetres away were held along a different normal, so the mean is
  pulled towards the neighbourhood's average normal (biased near sharp features and at the edge
  of the demonstrated region, where the neighbours lie on one side).
* ``relative``: average r_j = conj(F(y_j)) q_j, the orientation relative to the *encoded*
  surface frame F at y_j (z along the inward normal of the fitted surface), and re-apply the
  mean at the query's own frame: q(y) = F(y) r(y). The residual is the craftsman's lean and
  yaw relative to the surface; it varies slowly, so averaging it over a wide radius removes
  wobble without smearing curvature into the tool axis.

The query sets are neighbour lists from a cKDTree, and the Karcher iteration runs for all
queries at once (:func:`geo_dmp_ros.core.karcher.padded_intrinsic_mean`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from . import quaternion as quat
from .karcher import grouped_intrinsic_mean, padded_intrinsic_mean
from .projection_frame import ProjectionFrame

Array = NDArray[np.float64]

ORIENTATION_METHODS = ("mean", "relative")


def surface_frames(frame: ProjectionFrame, normals: ArrayLike) -> Array:
    """Reference tool frames on the surface: z_tool = -normal, x_tool near e_u.

    The frame for a flat patch (z = -e_n, x = e_u) is turned by the smallest rotation that
    takes -e_n to -normal, so the frame is smooth in the normal and exact to invert.

    Parameters
    ----------
    frame : ProjectionFrame
    normals : array_like, shape (Q, 3)
        Outward unit normals (within 90 degrees of e_n).

    Returns
    -------
    ndarray, shape (Q, 4)
    """
    n = np.asarray(normals, float)
    base = quat.from_matrix(np.stack([frame.axes[0], -frame.axes[1], -frame.axes[2]], axis=1))
    a = -frame.axes[2]
    b = -n
    swing = np.concatenate([1.0 + (b @ a)[:, None], np.cross(a, b)], axis=1)
    swing /= np.linalg.norm(swing, axis=1, keepdims=True)
    return quat.multiply(swing, base)


@dataclass(frozen=True)
class OrientationField:
    """Demonstrated orientations attached to positions, queried by weighted intrinsic mean.

    Attributes
    ----------
    method : str
        "mean" (the paper) or "relative" (orientation relative to the encoded surface frame).
    points : ndarray, shape (N, 3)
        Demonstration positions, metres, world frame.
    q : ndarray, shape (N, 4)
        The demonstrated orientations ("mean") or the residuals conj(F(y_j)) q_j ("relative").
    radius : float
        d, metres: neighbours farther than this do not count.
    max_neighbours : int
        K: at most this many nearest neighbours within d.
    """

    method: str
    points: Array
    q: Array
    radius: float
    max_neighbours: int = 64
    _tree: cKDTree = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.method not in ORIENTATION_METHODS:
            raise ValueError(f"unknown orientation method {self.method!r}; choose one of {', '.join(ORIENTATION_METHODS)}")
        p = np.asarray(self.points, float)
        q = np.asarray(self.q, float)
        if p.ndim != 2 or p.shape[1] != 3 or q.shape != (len(p), 4) or len(p) == 0:
            raise ValueError(f"OrientationField: need points (N, 3) and q (N, 4), got {p.shape}, {q.shape}")
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise ValueError("OrientationField: NaN or inf in points or orientations")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"OrientationField: radius must be positive, got {self.radius}")
        if self.max_neighbours < 1:
            raise ValueError(f"OrientationField: max_neighbours must be >= 1, got {self.max_neighbours}")
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "q", quat.as_quaternions(q, name="OrientationField q", tol=1e-2))
        object.__setattr__(self, "_tree", cKDTree(p))

    def evaluate(self, points: ArrayLike, frames: ArrayLike | None = None) -> Array:
        """Orientations at query positions.

        Parameters
        ----------
        points : array_like, shape (Q, 3)
            Query positions on the surface, metres.
        frames : array_like, shape (Q, 4), optional
            Encoded surface frames F(y) at the queries (:func:`surface_frames`); required for
            the "relative" method.

        Returns
        -------
        ndarray, shape (Q, 4)
            Unit quaternions (w, x, y, z), sign-canonical.

        Raises
        ------
        ValueError
            If a query has no demonstration point within the radius (out of support), the
            frames are missing for "relative", or the input is malformed.
        """
        y = np.atleast_2d(np.asarray(points, float))
        if y.ndim != 2 or y.shape[1] != 3 or not np.all(np.isfinite(y)):
            raise ValueError(f"orientation query: need finite points of shape (Q, 3), got {y.shape}")
        k = min(self.max_neighbours, len(self.points))
        dist, idx = self._tree.query(y, k=k, distance_upper_bound=self.radius)
        dist = dist.reshape(len(y), k)
        idx = idx.reshape(len(y), k)
        found = np.isfinite(dist)
        lonely = ~found[:, 0]
        if np.any(lonely):
            j = int(np.flatnonzero(lonely)[0])
            d0, _ = self._tree.query(y[j])
            raise ValueError(
                f"orientation query at ({y[j, 0]:.4f}, {y[j, 1]:.4f}, {y[j, 2]:.4f}) m is outside the support: "
                f"the nearest demonstration point is {1000 * d0:.1f} mm away (radius {1000 * self.radius:.1f} mm)"
            )
        # Neighbours come sorted by distance: drop the columns no query filled.
        kmax = int(found.sum(axis=1).max())
        dist, idx, found = dist[:, :kmax], idx[:, :kmax], found[:, :kmax]
        w = np.where(found, (self.radius - np.where(found, dist, 0.0)) / self.radius, 0.0)
        # A query exactly at the radius has weight 0 for every neighbour: keep the nearest.
        w[:, 0] = np.maximum(w[:, 0], 1e-12)
        qs = self.q[np.where(found, idx, 0)]
        mean = padded_intrinsic_mean(qs, w)
        if self.method == "mean":
            return mean
        if frames is None:
            raise ValueError("orientation query: the relative method needs the surface frames at the queries")
        f = np.asarray(frames, float).reshape(len(y), 4)
        return quat.canonical(quat.multiply(f, mean))

    @classmethod
    def build(cls, method: str, points: ArrayLike, q: ArrayLike, radius: float, max_neighbours: int = 64,
              frames: ArrayLike | None = None, thin: float = 0.0) -> "OrientationField":
        """Make a field from demonstrations.

        Parameters
        ----------
        method, radius, max_neighbours
            As the attributes.
        points : array_like, shape (N, 3)
        q : array_like, shape (N, 4)
        frames : array_like, shape (N, 4), optional
            F(y_j) at the data; required for "relative".
        thin : float
            Keep one sample (the intrinsic mean of the cell's samples) per cube of this size,
            metres, so that a wide radius still holds few neighbours; 0 keeps all samples.
        """
        p = np.asarray(points, float)
        qq = quat.as_quaternions(q, name="orientations", tol=1e-2)
        if method == "relative":
            if frames is None:
                raise ValueError("OrientationField.build: the relative method needs the surface frames at the data")
            qq = quat.multiply(quat.conjugate(np.asarray(frames, float)), qq)
        if thin > 0:
            cell = np.floor((p - p.min(axis=0)) / thin).astype(np.int64)
            _, group, counts = np.unique(cell, axis=0, return_inverse=True, return_counts=True)
            group = group.reshape(-1)
            p = np.stack([np.bincount(group, weights=p[:, k]) for k in range(3)], axis=1) / counts[:, None]
            qq = grouped_intrinsic_mean(qq, group, len(counts))
        return cls(method, p, quat.canonical(qq), float(radius), int(max_neighbours))
