"""Coverage of the demonstrated area: parallel passes at a step-over that tile the support.

:func:`plan_coverage` lays a boustrophedon raster (:func:`geo_dmp_ros.core.surface_planner.raster_lines`)
over the support of an encoded surface, either the whole support or a rectangle with one edge
from ``start`` to ``goal`` and a ``width`` across; every pass is a normal plan
(:func:`geo_dmp_ros.core.surface_planner.plan_pass`). Lines that would leave the support are
trimmed to their longest stretch inside it, or refused when too little of them is left; the
result says which, and how much of the support lies within half a tool footprint of a pass.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from .removal import FOOTPRINTS
from .demonstration import Demonstration
from .surface_model import SurfaceModel
from .surface_planner import (DEFAULT_FEED, DEFAULT_MAX_OFFSET, DEFAULT_STEP, default_edge_margin, locate, plan_pass,
                              raster_lines)

Array = NDArray[np.float64]

#: Width of the strip a tool works in one pass (its contact footprint across the pass), metres.
#: Track width of each tool (m): the diameter of its contact patch at its reference force
#: (core/removal.py's footprints: disc 30 mm, pen 2 mm), what the step-over is checked against
#: and the coverage is counted with.
TOOL_FOOTPRINT_WIDTH: dict[str, float] = {name: 2.0 * fp.patch_radius for name, fp in FOOTPRINTS.items()}

#: Most probes of the grid the coverage fraction is counted on (Support.area caps the same way).
MAX_COVERAGE_PROBES = 40_000


@dataclass(frozen=True)
class CoveragePass:
    """One pass of a coverage, in execution order.

    Attributes
    ----------
    line : int
        Its raster line: ``line * step_over`` across from the first line.
    start, goal : ndarray, shape (3,)
        World points on the encoded surface, metres: a ``plan_grind`` request for this pass.
    plan : Demonstration
        The pass as :func:`plan_pass` plans it from ``start`` to ``goal``.
    trimmed : bool
        The line was cut short where it would leave the support.
    note : str
        Why it was trimmed ("" when not).
    """

    line: int
    start: Array
    goal: Array
    plan: Demonstration
    trimmed: bool = False
    note: str = ""

    @property
    def length(self) -> float:
        """Path length on the surface, metres."""
        return float(self.plan.path_length())


@dataclass(frozen=True)
class Coverage:
    """Passes that tile the support, and how well.

    Attributes
    ----------
    passes : list of CoveragePass
        In execution order (alternating direction).
    refused : list of (int, str)
        Raster lines that got no pass, with the reason.
    step_over, footprint_width : float
        Metres.
    direction : ndarray, shape (3,)
        World unit vector of the first pass's direction (in the projection plane).
    area : float
        Area of the support (within the requested rectangle, if any), m^2.
    covered_area : float
        Of that, the area within half a footprint of some pass (in the plane), m^2.
    """

    passes: list[CoveragePass]
    refused: list[tuple[int, str]]
    step_over: float
    footprint_width: float
    direction: Array
    area: float
    covered_area: float
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def fraction(self) -> float:
        """covered_area / area (0 when the area is 0)."""
        return self.covered_area / self.area if self.area > 0 else 0.0

    @property
    def trimmed(self) -> list[int]:
        """Execution indices of the passes that were trimmed."""
        return [i for i, p in enumerate(self.passes) if p.trimmed]

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (SI units)."""
        lengths = [p.length for p in self.passes]
        return {
            "passes": len(self.passes),
            "step_over_m": self.step_over,
            "footprint_width_m": self.footprint_width,
            "direction": [float(v) for v in self.direction],
            "total_length_m": float(sum(lengths)),
            "total_duration_s": float(sum(p.plan.duration for p in self.passes)),
            "coverage_fraction": self.fraction,
            "support_area_m2": self.area,
            "covered_area_m2": self.covered_area,
            "trimmed": self.trimmed,
            "refused": [{"line": k, "reason": why} for k, why in self.refused],
            "pass_list": [
                {"index": i, "line": p.line, "start": [float(v) for v in p.start], "goal": [float(v) for v in p.goal],
                 "length_m": length, "duration_s": float(p.plan.duration), "samples": len(p.plan),
                 "trimmed": p.trimmed, "note": p.note}
                for i, (p, length) in enumerate(zip(self.passes, lengths))
            ],
            **self.info,
        }


def footprint_of(tool: str, footprint_width: float | None = None) -> float:
    """The footprint width to use, metres: ``footprint_width`` if given, else the tool's
    :data:`TOOL_FOOTPRINT_WIDTH` (ValueError for an unknown tool or a non-positive width)."""
    if footprint_width is None:
        if tool not in TOOL_FOOTPRINT_WIDTH:
            raise ValueError(f"unknown tool {tool!r}: choose one of {', '.join(TOOL_FOOTPRINT_WIDTH)} "
                             f"or give the footprint width")
        return TOOL_FOOTPRINT_WIDTH[tool]
    if not (np.isfinite(footprint_width) and footprint_width > 0):
        raise ValueError(f"footprint width must be positive, got {footprint_width}")
    return float(footprint_width)


def _segment_distance(x: Array, a: Array, b: Array) -> Array:
    """Plane distance (Q,) from points x (Q, 2) to the segment a-b, metres."""
    ab = b - a
    t = np.clip(((x - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[:, None] * ab), axis=1)


def _long_axis(model: SurfaceModel) -> tuple[Array, Array]:
    """Centroid (2,) of the support points in metric plane coordinates and the direction (2,)
    along which the support is narrowest across (rotating calipers: perpendicular to the
    convex-hull edge of least width), so the passes run along it and are as few as possible.
    The sign makes the larger component positive."""
    x = model.support.uv / model.frame.scale
    c = x.mean(axis=0)
    try:
        hull = x[ConvexHull(x).vertices]
    except (QhullError, ValueError):  # collinear or too few points: the principal axis
        _, vecs = np.linalg.eigh(np.cov((x - c).T) if len(x) > 2 else np.eye(2))
        hull, edges = x, vecs[:, -1:].T
    else:
        edges = np.roll(hull, -1, axis=0) - hull
    best, d = np.inf, np.array([1.0, 0.0])
    for e in edges:
        n = float(np.linalg.norm(e))
        if n < 1e-12:
            continue
        e = e / n
        across = hull @ np.array([-e[1], e[0]])
        if across.max() - across.min() < best - 1e-9:
            best, d = across.max() - across.min(), e
    if d[np.argmax(np.abs(d))] < 0:
        d = -d
    return c, d


def plan_coverage(
    model: SurfaceModel,
    step_over: float,
    footprint_width: float | None = None,
    tool: str = "disc",
    start: ArrayLike | None = None,
    goal: ArrayLike | None = None,
    width: float | None = None,
    step: float = DEFAULT_STEP,
    feed: float = DEFAULT_FEED,
    edge_margin: float | None = None,
    min_length: float = 0.02,
    max_offset: float = DEFAULT_MAX_OFFSET,
    constant_force: float | None = None,
) -> Coverage:
    """Passes at ``step_over`` that tile the demonstrated support (or a rectangle of it).

    Parameters
    ----------
    model : SurfaceModel
    step_over : float
        Distance between neighbouring passes in the projection plane, metres; at most the
        footprint width (wider leaves strips no pass touches).
    footprint_width : float, optional
        Width the tool works in one pass, metres; :data:`TOOL_FOOTPRINT_WIDTH` [``tool``] when
        omitted.
    tool : str
        "disc" or "pen" (only for the default footprint and messages).
    start, goal : array_like, shape (3,), optional
        World points on the part (both or neither): the first pass lies on the line through
        them and runs from start towards goal. Without them the passes run along the direction
        in which the support is narrowest across (fewest passes), lines placed across from its
        centroid.
    width : float, optional
        With start and goal: cover only the rectangle with the edge start-goal and this extent
        across it, metres (positive: to the left of start->goal seen from the tool's side,
        negative: to the right). Its lines are k = 0 .. floor(|width| / step_over), each
        clipped to the start-goal span. Without it the whole support is tiled.
    step, feed, max_offset, constant_force
        As in :func:`geo_dmp_ros.core.surface_planner.plan_pass`.
    edge_margin : float, optional
        How far passes stop short of the support's edge, metres (default: a quarter of the
        support radius, as :func:`plan_raster`); not applied at the rectangle's start-goal ends.
    min_length : float
        Lines with less than this left inside the support are refused, metres.

    Returns
    -------
    Coverage

    Raises
    ------
    ValueError
        For a step-over that is not positive or exceeds the footprint, an unknown tool, start
        without goal (or width without both), start or goal off the part, an empty support (or
        a rectangle outside it), or a support too small for any pass.
    """
    if not (np.isfinite(step_over) and step_over > 0):
        raise ValueError(f"step-over must be positive, got {step_over}")
    fw = footprint_of(tool, footprint_width)
    if step_over > fw * (1 + 1e-9):
        raise ValueError(f"step-over {1000 * step_over:.2f} mm is larger than the tool footprint "
                         f"{1000 * fw:.2f} mm ({tool if footprint_width is None else 'given'}): strips between "
                         f"the passes would not be touched; use a step-over of at most {1000 * fw:.2f} mm")
    if (start is None) != (goal is None):
        raise ValueError("give both start and goal (the first pass and its direction) or neither")
    if width is not None and start is None:
        raise ValueError("width needs start and goal (one edge of the rectangle to cover)")
    if width is not None and not np.isfinite(width):
        raise ValueError(f"width must be finite, got {width}")
    scale = model.frame.scale
    span: tuple[float, float] | None = None
    offsets: range | None = None
    if start is None:
        origin_m, d = _long_axis(model)
    else:
        uv_a = locate(model, start, "start", max_offset)
        uv_b = locate(model, goal, "goal", max_offset)
        chord = (uv_b - uv_a) / scale
        if np.linalg.norm(chord) < 2 * step:
            raise ValueError("start and goal (nearly) coincide: the pass direction is undefined")
        origin_m, d = uv_a / scale, chord / np.linalg.norm(chord)
        if width is not None:
            span = (0.0, float(np.linalg.norm(chord)))
            n = int(np.floor(abs(width) / step_over + 1e-9))
            offsets = range(0, n + 1) if width >= 0 else range(0, -n - 1, -1)
    normal = np.array([-d[1], d[0]])

    # The area to cover, on a probe grid: the support (within the rectangle, if any).
    probes, cell = _area_probes(model, origin_m, d, normal, span, width, fw)
    if len(probes) == 0:
        where = "the requested rectangle" if width is not None else "the model"
        raise ValueError(f"the demonstrated support is empty in {where}: nothing to cover "
                         f"(support radius {1000 * model.support.radius:.1f} mm, "
                         f"{len(model.support.uv)} support points)")

    lines = raster_lines(model, origin_m * scale, d * scale, step_over, step=step, edge_margin=edge_margin,
                         min_length=min_length, offsets=offsets, span=span)
    passes: list[CoveragePass] = []
    refused: list[tuple[int, str]] = []
    segments: list[tuple[Array, Array]] = []
    for ln in lines:
        if ln.a is None or ln.b is None:
            # A whole-support raster reaches past the support on both sides: lines that miss
            # it are not refusals. In a rectangle every line was asked for.
            if ln.runs or width is not None:
                refused.append((ln.index, ln.reason))
            continue
        a_uv, b_uv = (ln.b, ln.a) if len(passes) % 2 else (ln.a, ln.b)
        pa, _ = model.lift(a_uv[None])
        pb, _ = model.lift(b_uv[None])
        try:
            ref = plan_pass(model, pa[0], pb[0], step=step, feed=feed, max_offset=max_offset,
                            constant_force=constant_force)
        except ValueError as exc:
            refused.append((ln.index, str(exc)))
            continue
        passes.append(CoveragePass(ln.index, pa[0], pb[0], ref, ln.trimmed, ln.reason))
        segments.append((a_uv / scale, b_uv / scale))
    if not passes:
        lengths = ((model.support.uv / scale) - origin_m) @ np.stack([d, normal], axis=1)
        ext = lengths.max(axis=0) - lengths.min(axis=0)
        raise ValueError(
            f"no coverage pass fits inside the demonstrated support (its points span {1000 * ext[0]:.1f} mm along "
            f"and {1000 * ext[1]:.1f} mm across the passes, plus the {1000 * model.support.radius:.1f} mm support "
            f"radius): every line is shorter than {1000 * min_length:.1f} mm after the edge margin"
            + (f" ({refused[0][1]})" if refused else ""))

    near = np.zeros(len(probes), dtype=bool)
    for a, b in segments:
        near |= _segment_distance(probes, a, b) <= 0.5 * fw
    area = len(probes) * cell * cell
    covered = int(np.count_nonzero(near)) * cell * cell
    direction = model.frame.axes[0] * d[0] + model.frame.axes[1] * d[1]
    info = {"tool": tool, "width_m": width, "edge_margin_m": default_edge_margin(model) if edge_margin is None
            else edge_margin, "probe_cell_m": cell}
    return Coverage(passes, refused, float(step_over), fw, direction / np.linalg.norm(direction), area, covered, info)


def _area_probes(model: SurfaceModel, origin: Array, d: Array, normal: Array, span: tuple[float, float] | None,
                 width: float | None, fw: float) -> tuple[Array, float]:
    """Metric plane points (P, 2) of a grid (cell returned, metres) inside the support and, with
    a span, inside the rectangle span x [0, width] in the (d, normal) frame at ``origin``."""
    scale = model.frame.scale
    x = model.support.uv / scale
    r = model.support.radius
    lo, hi = x.min(axis=0) - r, x.max(axis=0) + r
    if span is not None and width is not None:  # only the rectangle's bounding box
        corners = np.array([origin + s * d + c * normal for s in span for c in (0.0, float(width))])
        lo, hi = np.maximum(lo, corners.min(axis=0)), np.minimum(hi, corners.max(axis=0))
        if np.any(hi <= lo):
            return np.zeros((0, 2)), 0.0
    # A twentieth of the footprint (1.5 mm for the disc), coarser only on large regions.
    cell = max(fw / 20.0, float(np.sqrt(np.prod(hi - lo) / MAX_COVERAGE_PROBES)))
    gu = np.arange(lo[0], hi[0], cell) + 0.5 * cell
    gv = np.arange(lo[1], hi[1], cell) + 0.5 * cell
    grid = np.stack(np.meshgrid(gu, gv, indexing="ij"), axis=-1).reshape(-1, 2)
    if span is not None and width is not None:
        rel = grid - origin
        s, c = rel @ d, rel @ normal
        c_lo, c_hi = sorted((0.0, float(width)))
        keep = (s >= span[0]) & (s <= span[1]) & (c >= c_lo) & (c <= c_hi)
        grid = grid[keep]
    if len(grid):
        grid = grid[model.support.contains(grid * scale)]
    return grid, cell
