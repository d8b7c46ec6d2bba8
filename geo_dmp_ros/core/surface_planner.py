"""Grinding references between two points of an encoded surface (eq. 14), and rasters of them.

A pass from a to b is the straight segment (u, v)(t) = (1 - t)(u_a, v_a) + t (u_b, v_b) in the
projection plane, lifted to the encoded surface, resampled evenly in arc length (the lift
stretches the segment where the surface is steep), with the tool orientation and the normal
force taken from the model's fields. Time stamps follow a constant feed rate; the synchronized
skill re-times it anyway.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .demonstration import Demonstration
from .surface_model import SurfaceModel

Array = NDArray[np.float64]

DEFAULT_STEP = 0.001
DEFAULT_FEED = 0.02
DEFAULT_MAX_OFFSET = 0.02


def _point(name: str, x: ArrayLike) -> Array:
    p = np.asarray(x, dtype=float).reshape(-1)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"{name}: expected a finite point (x, y, z) in metres, got {np.asarray(x).tolist()}")
    return p


def locate(model: SurfaceModel, point: ArrayLike, what: str, max_offset: float = DEFAULT_MAX_OFFSET) -> Array:
    """Project a world point onto the encoded surface and check it lies on the part.

    Parameters
    ----------
    model : SurfaceModel
    point : array_like, shape (3,)
        World point, metres.
    what : str
        Name used in error messages ("start", "goal").
    max_offset : float
        Largest allowed distance from the encoded surface along the plane normal, metres.

    Returns
    -------
    ndarray, shape (2,)
        Plane parameters (u, v).

    Raises
    ------
    ValueError
        If the point is not finite, outside the demonstrated region, or farther than
        ``max_offset`` from the encoded surface.
    """
    p = _point(what, point)
    uv, off = model.project(p[None])
    model.check_support(uv, what, shown=p[None])
    if abs(off[0]) > max_offset:
        side = "above" if off[0] > 0 else "below"
        raise ValueError(
            f"{what} ({p[0]:.4f}, {p[1]:.4f}, {p[2]:.4f}) m is {1000 * abs(off[0]):.1f} mm {side} the encoded "
            f"surface (at most {1000 * max_offset:.1f} mm allowed): not on the part"
        )
    return uv[0]


#: The named force modes of :func:`constant_force_of` (else a number of newtons).
FORCE_MODES = ("field", "mean")


def default_edge_margin(model: SurfaceModel) -> float:
    """How far a raster's passes stop short of the support's edge by default: a quarter of the
    support radius, metres."""
    return 0.25 * model.support.radius


def constant_force_of(model: SurfaceModel, mode: str) -> float | None:
    """The constant force (N) a plan presses with for ``mode``: None for "field" (the encoded
    force field), :meth:`SurfaceModel.mean_force` for "mean" (the baseline), or a number of
    newtons given as text.

    Raises
    ------
    ValueError
        If ``mode`` is none of these, or the number is not positive.
    """
    if mode == "field":
        return None
    if mode == "mean":
        return model.mean_force()
    try:
        value = float(mode)
    except ValueError:
        raise ValueError(f"force mode {mode!r}: give {', '.join(map(repr, FORCE_MODES))} or a force in newtons") from None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"force mode {mode!r}: a constant force must be positive newtons")
    return value


def plan_pass(
    model: SurfaceModel,
    start: ArrayLike,
    goal: ArrayLike,
    step: float = DEFAULT_STEP,
    feed: float = DEFAULT_FEED,
    max_offset: float = DEFAULT_MAX_OFFSET,
    constant_force: float | None = None,
) -> Demonstration:
    """A position-orientation-force reference from ``start`` to ``goal`` over the surface.

    Parameters
    ----------
    model : SurfaceModel
    start, goal : array_like, shape (3,)
        World points on (or within ``max_offset`` of) the encoded surface, metres.
    step : float
        Arc-length spacing of the samples, metres (> 0).
    feed : float
        Feed rate, m/s (> 0): t = arc length / feed.
    max_offset : float
        See :func:`locate`.
    constant_force : float, optional
        Press with this force (N, > 0) all along instead of the encoded force field: the
        baseline that shows what the field buys (e.g. ``model.mean_force()``).

    Returns
    -------
    Demonstration
        Samples evenly spaced in arc length on the encoded surface: t (s), p (m), q, fn (N).

    Raises
    ------
    ValueError
        If start or goal is off the part, the straight path leaves the demonstrated region,
        start and goal (nearly) coincide, or a parameter is not positive.
    """
    for name, val in (("step", step), ("feed", feed), ("max_offset", max_offset)):
        if not (np.isfinite(val) and val > 0):
            raise ValueError(f"{name} must be positive, got {val}")
    if constant_force is not None and not (np.isfinite(constant_force) and constant_force > 0):
        raise ValueError(f"constant_force must be positive, got {constant_force}")
    uv_a = locate(model, start, "start", max_offset)
    uv_b = locate(model, goal, "goal", max_offset)
    chord = float(np.linalg.norm((uv_b - uv_a) / model.frame.scale))
    if chord < 2 * step:
        raise ValueError(f"start and goal are {1000 * chord:.2f} mm apart: less than two steps ({1000 * step:.2f} mm); nothing to grind")
    # A dense polyline to measure the lifted arc length, then one evaluation at the even samples.
    n_dense = int(np.ceil(chord / step)) * 2 + 1
    t_dense = np.linspace(0.0, 1.0, n_dense)
    uv_dense = uv_a + t_dense[:, None] * (uv_b - uv_a)
    model.check_support(uv_dense, "the straight path from start to goal")
    p_dense, _ = model.lift(uv_dense)
    s_dense = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p_dense, axis=0), axis=1))])
    length = float(s_dense[-1])
    n_out = max(int(np.ceil(length / step)), 2) + 1
    s_out = np.linspace(0.0, length, n_out)
    t_out = np.interp(s_out, s_dense, t_dense)
    uv = uv_a + t_out[:, None] * (uv_b - uv_a)
    p, q, f, _ = model.query(uv, check=False)
    if constant_force is not None:
        f = np.full_like(f, constant_force)
    return Demonstration.from_arrays(s_out / feed, p, quat.make_continuous(q), f)


@dataclass(frozen=True)
class RasterLine:
    """One line of a raster, clipped to the support (what :func:`raster_lines` decided).

    Attributes
    ----------
    index : int
        k: the line lies ``k * step_over`` from the first line, across the direction.
    a, b : ndarray, shape (2,), or None
        Plane parameters (u, v) of the ends of the pass on this line, in the line's direction;
        None when the line is refused.
    runs : int
        Stretches of the line (within the span) inside the support; 0 = the line misses it.
    trimmed : bool
        Part of the line inside the span was given up because the support ends there: it
        leaves the support and comes back (only the longest stretch is kept), or, with a span,
        the support ends before the span does.
    reason : str
        Why the line was refused or trimmed ("" when it was neither).
    """

    index: int
    a: Array | None
    b: Array | None
    runs: int
    trimmed: bool
    reason: str

    @property
    def refused(self) -> bool:
        return self.a is None


def raster_lines(
    model: SurfaceModel,
    origin: ArrayLike,
    direction: ArrayLike,
    step_over: float,
    step: float = DEFAULT_STEP,
    edge_margin: float | None = None,
    min_length: float = 0.02,
    offsets: range | None = None,
    span: tuple[float, float] | None = None,
) -> list[RasterLine]:
    """The lines of a raster over the support, each clipped to its longest stretch inside it.

    Parameters
    ----------
    model : SurfaceModel
    origin : array_like, shape (2,)
        Plane parameters (u, v) of a point on the first line (k = 0).
    direction : array_like, shape (2,)
        Direction of the passes in the plane (any length > 0).
    step_over : float
        Distance between neighbouring lines in the plane, metres (> 0).
    step : float
        Sample spacing of the passes, metres; the support is probed at half of it along each line
        (the resolution of :func:`plan_pass`'s check, so a clipped pass always passes it).
    edge_margin : float, optional
        How much a pass stops short of the support's edge, metres; a quarter of the support
        radius when omitted. Not applied at the ends of ``span``.
    min_length : float
        Stretches shorter than this (after the margin) are refused, metres.
    offsets : range, optional
        The line indices k; by default every line that can meet the demonstration points.
    span : (float, float), optional
        Only the part of each line between these distances from ``origin`` along the
        direction, metres; by default the whole line.

    Returns
    -------
    list of RasterLine
        One per k in increasing order (lines that miss the support too), ends in the direction
        given (no boustrophedon here).
    """
    if not (np.isfinite(step_over) and step_over > 0):
        raise ValueError(f"step_over must be positive, got {step_over}")
    scale = model.frame.scale
    d = np.asarray(direction, float) / scale
    d /= np.linalg.norm(d)
    normal = np.array([-d[1], d[0]])
    margin = default_edge_margin(model) if edge_margin is None else edge_margin
    sup_uv = model.support.uv / scale
    origin_m = np.asarray(origin, float) / scale
    along = (sup_uv - origin_m) @ d
    across = (sup_uv - origin_m) @ normal
    if offsets is None:
        offsets = range(int(np.floor(across.min() / step_over)), int(np.ceil(across.max() / step_over)) + 1)
    res = 0.5 * step
    if span is None:
        s = np.arange(along.min() - model.support.radius, along.max() + model.support.radius, res)
    else:
        s = np.arange(span[0], span[1] + 0.5 * res, res)
    trim = int(np.ceil(margin / res))
    out: list[RasterLine] = []
    for k in offsets:
        line = origin_m + k * step_over * normal + s[:, None] * d
        inside = model.support.contains(line * scale)
        if not inside.any():
            out.append(RasterLine(k, None, None, 0, False, "the line misses the demonstrated region"))
            continue
        # Longest run of consecutive inside samples, shortened by the margin at the support's edges.
        edges = np.diff(np.concatenate([[0], inside.astype(int), [0]]))
        begins, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        best = int(np.argmax(ends - begins))
        lo_cut = span is None or begins[best] > 0  # the support (not the span) ends the stretch
        hi_cut = span is None or ends[best] < len(s)
        i0 = begins[best] + (trim if lo_cut else 0)
        i1 = ends[best] - 1 - (trim if hi_cut else 0)
        why = []
        if len(begins) > 1:
            why.append(f"leaves the demonstrated region and comes back: kept the longest of {len(begins)} stretches")
        if span is not None and (lo_cut or hi_cut):
            why.append("the demonstrated region ends before the requested span")
        if (i1 - i0) * res < min_length:
            out.append(RasterLine(k, None, None, len(begins), False,
                                  f"its longest stretch inside the demonstrated region, {1000 * max(i1 - i0, 0) * res:.1f} mm "
                                  f"after the {1000 * margin:.1f} mm edge margin, is shorter than "
                                  f"{1000 * min_length:.1f} mm"))
            continue
        out.append(RasterLine(k, line[i0] * scale, line[i1] * scale, len(begins), bool(why), "; ".join(why)))
    return out


def plan_raster(
    model: SurfaceModel,
    start: ArrayLike,
    goal: ArrayLike,
    step_over: float,
    step: float = DEFAULT_STEP,
    feed: float = DEFAULT_FEED,
    edge_margin: float | None = None,
    min_length: float = 0.02,
    max_offset: float = DEFAULT_MAX_OFFSET,
) -> list[Demonstration]:
    """A raster of parallel passes covering the demonstrated region (the paper's a1-a7, b1-b6).

    The first pass runs along the line through ``start`` and ``goal``; further passes are
    parallel to it, offset by multiples of ``step_over`` on both sides in the projection plane.
    Each covers the longest stretch of its line inside the support, shortened by
    ``edge_margin`` at both ends (:func:`raster_lines`). Passes alternate direction
    (boustrophedon), ordered across the part.

    Parameters
    ----------
    model : SurfaceModel
    start, goal : array_like, shape (3,)
        Define the direction and one line of the raster (both must be on the part).
    step_over : float
        Distance between neighbouring passes in the plane, metres (> 0).
    step, feed, max_offset
        As in :func:`plan_pass`.
    edge_margin : float, optional
        How much each pass stops short of the support's edge, metres; a quarter of the support
        radius when omitted.
    min_length : float
        Stretches shorter than this are dropped, metres.

    Returns
    -------
    list of Demonstration
        The passes in execution order.
    """
    if not (np.isfinite(step_over) and step_over > 0):
        raise ValueError(f"step_over must be positive, got {step_over}")
    uv_a = locate(model, start, "start", max_offset)
    uv_b = locate(model, goal, "goal", max_offset)
    if np.linalg.norm((uv_b - uv_a) / model.frame.scale) < 2 * step:
        raise ValueError("start and goal (nearly) coincide: the raster direction is undefined")
    passes: list[Demonstration] = []
    for ln in raster_lines(model, uv_a, uv_b - uv_a, step_over, step=step, edge_margin=edge_margin,
                           min_length=min_length):
        if ln.a is None or ln.b is None:
            continue
        a_uv, b_uv = (ln.b, ln.a) if len(passes) % 2 else (ln.a, ln.b)
        pa, _ = model.lift(a_uv[None])
        pb, _ = model.lift(b_uv[None])
        passes.append(plan_pass(model, pa[0], pb[0], step=step, feed=feed, max_offset=max_offset))
    if not passes:
        raise ValueError("no raster pass fits inside the demonstrated region; reduce edge_margin or min_length")
    return passes
