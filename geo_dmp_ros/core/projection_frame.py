"""The projection frame of a free-form surface (eq. 2) and the height-field check.

A surface point y is parameterized by (u, v) = (s_u (y - o).e_u, s_v (y - o).e_v) and its height
h = (y - o).e_n above the plane through o spanned by e_u, e_v. The paper uses the XOY plane of the
base frame; a plane fitted to the points by PCA (least-variance axis as normal) lets a tilted
part work the same way. Either way the encoding only makes sense if the surface is a height
field over the plane: single valued, and seen from the side the tool comes from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: A demonstrated tool axis tilted further than this from the plane normal means the
#: surface is not a height field over the plane (it folds over or is seen edge-on).
MAX_TILT_DEG = 75.0


@dataclass(frozen=True)
class ProjectionFrame:
    """Plane and scales of the (u, v, h) parameterization.

    Attributes
    ----------
    origin : ndarray, shape (3,)
        o, metres, world frame (the paper's (x_c, y_c) and the plane's height).
    axes : ndarray, shape (3, 3)
        Rows e_u, e_v, e_n: orthonormal, right-handed; e_n is the outward normal (pointing
        towards the tool, against the tool axis).
    scale : ndarray, shape (2,)
        (s_u, s_v), the paper's scaling factors (1 = metres).
    kind : str
        How the plane was chosen: "xoy", "pca" or "mean_normal".
    """

    origin: Array
    axes: Array
    scale: Array
    kind: str = "xoy"

    def __post_init__(self) -> None:
        o = np.asarray(self.origin, dtype=float)
        ax = np.asarray(self.axes, dtype=float)
        sc = np.asarray(self.scale, dtype=float)
        if o.shape != (3,) or ax.shape != (3, 3) or sc.shape != (2,):
            raise ValueError(f"ProjectionFrame: origin (3,), axes (3, 3), scale (2,) expected, got {o.shape}, {ax.shape}, {sc.shape}")
        if not (np.all(np.isfinite(o)) and np.all(np.isfinite(ax)) and np.all(np.isfinite(sc))):
            raise ValueError("ProjectionFrame: NaN or inf in origin, axes or scale")
        if np.any(sc <= 0):
            raise ValueError(f"ProjectionFrame: scales must be positive, got {sc}")
        if not np.allclose(ax @ ax.T, np.eye(3), atol=1e-6) or np.linalg.det(ax) < 0:
            raise ValueError("ProjectionFrame: axes must be orthonormal and right-handed (rows e_u, e_v, e_n)")
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "axes", ax)
        object.__setattr__(self, "scale", sc)

    @property
    def normal(self) -> Array:
        """e_n, shape (3,)."""
        return self.axes[2]

    def to_uvh(self, points: ArrayLike) -> tuple[Array, Array]:
        """World points (..., 3) -> parameters uv (..., 2) and height h (...,) in metres."""
        local = (np.asarray(points, dtype=float) - self.origin) @ self.axes.T
        return local[..., :2] * self.scale, local[..., 2]

    def to_world(self, uv: ArrayLike, h: ArrayLike) -> Array:
        """Parameters uv (..., 2) and height h (...,) -> world points (..., 3)."""
        uvp = np.asarray(uv, dtype=float) / self.scale
        hh = np.asarray(h, dtype=float)[..., None]
        return self.origin + uvp[..., :1] * self.axes[0] + uvp[..., 1:2] * self.axes[1] + hh * self.axes[2]

    def normal_to_world(self, dh_du: ArrayLike, dh_dv: ArrayLike) -> Array:
        """Outward unit normals (..., 3) of the height field with slopes dh/du, dh/dv."""
        gu = np.asarray(dh_du, dtype=float)[..., None] * self.scale[0]
        gv = np.asarray(dh_dv, dtype=float)[..., None] * self.scale[1]
        n = self.axes[2] - gu * self.axes[0] - gv * self.axes[1]
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

    def to_dict(self) -> dict:
        """JSON-ready parameters."""
        return {"origin": self.origin.tolist(), "axes": self.axes.tolist(), "scale": self.scale.tolist(), "kind": self.kind}

    @classmethod
    def from_dict(cls, d: dict) -> "ProjectionFrame":
        """Inverse of :meth:`to_dict`; raises ValueError on missing or bad entries."""
        try:
            return cls(np.asarray(d["origin"], float), np.asarray(d["axes"], float), np.asarray(d["scale"], float), str(d["kind"]))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"projection frame: missing or malformed entry ({exc})") from None


def _in_plane_axes(normal: Array) -> Array:
    """Rows e_u, e_v, e_n with e_u the world x axis projected on the plane (y if x is edge-on)."""
    n = normal / np.linalg.norm(normal)
    hint = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    eu = hint - (hint @ n) * n
    eu /= np.linalg.norm(eu)
    ev = np.cross(n, eu)
    return np.stack([eu, ev, n])


def frame_xoy(points: ArrayLike, scale: ArrayLike = (1.0, 1.0)) -> ProjectionFrame:
    """The paper's frame: the world XOY plane through the centroid of ``points`` (N, 3)."""
    p = _check_points(points)
    c = p.mean(axis=0)
    return ProjectionFrame(np.array([c[0], c[1], 0.0]), np.eye(3), np.asarray(scale, float), "xoy")


def frame_from_normal(points: ArrayLike, normal: ArrayLike, kind: str, scale: ArrayLike = (1.0, 1.0)) -> ProjectionFrame:
    """Plane through the centroid of ``points`` (N, 3) with the given outward ``normal`` (3,)."""
    p = _check_points(points)
    n = np.asarray(normal, dtype=float)
    if n.shape != (3,) or not np.all(np.isfinite(n)) or np.linalg.norm(n) < 1e-12:
        raise ValueError(f"frame_from_normal: normal must be a finite non-zero 3-vector, got {n}")
    return ProjectionFrame(p.mean(axis=0), _in_plane_axes(n), np.asarray(scale, float), kind)


def frame_pca(points: ArrayLike, outward_hint: ArrayLike | None = None, scale: ArrayLike = (1.0, 1.0)) -> ProjectionFrame:
    """Plane fitted by PCA: the least-variance direction of ``points`` (N, 3) is the normal.

    Parameters
    ----------
    points : array_like, shape (N, 3)
        Surface points, metres, N >= 3 and not collinear.
    outward_hint : array_like, shape (3,), optional
        A direction on the tool's side (e.g. the mean of the outward normals); the normal is
        flipped to agree with it. World +z when omitted.

    Raises
    ------
    ValueError
        If the points are too few, not finite, or (nearly) collinear.
    """
    p = _check_points(points)
    if len(p) < 3:
        raise ValueError(f"frame_pca: need at least 3 points, got {len(p)}")
    cov = np.cov((p - p.mean(axis=0)).T)
    evals, evecs = np.linalg.eigh(cov)
    if evals[1] <= 1e-12 * max(evals[2], 1e-300):
        raise ValueError("frame_pca: the points are (nearly) collinear; no plane can be fitted")
    n = evecs[:, 0]
    hint = np.array([0.0, 0.0, 1.0]) if outward_hint is None else np.asarray(outward_hint, float)
    if n @ hint < 0:
        n = -n
    return frame_from_normal(p, n, "pca", scale)


def _check_points(points: ArrayLike) -> Array:
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise ValueError(f"expected points of shape (N, 3) with N >= 1, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain NaN or inf")
    return p


def check_height_field(
    frame: ProjectionFrame,
    points: ArrayLike,
    outward_normals: ArrayLike | None = None,
    cell: float = 0.005,
    spread_tol: float = 0.005,
    max_tilt_deg: float = MAX_TILT_DEG,
    outlier_fraction: float = 0.01,
) -> None:
    """Refuse data that are not a single-valued height field over the frame's plane.

    Two tests: (1) the outward normals (from the demonstrated tool axes) point to the plane's
    side, within ``max_tilt_deg`` of e_n, for all but ``outlier_fraction`` of the points (tilt
    wobble and noise allowed); (2) in every (u, v) cell of size ``cell`` the heights spread by
    less than ``spread_tol`` plus what a 63-degree slope explains across the cell: two layers
    over the same place (a fold, a tube) fail.

    Parameters
    ----------
    frame : ProjectionFrame
    points : array_like, shape (N, 3)
        Surface points, metres.
    outward_normals : array_like, shape (N, 3), optional
        Unit outward normals at the points (-z_tool).
    cell, spread_tol : float
        Metres.
    max_tilt_deg, outlier_fraction : float

    Raises
    ------
    ValueError
        Naming which test failed and by how much.
    """
    p = _check_points(points)
    if outward_normals is not None:
        nrm = np.asarray(outward_normals, dtype=float)
        if nrm.shape != p.shape:
            raise ValueError(f"check_height_field: normals must have shape {p.shape}, got {nrm.shape}")
        cosang = nrm @ frame.normal
        bad = np.mean(cosang < np.cos(np.radians(max_tilt_deg)))
        if bad > outlier_fraction:
            raise ValueError(
                f"not a height field over the {frame.kind} plane: {100 * bad:.1f} % of the tool axes are "
                f"more than {max_tilt_deg:.0f} deg from the plane normal (the surface folds over or faces away)"
            )
    uv, h = frame.to_uvh(p)
    ij = np.floor(uv / (cell * frame.scale)).astype(np.int64)
    ij -= ij.min(axis=0)
    key = ij[:, 0] * (int(ij[:, 1].max()) + 1) + ij[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]]))
    hs = h[order]
    spread = np.maximum.reduceat(hs, starts) - np.minimum.reduceat(hs, starts)
    allowed = spread_tol + 2.0 * cell * np.sqrt(2.0)
    worst = int(np.argmax(spread))
    if spread[worst] > allowed:
        where = frame.to_world(uv[order][starts[worst]], 0.0)
        raise ValueError(
            f"not a height field over the {frame.kind} plane: heights spread {1000 * spread[worst]:.1f} mm "
            f"within one {1000 * cell:.0f} mm cell near ({where[0]:.3f}, {where[1]:.3f}, {where[2]:.3f}) m "
            f"(allowed {1000 * allowed:.1f} mm): two layers over the same place"
        )
