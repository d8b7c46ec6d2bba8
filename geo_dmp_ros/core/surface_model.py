"""Encoding of a free-form surface from several demonstrations (Section II, METHOD.md 1-2).

Pipeline of :func:`encode`:

1. **Pool** the demonstrations into one point set {y_i, q_i, f_i}: each is thinned to an even
   spacing along its path (so slow stretches do not weigh more), and demonstrations that repeat
   the same pass are replaced by their DTW mean (:mod:`geo_dmp_ros.core.dtw`).
2. **Projection frame** (:mod:`geo_dmp_ros.core.projection_frame`): the paper's XOY plane, or
   (``"auto"``, the default) a PCA plane oriented by the demonstrated tool axes, checked to be a
   height field.
3. **Density**: the along-path spacing and the gap between passes (the median distance from a
   point to the nearest point of a neighbouring pass) set the kernel spacing, the support radius
   and the orientation radius unless given.
4. **Surface** S(u, v) and **force** f(u, v) by :mod:`geo_dmp_ros.core.kernel_field` (``lwr`` =
   the paper, ``ridge`` = regularized least squares, the default: it measures better, see
   ``geo-dmp experiment surface``).
5. **Orientation** by :mod:`geo_dmp_ros.core.orientation_field` (``mean`` = the paper,
   ``relative`` = relative to the encoded surface frame, the default).
6. **Support**: a query farther than the support radius (in the plane) from every demonstration
   point, or farther than a narrow edge radius outwards from the outermost ones, is refused
   with ValueError: the model never extrapolates silently.

The model is plain data: :meth:`SurfaceModel.to_state` / :meth:`SurfaceModel.from_state` give a
JSON-ready dict plus named arrays (the file format lives in
:mod:`geo_dmp_ros.io.surface_model_file`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from . import quaternion as quat
from .demonstration import Demonstration
from .dtw import dtw_mean
from .kernel_field import FIT_METHODS, KernelField, fit_field, make_grid, prepare_design
from .orientation_field import ORIENTATION_METHODS, OrientationField, surface_frames
from .projection_frame import (
    ProjectionFrame,
    check_height_field,
    frame_from_normal,
    frame_pca,
    frame_xoy,
)

Array = NDArray[np.float64]

FRAME_KINDS = ("auto", "pca", "xoy", "mean_normal")
#: Defaults chosen by the surface experiment (see README / results of `geo-dmp experiment surface`).
DEFAULT_SURFACE_METHOD = "ridge"
DEFAULT_FORCE_METHOD = "ridge"
DEFAULT_ORIENTATION_METHOD = "relative"


# ----------------------------------------------------------------------------------------------
# Pooling
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PointSet:
    """Pooled demonstration points.

    Attributes
    ----------
    p : ndarray, shape (N, 3)
        Positions, metres, world frame.
    q : ndarray, shape (N, 4)
        Orientations (w, x, y, z).
    f : ndarray, shape (N,)
        Normal force, newtons.
    pass_id : ndarray of int, shape (N,)
        Which pooled pass (a demonstration or a DTW mean of repeats) each point comes from.
    """

    p: Array
    q: Array
    f: Array
    pass_id: NDArray[np.intp]

    def __len__(self) -> int:
        return len(self.p)


def robust_arc_length(p: ArrayLike, delta: float = 0.002) -> Array:
    """Arc length along an ordered path (N, 3) that sensor noise does not inflate, metres.

    Summing |p_{k+1} - p_k| over densely sampled, noisy positions measures mostly the noise
    (0.3 mm of noise per 0.02 mm step inflates a pass forty-fold). The length is therefore
    summed over every m-th sample, m chosen so those samples lie about ``delta`` apart, and
    interpolated by index in between.
    """
    pts = np.asarray(p, float)
    n = len(pts)
    if n < 3:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    lag = max(1, n // 20)
    per_sample = float(np.median(np.linalg.norm(pts[lag:] - pts[:-lag], axis=1))) / lag
    m = int(np.clip(np.ceil(delta / max(per_sample, 1e-12)), 1, n - 1))
    idx = np.arange(0, n, m)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    s_sub = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts[idx], axis=0), axis=1))])
    return np.interp(np.arange(n), idx, s_sub)


def thin_by_arc_length(demo: Demonstration, spacing: float) -> Demonstration:
    """Keep the first sample of every ``spacing`` metres of path (all samples if spacing <= 0).

    The path length is :func:`robust_arc_length` (not inflated by sensor noise); the kept
    samples are the original ones.
    """
    if spacing <= 0 or len(demo) < 3:
        return demo
    s = robust_arc_length(demo.p, delta=max(2.0 * spacing, 0.002))
    bins = np.floor(s / spacing).astype(np.int64)
    keep = np.flatnonzero(np.concatenate([[True], bins[1:] != bins[:-1]]))
    if keep[-1] != len(demo) - 1:
        keep = np.append(keep, len(demo) - 1)
    if len(keep) < 3:
        keep = np.unique(np.linspace(0, len(demo) - 1, 3).astype(int))
    return Demonstration(demo.t[keep], demo.p[keep], demo.q[keep], demo.fn[keep])


def find_repeats(demos: Sequence[Demonstration], tol: float) -> list[list[int]]:
    """Group demonstrations that retrace the same pass.

    Two demonstrations repeat each other when the mean distance from the points of each to the
    nearest point of the other is below ``tol`` (metres) both ways. Groups are the connected
    components of that relation.

    Returns
    -------
    list of list of int
        Indices into ``demos``, every index in exactly one group, in input order.
    """
    n = len(demos)
    trees = [cKDTree(d.p) for d in demos]
    parent = list(range(n))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    lo = np.array([d.p.min(axis=0) for d in demos]) if n else np.zeros((0, 3))
    hi = np.array([d.p.max(axis=0) for d in demos]) if n else np.zeros((0, 3))
    for i in range(n):
        for j in range(i + 1, n):
            # Bounding boxes farther apart than tol cannot be repeats: skip the tree queries.
            if np.any(lo[i] - hi[j] > tol) or np.any(lo[j] - hi[i] > tol):
                continue
            dij = trees[j].query(demos[i].p)[0].mean()
            if dij >= tol:
                continue
            dji = trees[i].query(demos[j].p)[0].mean()
            if dji < tol:
                parent[root(j)] = root(i)
    groups: dict[int, list[int]] = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    return list(groups.values())


def _same_direction(demo: Demonstration, like: Demonstration) -> Demonstration:
    """``demo`` reversed in order (and time) if it runs against ``like`` (back-and-forth repeats)."""
    if np.dot(demo.p[-1] - demo.p[0], like.p[-1] - like.p[0]) >= 0:
        return demo
    return Demonstration(demo.t[-1] - demo.t[::-1], demo.p[::-1], demo.q[::-1], demo.fn[::-1])


def pool_demonstrations(
    demos: Sequence[Demonstration],
    spacing: float = 0.0005,
    merge_repeats: bool = True,
    repeat_tol: float = 0.006,
    dtw_band: float | None = None,
) -> PointSet:
    """Pool demonstrations into one point set (step 1 of :func:`encode`).

    Parameters
    ----------
    demos : sequence of Demonstration
        At least one.
    spacing : float
        Thin each demonstration to one sample per ``spacing`` metres of path (0 keeps all).
    merge_repeats : bool
        Replace demonstrations that retrace the same pass (:func:`find_repeats`) by their DTW
        mean (:func:`geo_dmp_ros.core.dtw.dtw_mean`); a repeat run the other way is reversed
        first.
    repeat_tol : float
        Metres; see :func:`find_repeats`.
    dtw_band : float, optional
        Sakoe-Chiba band for the DTW (fraction), None for the full matrix.

    Raises
    ------
    ValueError
        On no demonstrations, non-finite values or bad parameters.
    """
    if len(demos) == 0:
        raise ValueError("no demonstrations to encode")
    if not (np.isfinite(spacing) and spacing >= 0):
        raise ValueError(f"pool spacing must be >= 0 metres, got {spacing}")
    for k, d in enumerate(demos):
        if not isinstance(d, Demonstration):
            raise ValueError(f"demonstration {k}: expected a Demonstration, got {type(d).__name__}")
        for name, arr in (("positions", d.p), ("orientations", d.q), ("force", d.fn)):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"demonstration {k}: {name} contain NaN or inf")
    thinned = [thin_by_arc_length(d, spacing) for d in demos]
    passes: list[Demonstration]
    if merge_repeats and len(thinned) > 1:
        passes = []
        for group in find_repeats(thinned, repeat_tol):
            members = [_same_direction(thinned[i], thinned[group[0]]) for i in group]
            passes.append(members[0] if len(members) == 1 else dtw_mean(members, band=dtw_band))
    else:
        passes = list(thinned)
    p = np.concatenate([d.p for d in passes])
    q = np.concatenate([d.q for d in passes])
    f = np.concatenate([d.fn for d in passes])
    pid = np.concatenate([np.full(len(d), k, dtype=np.intp) for k, d in enumerate(passes)])
    return PointSet(p, quat.canonical(q), f, pid)


# ----------------------------------------------------------------------------------------------
# Density and support
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Density:
    """How densely the demonstrations cover the plane.

    Attributes
    ----------
    track : float
        Median distance between neighbouring points (along a pass), metres.
    gap : float
        Median distance from a point to the nearest point of a *neighbouring* pass (another
        pass, or a stretch of the same pass far away along its path, as in a zig-zag): about
        the spacing between passes, metres. Holes in the demonstrated region do not inflate it.
    """

    track: float
    gap: float


def path_positions(p: ArrayLike, pass_id: ArrayLike) -> Array:
    """Arc length (N,) of every point along its own pass (points in recorded order, each pass
    contiguous), metres, by :func:`robust_arc_length`."""
    pts = np.asarray(p, float)
    pid = np.asarray(pass_id)
    out = np.empty(len(pts))
    first = np.flatnonzero(np.concatenate([[True], pid[1:] != pid[:-1]]))
    for i0, i1 in zip(first, np.append(first[1:], len(pts))):
        out[i0:i1] = robust_arc_length(pts[i0:i1])
    return out


def estimate_density(uv: ArrayLike, pass_id: ArrayLike, path_s: ArrayLike, max_queries: int = 4000,
                     neighbours: int = 128, seed: int = 0) -> Density:
    """Estimate :class:`Density` from plane coordinates.

    Parameters
    ----------
    uv : array_like, shape (N, 2)
        Points in the plane, metres.
    pass_id : array_like of int, shape (N,)
        Pass of every point.
    path_s : array_like, shape (N,)
        Arc length of every point along its pass (:func:`path_positions`), metres.
    max_queries : int
        Points sampled for the gap statistic.
    neighbours : int
        Nearest neighbours examined per sampled point (on a copy thinned to 1 mm).

    Raises
    ------
    ValueError
        If fewer than 3 points are given or no pass has a neighbouring pass (a surface needs
        several passes side by side).
    """
    x = np.asarray(uv, float)
    pid = np.asarray(pass_id)
    s = np.asarray(path_s, float)
    if len(x) < 3:
        raise ValueError(f"need at least 3 demonstration points, got {len(x)}")
    d_nn = cKDTree(x).query(x, k=2)[0][:, 1]
    track = float(np.median(d_nn))
    # Thin to one point per 1 mm cell so that a fixed neighbour count reaches the next pass.
    cell = np.floor((x - x.min(axis=0)) / 1e-3).astype(np.int64)
    _, keep = np.unique(cell, axis=0, return_index=True)
    xt, pt, st = x[keep], pid[keep], s[keep]
    rng = np.random.default_rng(seed)
    sample = rng.choice(len(xt), size=min(max_queries, len(xt)), replace=False)
    k = min(neighbours, len(xt))
    dist, idx = cKDTree(xt).query(xt[sample], k=k)
    dist, idx = dist.reshape(len(sample), k), idx.reshape(len(sample), k)
    other_pass = pt[idx] != pt[sample][:, None]
    # The same pass counts as a neighbour where it comes back: far along the path, near in space.
    far_along = np.abs(st[idx] - st[sample][:, None]) > 3.0 * dist + 1e-3
    eligible = other_pass | far_along
    found = eligible.any(axis=1)
    if found.mean() < 0.05:
        raise ValueError(
            "the demonstrations do not cover an area: every point's nearest neighbours lie on its own pass "
            "(a surface needs several passes side by side)"
        )
    first = np.argmax(eligible, axis=1)
    gap = float(np.median(dist[found, first[found]]))
    return Density(track, max(gap, track))


@dataclass(frozen=True)
class Support:
    """Where the model may answer without extrapolating.

    A plane point is in the support when a demonstration point lies within ``radius`` of it
    and either one lies within ``edge_radius`` or the point is *enclosed*: some demonstration
    point within twice the radius lies on the far side, more than ``enclose_deg`` away from the
    direction of the nearest one. Between two passes the far pass encloses the point and the
    full radius applies; beyond the outermost pass or past the ends of the passes nothing does,
    the fit would extrapolate, and only a narrow rim of ``edge_radius`` is allowed.

    Attributes
    ----------
    uv : ndarray, shape (N, 2)
        Demonstration points in the plane (thinned, see :meth:`build`).
    radius : float
        Metres.
    edge_radius : float, optional
        Metres (<= radius); ``radius`` when omitted (no edge rule).
    enclose_deg : float
        Angle from the direction of the nearest point beyond which a point counts as the far
        side, degrees.
    max_neighbours : int
        Neighbours examined for the enclosure.
    """

    uv: Array
    radius: float
    edge_radius: float | None = None
    enclose_deg: float = 135.0
    max_neighbours: int = 256
    _tree: cKDTree = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        x = np.asarray(self.uv, float)
        if x.ndim != 2 or x.shape[1] != 2 or len(x) == 0 or not np.all(np.isfinite(x)):
            raise ValueError(f"Support: need finite uv of shape (N, 2), got {x.shape}")
        if not (np.isfinite(self.radius) and self.radius > 0):
            raise ValueError(f"Support: radius must be positive, got {self.radius}")
        edge = self.radius if self.edge_radius is None else float(self.edge_radius)
        if not (np.isfinite(edge) and 0 < edge <= self.radius):
            raise ValueError(f"Support: edge radius must be in (0, radius], got {edge}")
        if not 90.0 <= self.enclose_deg <= 180.0:
            raise ValueError(f"Support: enclose_deg must be in [90, 180], got {self.enclose_deg}")
        object.__setattr__(self, "uv", x)
        object.__setattr__(self, "edge_radius", edge)
        object.__setattr__(self, "_tree", cKDTree(x))

    @classmethod
    def build(cls, uv: ArrayLike, radius: float, edge_radius: float | None = None, thin: float | None = None) -> "Support":
        """A support from all demonstration points uv (N, 2), thinned to one point per cell of
        ``thin`` metres (radius / 6 when omitted) so the enclosure test sees every side at any
        sampling rate."""
        x = np.asarray(uv, float)
        c = radius / 6.0 if thin is None else thin
        if c > 0 and len(x):
            cell = np.floor((x - x.min(axis=0)) / c).astype(np.int64)
            _, keep = np.unique(cell, axis=0, return_index=True)
            x = x[np.sort(keep)]
        return cls(x, float(radius), edge_radius)

    def enclosed(self, uv: ArrayLike) -> Array:
        """Whether demonstration points lie on the far side of each uv (Q, 2), (Q,) bool."""
        x = np.atleast_2d(np.asarray(uv, float))
        k = min(self.max_neighbours, len(self.uv))
        dist, idx = self._tree.query(x, k=k, distance_upper_bound=2.0 * self.radius)
        dist, idx = dist.reshape(len(x), k), idx.reshape(len(x), k)
        found = np.isfinite(dist)
        off = self.uv[np.where(found, idx, 0)] - x[:, None, :]
        norm = np.maximum(np.linalg.norm(off, axis=-1), 1e-12)
        nearest = off[:, 0, :] / norm[:, :1]
        cosang = np.einsum("qkd,qd->qk", off, nearest) / norm
        return np.any(found & (cosang < np.cos(np.radians(self.enclose_deg))), axis=1)

    def check(self, uv: ArrayLike) -> tuple[Array, Array, Array]:
        """(inside (Q,) bool, distance (Q,) m, beyond_edge (Q,) bool) for uv (Q, 2)."""
        x = np.atleast_2d(np.asarray(uv, float))
        d = self.distance(x)
        inside = d <= self.radius
        beyond = np.zeros(len(x), dtype=bool)
        assert self.edge_radius is not None
        if self.edge_radius < self.radius:
            # Only points in the rim between the two radii need the enclosure test.
            rim = inside & (d > self.edge_radius)
            if np.any(rim):
                beyond[rim] = ~self.enclosed(x[rim])
            inside &= ~beyond
        return inside, d, beyond

    def distance(self, uv: ArrayLike) -> Array:
        """Plane distance (Q,) from uv (Q, 2) to the nearest demonstration point, metres."""
        return self._tree.query(np.atleast_2d(np.asarray(uv, float)))[0]

    def contains(self, uv: ArrayLike) -> Array:
        """Whether each uv (Q, 2) is in the support, (Q,) bool."""
        return self.check(uv)[0]

    def area(self, cell: float | None = None) -> float:
        """Area of the support, square metres, counted on a grid of ``cell``."""
        c = self.radius / 4.0 if cell is None else cell
        lo = self.uv.min(axis=0) - self.radius
        hi = self.uv.max(axis=0) + self.radius
        # Cap the probe count: coarsen the cell on huge regions.
        c = max(c, float(np.sqrt(np.prod(hi - lo) / 40_000)))
        gu = np.arange(lo[0], hi[0], c) + 0.5 * c
        gv = np.arange(lo[1], hi[1], c) + 0.5 * c
        probes = np.stack(np.meshgrid(gu, gv, indexing="ij"), axis=-1).reshape(-1, 2)
        return float(np.count_nonzero(self.contains(probes)) * c * c)


# ----------------------------------------------------------------------------------------------
# The model
# ----------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SurfaceModel:
    """An encoded free-form surface: shape, force and tool orientation over a projection plane.

    Attributes
    ----------
    frame : ProjectionFrame
    surface : KernelField
        Height h = S(u, v) above the plane, metres.
    force : KernelField
        Normal force f(u, v), newtons.
    orientation : OrientationField
    support : Support
    info : dict
        Parameters and fit statistics (JSON-ready).
    """

    frame: ProjectionFrame
    surface: KernelField
    force: KernelField
    orientation: OrientationField
    support: Support
    info: dict[str, Any]

    def mean_force(self) -> float:
        """The encoded force averaged over the demonstration points of the support, N: the one
        constant force a grind without the force field would press with (the baseline)."""
        return float(np.mean(self.force(self.support.uv)))

    # -- geometry ------------------------------------------------------------------------------
    def project(self, points: ArrayLike) -> tuple[Array, Array]:
        """World points (Q, 3) -> plane parameters uv (Q, 2) and offset above the encoded
        surface along the plane normal (Q,), metres (positive = on the tool's side)."""
        uv, h = self.frame.to_uvh(np.atleast_2d(np.asarray(points, float)))
        return uv, h - self.surface(uv)

    def lift(self, uv: ArrayLike) -> tuple[Array, Array]:
        """Surface points (Q, 3) and outward unit normals (Q, 3) at uv (Q, 2) (no support check)."""
        x = np.atleast_2d(np.asarray(uv, float))
        h, grad = self.surface.value_and_gradient(x)
        return self.frame.to_world(x, h), self.frame.normal_to_world(grad[:, 0], grad[:, 1])

    def check_support(self, uv: ArrayLike, what: str = "query", shown: ArrayLike | None = None) -> None:
        """Raise ValueError naming ``what`` if any uv (Q, 2) lies outside the support.

        ``shown`` (Q, 3), if given, are the world points named in the message (e.g. the
        user's own start point); otherwise the encoded surface point (or the plane point where
        the surface is undefined) is named.
        """
        x = np.atleast_2d(np.asarray(uv, float))
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{what}: NaN or inf in the coordinates")
        inside, d, beyond = self.support.check(x)
        if not np.all(inside):
            bad = np.flatnonzero(~inside)
            k = int(bad[np.argmax(d[bad])])
            if shown is not None:
                p = np.atleast_2d(np.asarray(shown, float))[k]
            else:
                h = self.surface(x[k:k + 1])[0]
                p = self.frame.to_world(x[k], h if np.isfinite(h) else 0.0)
            if beyond[k]:
                why = (f"beyond the edge of the demonstrated region: {1000 * d[k]:.1f} mm past the outermost "
                       f"demonstration points (at most {1000 * self.support.edge_radius:.1f} mm outwards)")
            else:
                why = (f"outside the demonstrated region: {1000 * d[k]:.1f} mm from the nearest demonstration "
                       f"point (support radius {1000 * self.support.radius:.1f} mm)")
            raise ValueError(f"{what} at ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m is {why}")

    def query(self, uv: ArrayLike, check: bool = True) -> tuple[Array, Array, Array, Array]:
        """Position, orientation, force and normal at plane parameters.

        Parameters
        ----------
        uv : array_like, shape (Q, 2)
        check : bool
            Refuse queries outside the support (ValueError).

        Returns
        -------
        positions : ndarray, shape (Q, 3)
            On the encoded surface, metres.
        orientations : ndarray, shape (Q, 4)
            Tool orientation (w, x, y, z).
        forces : ndarray, shape (Q,)
            Newtons.
        normals : ndarray, shape (Q, 3)
            Outward unit normals of the encoded surface.
        """
        x = np.atleast_2d(np.asarray(uv, float))
        if check:
            self.check_support(x)
        pts, nrm = self.lift(x)
        frames = surface_frames(self.frame, nrm) if self.orientation.method == "relative" else None
        q = self.orientation.evaluate(pts, frames)
        return pts, q, self.force(x), nrm

    # -- persistence ---------------------------------------------------------------------------
    def to_state(self) -> tuple[dict[str, Any], dict[str, Array]]:
        """JSON-ready parameters and named arrays that :meth:`from_state` rebuilds the model from."""
        meta = {
            "frame": self.frame.to_dict(),
            "surface": self.surface.to_dict(),
            "force": self.force.to_dict(),
            "orientation": {"method": self.orientation.method, "radius": self.orientation.radius,
                            "max_neighbours": self.orientation.max_neighbours},
            "support": {"radius": self.support.radius, "edge_radius": self.support.edge_radius,
                        "enclose_deg": self.support.enclose_deg},
            "info": self.info,
        }
        arrays = {
            "surface_weights": self.surface.weights,
            "force_weights": self.force.weights,
            "orientation_points": self.orientation.points,
            "orientation_q": self.orientation.q,
            "support_uv": self.support.uv,
        }
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict[str, Any], arrays: dict[str, Array]) -> "SurfaceModel":
        """Rebuild a model; raises ValueError naming what is missing or inconsistent."""
        try:
            o = meta["orientation"]
            return cls(
                ProjectionFrame.from_dict(meta["frame"]),
                KernelField.from_dict(meta["surface"], arrays["surface_weights"]),
                KernelField.from_dict(meta["force"], arrays["force_weights"]),
                OrientationField(str(o["method"]), arrays["orientation_points"], arrays["orientation_q"],
                                 float(o["radius"]), int(o["max_neighbours"])),
                Support(arrays["support_uv"], float(meta["support"]["radius"]),
                        meta["support"].get("edge_radius"), float(meta["support"].get("enclose_deg", 135.0))),
                dict(meta.get("info", {})),
            )
        except KeyError as exc:
            raise ValueError(f"surface model: missing entry {exc}") from None
        except TypeError as exc:
            raise ValueError(f"surface model: malformed entry ({exc})") from None


def choose_frame(kind: str, points: Array, outward: Array) -> ProjectionFrame:
    """The projection frame of ``kind`` (one of :data:`FRAME_KINDS`) for points (N, 3) with
    outward normals (N, 3), checked to be a height field (ValueError otherwise).

    ``auto`` tries the PCA plane, then the plane normal to the mean tool axis, then XOY, and
    takes the first that passes the height-field check.
    """
    if kind not in FRAME_KINDS:
        raise ValueError(f"unknown projection frame {kind!r}; choose one of {', '.join(FRAME_KINDS)}")
    mean_out = outward.mean(axis=0)
    makers = {
        "pca": lambda: frame_pca(points, outward_hint=mean_out),
        "mean_normal": lambda: frame_from_normal(points, mean_out, "mean_normal"),
        "xoy": lambda: frame_xoy(points),
    }
    order = ["pca", "mean_normal", "xoy"] if kind == "auto" else [kind]
    errors = []
    for name in order:
        try:
            fr = makers[name]()
            check_height_field(fr, points, outward)
            return fr
        except ValueError as exc:
            errors.append(str(exc))
    raise ValueError("; ".join(errors) if len(errors) == 1 else "no projection plane works: " + " | ".join(errors))


def pressing_mask(f: ArrayLike, pass_id: ArrayLike, level: float = 0.9) -> NDArray[np.bool_]:
    """Which points of each pass lie between the end of its press-on ramp and the start of its
    release: from the first point whose force reaches ``level`` times the force the pass goes
    on with (the median of its second twelfth) to the last point above ``level`` times the force
    it ended with (the median of its second-last twelfth).

    The touch-down and release are how the craftsman starts and ends a pass, not the force he
    grinds with; a force field fitted through them falls off at every pass end (by 3-7 N on
    the coated part), where a planned grind that starts near the edge of the support would then
    press too lightly. The ramps take a few millimetres of a pass many centimetres long.

    Parameters
    ----------
    f : array_like, shape (N,)
        Normal force, N.
    pass_id : array_like of int, shape (N,)
        Pass of each point; the points of a pass in path order, about evenly spaced.
    level : float
        In (0, 1].

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    f = np.asarray(f, float)
    pass_id = np.asarray(pass_id)
    keep = np.zeros(len(f), bool)
    for k in np.unique(pass_id):
        idx = np.flatnonzero(pass_id == k)
        n = len(idx)
        if n < 24:
            keep[idx] = True
            continue
        fk = f[idx]
        start = np.median(fk[n // 12: n // 6])
        end = np.median(fk[n - n // 6: n - n // 12])
        first = int(np.argmax(fk >= level * start))
        last = n - 1 - int(np.argmax(fk[::-1] >= level * end))
        if fk[first] < level * start or last < first:
            keep[idx] = True
            continue
        keep[idx[first:last + 1]] = True
    return keep


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if len(x) else 0.0


def encode(
    demos: Sequence[Demonstration],
    surface_method: str = DEFAULT_SURFACE_METHOD,
    force_method: str = DEFAULT_FORCE_METHOD,
    orientation_method: str = DEFAULT_ORIENTATION_METHOD,
    frame: str = "auto",
    spacing: float | None = None,
    width_factor: float = 1.0,
    smoothing: float | None = None,
    force_smoothing: float | None = None,
    support_radius: float | None = None,
    orientation_radius: float | None = None,
    edge_radius: float | None = None,
    max_neighbours: int = 96,
    orientation_thin: float | None = None,
    pool_spacing: float = 0.0005,
    merge_repeats: bool = True,
    repeat_tol: float = 0.006,
    trim_force_ramps: bool = True,
) -> SurfaceModel:
    """Encode several demonstrations of a free-form part into a :class:`SurfaceModel`.

    Parameters
    ----------
    demos : sequence of Demonstration
        Passes over the part (tool tip on the surface, z_tool into the part).
    surface_method, force_method : {"ridge", "lwr"}
        Fit of S(u, v) and f(u, v): regularized least squares (default) or the paper's LWR.
    orientation_method : {"relative", "mean"}
        Orientation field: relative to the encoded surface frame (default) or the paper's
        distance-weighted intrinsic mean of the raw orientations.
    frame : {"auto", "pca", "xoy", "mean_normal"}
        Projection plane (see :func:`choose_frame`).
    spacing : float, optional
        Kernel spacing of both fields, metres. Automatic when omitted: the gap between passes
        / 4.25 (a kernel midway between passes still sees data), at least 3 along-path spacings.
    width_factor : float
        Kernel width / spacing.
    smoothing, force_smoothing : float, optional
        Ridge smoothing lengths (metres) of the surface and the force field; 0.6 x the
        kernel spacing when omitted.
    support_radius : float, optional
        Metres; 0.8 x the gap between passes when omitted (points midway between two passes
        are in, with room for a few millimetres of wobble).
    edge_radius : float, optional
        How far beyond the outermost demonstration points (where the neighbourhood is
        one-sided) a query may lie, metres; 0.3 x the gap between passes when omitted (the
        fit extrapolates there). See :class:`Support`.
    orientation_radius : float, optional
        The radius d of eqs. 5-7, metres: the support radius for "mean", twice the gap
        between passes for "relative" (the residual varies slowly) when omitted.
    max_neighbours : int
        K of eqs. 5-7.
    orientation_thin : float, optional
        Cell size (metres) for thinning the orientation samples before the field is built
        (:meth:`OrientationField.build`); 0 for "mean" (the paper uses every sample) and a
        sixth of the radius for "relative" when omitted.
    pool_spacing, merge_repeats, repeat_tol
        See :func:`pool_demonstrations`.
    trim_force_ramps : bool
        Fit the force field without each pass's press-on and release ramps
        (:func:`pressing_mask`); the surface and orientation use every point.

    Returns
    -------
    SurfaceModel

    Notes
    -----
    The orientation fields average neighbouring passes, so they assume the tool's turn about
    its own axis is consistent across the raster (a one-way raster, or back-and-forth passes
    without turning the tool by 180 degrees).

    Raises
    ------
    ValueError
        On unknown methods, NaN input, data that are not a height field, data that cover no
        area, or bad parameters; the message says which.
    """
    if surface_method not in FIT_METHODS or force_method not in FIT_METHODS:
        raise ValueError(f"unknown fit method {surface_method!r}/{force_method!r}; choose from {', '.join(FIT_METHODS)}")
    if orientation_method not in ORIENTATION_METHODS:
        raise ValueError(f"unknown orientation method {orientation_method!r}; choose from {', '.join(ORIENTATION_METHODS)}")
    for name, val in (("spacing", spacing), ("smoothing", smoothing), ("force_smoothing", force_smoothing),
                      ("support_radius", support_radius), ("orientation_radius", orientation_radius),
                      ("edge_radius", edge_radius)):
        if val is not None and not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be a positive number of metres, got {val}")
    pts = pool_demonstrations(demos, spacing=pool_spacing, merge_repeats=merge_repeats, repeat_tol=repeat_tol)
    outward = -quat.rotate(pts.q, np.array([0.0, 0.0, 1.0]))
    fr = choose_frame(frame, pts.p, outward)
    uv, h = fr.to_uvh(pts.p)
    dens = estimate_density(uv, pts.pass_id, path_positions(pts.p, pts.pass_id))

    # Kernel spacing: fine enough to follow a crease along the passes, coarse enough that the
    # sensor noise does not reach the normals, and a kernel midway between two passes still has
    # data within its cutoff (2.1 widths away at gap / 4.25). Chosen by the surface experiment.
    k_step = spacing if spacing is not None else max(dens.gap / 4.25, 3.0 * dens.track)
    s_len = smoothing if smoothing is not None else 0.6 * k_step
    f_len = force_smoothing if force_smoothing is not None else 0.6 * k_step
    r_support = support_radius if support_radius is not None else 0.8 * dens.gap
    # Kernels out to the support radius and two cells beyond: a normalized kernel sum flattens
    # where its window is cut off, so every query in the support needs a (nearly) full window.
    grid = make_grid(uv, k_step, width_factor, margin=float(np.ceil(r_support / k_step)) + 2.0)
    design = prepare_design(grid, uv)
    surf = fit_field(surface_method, grid, uv, h, s_len, design)
    if trim_force_ramps:
        pressing = pressing_mask(pts.f, pts.pass_id)
        frc = fit_field(force_method, grid, uv[pressing], pts.f[pressing], f_len, prepare_design(grid, uv[pressing]))
    else:
        pressing = np.ones(len(pts), bool)
        frc = fit_field(force_method, grid, uv, pts.f, f_len, design)

    if orientation_radius is not None:
        r_orient = orientation_radius
    else:
        r_orient = r_support if orientation_method == "mean" else 2.0 * dens.gap
    # Neighbours are searched in 3-D: a point in the (plane) support must find one.
    r_orient = max(r_orient, 1.05 * r_support)

    h_fit, grad = surf.value_and_gradient(uv)
    normals = fr.normal_to_world(grad[:, 0], grad[:, 1])
    frames = surface_frames(fr, normals) if orientation_method == "relative" else None
    if orientation_thin is None:
        # The paper's mean uses every sample; the relative residual is smooth, so a wide radius
        # over thinned samples averages more passes at the same cost.
        orientation_thin = 0.0 if orientation_method == "mean" else r_orient / 6.0
    ori = OrientationField.build(orientation_method, pts.p, pts.q, r_orient, max_neighbours, frames, orientation_thin)
    r_edge = min(edge_radius if edge_radius is not None else 0.3 * dens.gap, r_support)
    sup = Support.build(uv, r_support, r_edge)

    resid_h = h_fit - h
    resid_f = frc(uv[pressing]) - pts.f[pressing]
    tilt = np.degrees(np.arccos(np.clip(np.sum(normals * outward, axis=1), -1.0, 1.0)))
    info = {
        "points": int(len(pts)),
        "force_points": int(pressing.sum()),
        "passes": int(pts.pass_id.max() + 1),
        "demonstrations": int(len(demos)),
        "methods": {"surface": surface_method, "force": force_method, "orientation": orientation_method},
        "frame_kind": fr.kind,
        "density": {"track_m": dens.track, "gap_m": dens.gap},
        "kernels": {"shape": list(grid.shape), "spacing_m": k_step, "width_m": float(grid.width[0]),
                    "surface_smoothing_m": s_len if surface_method == "ridge" else 0.0,
                    "force_smoothing_m": f_len if force_method == "ridge" else 0.0},
        "support_radius_m": r_support,
        "edge_radius_m": r_edge,
        "orientation_radius_m": r_orient,
        "support_area_m2": sup.area(),
        "residuals": {
            "height_rms_m": _rms(resid_h), "height_max_m": float(np.max(np.abs(resid_h))),
            "force_rms_n": _rms(resid_f), "force_max_n": float(np.max(np.abs(resid_f))),
            "tool_axis_vs_fitted_normal_rms_deg": _rms(tilt),
        },
    }
    return SurfaceModel(fr, surf, frc, ori, sup, info)
