"""What grinds take off a coated part: Preston's law (core/removal.py) run on executed grinds
or on planned references, written as ``removal.json`` and PNG maps.

Sources of tool samples (:class:`ToolSamples`), all ground into one :class:`HeightMap` in the
order given:

- an execution bag's ground truth (:func:`read_ground_truth`): ``sim/tool_pose`` (the TCP in
  the world, from the simulator) and ``ft_sensor/wrench`` (the environment on the tool, tool
  frame: the normal force is ``-force.z``), on the wrench's 1 kHz samples with the pose
  interpolated between its 125 Hz samples;
- an execution bag's set-points (:func:`read_setpoints`): ``grind/desired_pose`` and
  ``grind/desired_wrench`` as if the robot had tracked them perfectly;
- a planned reference (:func:`planned_samples`): a CSV from ``geo-dmp plan`` (or any
  :class:`Demonstration`) as if tracked perfectly.

Times are the messages' header stamps when every stamp of both topics is set and none goes
backwards (the simulator stamps both with its own time: in lockstep the simulated time, paced
the simulated time re-anchored to the wall clock), else the receive times. An interval of more
than :data:`BAG_MAX_GAP` between two samples of a bag is skipped (a hole in the recording, or
the bridge re-anchoring its stamps after falling behind).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..core import quaternion as quat
from ..core.demonstration import Demonstration, sorted_unique, stamps_usable
from ..core.parts import get_freeform_part
from ..core.removal import (DEFAULT_CELL, DEFAULT_CONTACT_N, GONE_TOL, KP_DEFAULT, HeightMap, RemovalRun,
                            ToolFootprint, get_footprint, preston_removal)
from ..core.resample import interp_rows
from ..io.bag_reader import BagInfo, MissingTopicError, open_bag, read_columns

Array = NDArray[np.float64]

GROUND_TRUTH_TOPICS = ("sim/tool_pose", "ft_sensor/wrench")
SETPOINT_TOPICS = ("grind/desired_pose", "grind/desired_wrench")
#: Intervals longer than this between two samples of a bag are not ground, s: a recording's
#: streams run at 125 Hz and 1 kHz, and the bridge's stamps jump by 50 ms or more when it
#: re-anchors them after falling behind.
BAG_MAX_GAP = 0.04
#: The PNG maps written beside removal.json.
MAP_FILES = {"paint_before": "paint_before.png", "paint_after": "paint_after.png", "putty_depth": "putty_depth.png"}


@dataclass(frozen=True)
class ToolSamples:
    """A time series of tool samples to grind.

    Attributes
    ----------
    name : str
        Where they came from (a bag or CSV path).
    source : str
        ``"ground_truth"``, ``"setpoints"`` or ``"planned"``.
    t : ndarray, shape (N,)
        Time, s (from the series' first sample).
    p : ndarray, shape (N, 3)
        TCP position, world, m.
    axis : ndarray, shape (N, 3)
        Tool z axis (into the part), unit.
    fn : ndarray, shape (N,)
        Normal force the tool presses with, N.
    max_gap : float
        Longer intervals are skipped, s.
    """

    name: str
    source: str
    t: Array
    p: Array
    axis: Array
    fn: Array
    max_gap: float = np.inf


def _z_axes(q: Array) -> Array:
    return quat.rotate(q, np.array([0.0, 0.0, 1.0]))



def _pose_and_force(info: BagInfo, topics: tuple[str, str], force_sign: float, what: str
                    ) -> tuple[NDArray[np.int64], Array, Array, NDArray[np.int64], Array]:
    """(pose times ns, positions, quaternions wxyz, wrench times ns, normal force) of a bag."""
    try:
        for name in topics:
            info.resolve_topic(name)
    except MissingTopicError:
        have = ", ".join(sorted(info.topics)) or "none"
        missing = [n for n in topics if f"/{n}" not in info.topics]
        raise ValueError(f"{info.path}: no {what}: {' and '.join('/' + n for n in missing)} not in the bag "
                         f"(topics: {have})") from None
    for name in topics:
        if info.topics[f"/{name}"].count == 0:
            raise ValueError(f"{info.path}: no {what}: /{name} has no messages")
    data = read_columns(info, {topics[0]: ("stamp", "position", "orientation"), topics[1]: ("stamp", "force")})
    poses, wrenches = data[topics[0]], data[topics[1]]
    if stamps_usable(poses["stamp"]) and stamps_usable(wrenches["stamp"]):
        tp, tw = poses["stamp"], wrenches["stamp"]
    else:  # no usable stamps: when the recorder got the messages
        tp, tw = poses.log_time_ns, wrenches.log_time_ns
    p, q = poses["position"], poses["orientation"]
    fn = force_sign * wrenches["force"][:, 2]
    return tp, p, q, tw, fn



def read_ground_truth(bag: str | Path) -> ToolSamples:
    """The simulator's ground truth in an execution bag: on the wrench's samples, the force
    ``-force.z`` and the TCP pose interpolated (position linearly, axis normalised).

    Raises
    ------
    ValueError
        If the bag lacks ``sim/tool_pose`` or ``ft_sensor/wrench`` (or either is empty), or
        their times do not overlap; bag reading errors (incomplete, corrupt) as ValueError too.
    """
    info = open_bag(bag)
    tp, p, q, tw, fn = _pose_and_force(info, GROUND_TRUTH_TOPICS, -1.0, "ground truth (the simulator's tool pose and force)")
    order = np.argsort(tp, kind="stable")
    tp, p, q = tp[order], p[order], q[order]
    inside = (tw >= tp[0]) & (tw <= tp[-1])
    if np.count_nonzero(inside) < 2:
        raise ValueError(f"{info.path}: the wrench's times do not overlap the tool pose's")
    t0 = int(tw[inside][0])
    t = (tw[inside] - t0) * 1e-9
    tps = (tp - t0) * 1e-9
    axis = interp_rows(t, tps, _z_axes(q))  # (the axis does not depend on q's sign)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return ToolSamples(str(bag), "ground_truth", t, interp_rows(t, tps, p), axis, fn[inside], BAG_MAX_GAP)


def read_setpoints(bag: str | Path) -> ToolSamples:
    """An execution bag's set-points (``grind/desired_pose``, ``grind/desired_wrench``: the
    force is ``+force.z``), as if tracked perfectly: on the pose's samples, the force
    interpolated (0 outside the wrench's span).

    Raises
    ------
    ValueError
        If the bag lacks either topic (or either is empty).
    """
    info = open_bag(bag)
    tp, p, q, tw, fn = _pose_and_force(info, SETPOINT_TOPICS, 1.0, "set-points")
    keep = sorted_unique(tp)
    tp, p, q = tp[keep], p[keep], q[keep]
    t0 = int(tp[0])
    t = (tp - t0) * 1e-9
    ow = np.argsort(tw, kind="stable")
    f = np.interp(t, (tw[ow] - t0) * 1e-9, fn[ow], left=0.0, right=0.0)
    return ToolSamples(str(bag), "setpoints", t, p, _z_axes(q), f, BAG_MAX_GAP)


def planned_samples(demo: Demonstration, name: str) -> ToolSamples:
    """A planned reference (poses and force), as if tracked perfectly."""
    return ToolSamples(name, "planned", demo.t - demo.t[0], demo.p, _z_axes(demo.q), demo.fn)


# ----------------------------------------------------------------------------------------------
# Running the model and summarising
# ----------------------------------------------------------------------------------------------
def grind_all(samples: Sequence[ToolSamples], hmap: HeightMap, footprint: ToolFootprint, kp: float = KP_DEFAULT,
              contact_n: float = DEFAULT_CONTACT_N) -> list[RemovalRun]:
    """Grind every series into ``hmap`` in order (in place).

    Raises
    ------
    ValueError
        If a series never presses with ``contact_n`` or more (naming it).
    """
    runs = []
    for s in samples:
        run = preston_removal(hmap, footprint, s.t, s.p, s.axis, s.fn, kp, contact_n, s.max_gap)
        if run.contact_time <= 0:
            peak = float(np.max(s.fn)) if len(s.fn) else float("nan")
            raise ValueError(f"{s.name}: no contact: the tool never pressed with {contact_n:g} N or more "
                             f"(largest normal force {peak:.2f} N)")
        runs.append(run)
    return runs


def _frac(mask: Array, area: Array, of: Array) -> float:
    total = float(np.sum(area[of]))
    return float(np.sum(area[mask & of]) / total) if total > 0 else 0.0


def layer_stats(hmap: HeightMap) -> dict[str, dict[str, float]]:
    """Per layer (and ``part``, the substrate), over the layer's area (cells where it was
    thicker than :data:`GONE_TOL`; area-weighted):

    - ``exposed_fraction``: the layer is now the surface (everything above it gone, some of it
      left; for the part: every layer gone);
    - ``cut_fraction``: some of it ground off;
    - ``removed_fraction``: all of it ground off (not for the part);
    - ``max_depth_mm``, ``mean_depth_mm``: depth ground into it (mean over the cells cut).
    """
    depth = hmap.depth_per_layer()
    top = np.concatenate([np.zeros(hmap.shape + (1,)), np.cumsum(hmap.initial, axis=-1)], axis=-1)
    area, removed = hmap.area, hmap.removed
    out: dict[str, dict[str, float]] = {}
    for i, name in enumerate(hmap.layer_names):
        h = hmap.initial[..., i]
        present = h > GONE_TOL
        above_gone = removed >= top[..., i] - GONE_TOL
        gone = removed >= top[..., i + 1] - GONE_TOL
        cut = depth[..., i] > GONE_TOL
        d = depth[..., i][cut & present]
        out[name] = {
            "initial_min_mm": float(h.min() * 1e3), "initial_max_mm": float(h.max() * 1e3),
            "exposed_fraction": _frac(above_gone & ~gone, area, present),
            "cut_fraction": _frac(cut, area, present),
            "removed_fraction": _frac(gone, area, present),
            "max_depth_mm": float(d.max() * 1e3) if len(d) else 0.0,
            "mean_depth_mm": float(np.average(d, weights=area[cut & present]) * 1e3) if len(d) else 0.0,
        }
    everywhere = np.ones(hmap.shape, bool)
    below = depth[..., -1]
    cut = below > GONE_TOL
    out["part"] = {
        "exposed_fraction": _frac(removed >= top[..., -1] - GONE_TOL, area, everywhere),
        "cut_fraction": _frac(cut, area, everywhere),
        "max_depth_mm": float(below.max() * 1e3),
        "mean_depth_mm": float(np.average(below[cut], weights=area[cut]) * 1e3) if np.any(cut) else 0.0,
    }
    return out


def by_paint(hmap: HeightMap, min_area: float = 0.01) -> dict[str, dict[str, float]]:
    """The grind where the paint was of each thickness (initial paint rounded to 0.1 mm; classes
    with less than ``min_area`` of the part, such as a step between halves, left out), keyed by
    the thickness in mm: ``area_fraction`` of the part, ``touched_fraction`` of the class,
    ``paint_removed_fraction_of_touched``, ``max_putty_depth_mm``, ``mean_putty_depth_mm`` (over
    the cells cut into the putty)."""
    paint0 = np.round(hmap.initial[..., 0] * 1e4) / 10.0  # mm, to 0.1 mm
    depth = hmap.depth_per_layer()
    touched = hmap.removed > GONE_TOL
    gone = hmap.removed >= hmap.initial[..., 0] - GONE_TOL
    total = float(hmap.area.sum())
    out: dict[str, dict[str, float]] = {}
    for mm in np.unique(paint0):
        cls = paint0 == mm
        share = float(hmap.area[cls].sum() / total)
        if share < min_area:
            continue
        putty = depth[..., 1][cls]
        cut = putty > GONE_TOL
        out[f"{mm:.1f}"] = {
            "area_fraction": share,
            "touched_fraction": _frac(touched, hmap.area, cls),
            "paint_removed_fraction_of_touched": _frac(gone, hmap.area, cls & touched),
            "max_putty_depth_mm": float(putty.max() * 1e3),
            "mean_putty_depth_mm": float(np.average(putty[cut], weights=hmap.area[cls][cut]) * 1e3) if np.any(cut) else 0.0,
        }
    return out


def summarize(hmap: HeightMap, runs: Sequence[RemovalRun], samples: Sequence[ToolSamples], footprint: ToolFootprint,
              kp: float, contact_n: float) -> dict[str, Any]:
    """The content of ``removal.json`` (see docs/removal.md)."""
    layers = layer_stats(hmap)
    touched = hmap.removed > GONE_TOL
    paint_gone = hmap.removed >= hmap.initial[..., 0] - GONE_TOL
    return {
        "part": hmap.part.name,
        "coating": hmap.part.coating.spec if hmap.part.coating else None,
        "sources": sorted({s.source for s in samples}),
        "inputs": [{"name": s.name, "source": s.source, "samples": r.samples, "contact_s": r.contact_time,
                    "impulse_ns": r.impulse, "removed_mm3": r.volume * 1e9, "beyond_map_mm3": r.lost_volume * 1e9,
                    "skipped_gaps": r.gaps} for s, r in zip(samples, runs)],
        "model": {
            "law": "Preston: dh/dt = k_p p v_rel", "kp_per_pa": kp, "tool": footprint.name,
            "distribution": footprint.distribution, "patch_radius_mm": footprint.patch_radius * 1e3,
            "patch_ref_force_n": footprint.ref_force, "patch_radius_exponent": footprint.radius_exponent,
            "rpm": footprint.rpm, "speed_radius_mm": footprint.speed_radius * 1e3, "v_rel_m_s": footprint.speed,
            "contact_n": contact_n, "cell_mm": hmap.cell * 1e3,
        },
        "map": {"nx": hmap.shape[1], "ny": hmap.shape[0], "area_cm2": float(hmap.area.sum() * 1e4),
                "extent_local_mm": [v * 1e3 for v in hmap.extent]},
        "removed_mm3": hmap.removed_volume() * 1e9,
        "touched_fraction": _frac(touched, hmap.area, np.ones(hmap.shape, bool)),
        "layers": layers,
        "paint_removed_fraction": layers["paint"]["removed_fraction"],
        "paint_removed_fraction_of_touched": _frac(paint_gone, hmap.area, touched),
        "putty_exposed_fraction": layers["putty"]["exposed_fraction"],
        "max_putty_depth_mm": layers["putty"]["max_depth_mm"],
        "max_part_depth_mm": layers["part"]["max_depth_mm"],
        "by_paint_mm": by_paint(hmap),
    }


def support_region(hmap: HeightMap, model: Any, reach: float, within: NDArray[np.bool_] | None = None
                   ) -> NDArray[np.bool_]:
    """The demonstrated area on ``hmap``: cells whose surface point lies in an encoded model's
    support (a :class:`~geo_dmp_ros.core.surface_model.SurfaceModel` of the same part) and within
    ``reach`` (m; the tool's patch radius: where the craftsman's tool touched) of a
    demonstration point, and in ``within`` (cells, e.g. :func:`box_region`) if given. Where a
    coverage is asked to take the paint off. Shape (ny, nx)."""
    from scipy.spatial import cKDTree

    xc, yc, _ = hmap.part.center
    xx, yy = np.meshgrid(xc + hmap.x, yc + hmap.y)
    pts = hmap.part.point(xx.ravel(), yy.ravel())
    uv, _ = model.frame.to_uvh(pts)
    # In metres: the plane coordinates are scaled per axis (ProjectionFrame.scale). The cheap
    # distance test first; the support's own (enclosure) test only on the cells it leaves.
    near = cKDTree(model.support.uv / model.frame.scale).query(uv / model.frame.scale, distance_upper_bound=reach)[0] <= reach
    if within is not None:
        near &= within.ravel()
    region = np.zeros(len(uv), bool)
    region[near] = model.support.contains(uv[near])
    return region.reshape(hmap.shape)


def box_region(hmap: HeightMap, x0: float, y0: float, x1: float, y1: float) -> NDArray[np.bool_]:
    """The cells of ``hmap`` inside the world rectangle [x0, x1] x [y0, y1] (m), shape (ny, nx)."""
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"box ({x0}, {y0}) - ({x1}, {y1}): need x0 < x1 and y0 < y1")
    xc, yc, _ = hmap.part.center
    xx, yy = np.meshgrid(xc + hmap.x, yc + hmap.y)
    return (xx >= x0) & (xx <= x1) & (yy >= y0) & (yy <= y1)


def region_stats(hmap: HeightMap, region: NDArray[np.bool_]) -> dict[str, float]:
    """What the grind left inside ``region`` (cells, shape (ny, nx)), area-weighted:
    ``area_cm2``, ``paint_removed_fraction`` (all paint gone), ``putty_exposed_fraction``,
    ``putty_worn_through_fraction`` (the part shows), ``max_putty_depth_mm``, and per paint
    thickness (mm, to 0.1) the fraction of its area with paint removed."""
    if not region.any():
        raise ValueError("the region holds no cell of the map (is the model of this part?)")
    depth = hmap.depth_per_layer()
    paint, putty = hmap.initial[..., 0], hmap.initial[..., 1]
    paint_gone = hmap.removed >= paint - GONE_TOL
    putty_gone = hmap.removed >= paint + putty - GONE_TOL
    paint0 = np.round(paint * 1e4) / 10.0
    by = {f"{mm:.1f}": _frac(paint_gone, hmap.area, region & (paint0 == mm))
          for mm in np.unique(paint0[region]) if hmap.area[region & (paint0 == mm)].sum() > 0.01 * hmap.area[region].sum()}
    return {
        "area_cm2": float(hmap.area[region].sum() * 1e4),
        "paint_removed_fraction": _frac(paint_gone, hmap.area, region),
        "putty_exposed_fraction": _frac(paint_gone & ~putty_gone, hmap.area, region),
        "putty_worn_through_fraction": _frac(putty_gone, hmap.area, region),
        "max_putty_depth_mm": float(depth[..., 1][region].max() * 1e3),
        "paint_removed_fraction_by_paint_mm": by,
    }


#: Top of the colour scale of the paint-left map, mm.
PAINT_LEFT_SCALE_MM = 0.5


def write_maps(out_dir: Path, hmap: HeightMap, runs: Sequence[RemovalRun]) -> dict[str, str]:
    """PNG maps of the paint before and after and of the depth ground into the putty; the
    contact path over the after-maps. Returns {map: file name}."""
    from .plotting import pyplot

    plt = pyplot()

    ext = [v * 1e3 for v in hmap.extent]
    paint0 = hmap.initial[..., 0] * 1e3
    putty0 = float(hmap.initial[..., 1].max() * 1e3)
    depth = hmap.depth_per_layer()
    maps = {
        "paint_before": (paint0, "paint before, mm", "viridis", 0.0, max(float(paint0.max()), 1e-3)),
        # Scaled to PAINT_LEFT_SCALE_MM: a thin residue (what a too-light grind leaves) shows
        # instead of passing for bare putty on the full thickness's scale.
        "paint_after": (hmap.remaining()[..., 0] * 1e3, f"paint left, mm ({PAINT_LEFT_SCALE_MM:g} and more: yellow)",
                        "viridis", 0.0, PAINT_LEFT_SCALE_MM),
        "putty_depth": (depth[..., 1] * 1e3, "depth into the putty, mm", "magma", 0.0, max(putty0, 1e-3)),
    }
    written = {}
    for key, (img, label, cmap, lo, hi) in maps.items():
        fig, ax = plt.subplots(figsize=(6.0, 5.0))
        im = ax.imshow(img, origin="lower", extent=ext, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
        fig.colorbar(im, ax=ax, label=label)
        if key != "paint_before":
            for run in runs:
                if len(run.path):
                    # Break the line where the tool left the part and touched down elsewhere.
                    jump = np.flatnonzero(np.linalg.norm(np.diff(run.path, axis=0), axis=1) > 4 * hmap.cell) + 1
                    path = np.insert(run.path, jump, np.nan, axis=0)
                    ax.plot(path[:, 0] * 1e3, path[:, 1] * 1e3, lw=0.3, color="w", alpha=0.6)
        if key == "putty_depth" and np.any(depth[..., 2] > GONE_TOL):
            ax.contour(depth[..., 2] > GONE_TOL, levels=[0.5], extent=ext, colors="c", linewidths=0.8)
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.set_xlabel("local x, mm")
        ax.set_ylabel("local y, mm")
        ax.set_title(f"{hmap.part.name}: {label}" + (" (cyan: through to the part)" if key == "putty_depth" else ""),
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(out_dir / MAP_FILES[key], dpi=110)
        plt.close(fig)
        written[key] = MAP_FILES[key]
    return written


def removal_map(part: str, cell: float = DEFAULT_CELL) -> HeightMap:
    """A fresh height map of the built-in part ``part``.

    Raises
    ------
    ValueError
        On an unknown part, a part without layers, or a bad cell size.
    """
    return HeightMap.from_part(get_freeform_part(part), cell)


def removal_report(samples: Sequence[ToolSamples], hmap: HeightMap, out_dir: str | Path, kp: float = KP_DEFAULT,
                   tool: str = "disc", contact_n: float = DEFAULT_CONTACT_N,
                   region: NDArray[np.bool_] | None = None) -> dict[str, Any]:
    """Grind ``samples`` into ``hmap`` (in place); write ``removal.json`` and the PNG maps into
    ``out_dir``; return the JSON's content. With ``region`` (:func:`support_region`), the JSON
    also has ``region``: :func:`region_stats` over it.

    Raises
    ------
    ValueError
        On an unknown tool, no samples, a series without contact, or a ``kp`` not > 0.
    """
    if not (np.isfinite(kp) and kp > 0):
        raise ValueError(f"kp must be > 0 1/Pa, got {kp}")
    if not samples:
        raise ValueError("no tool samples to grind")
    footprint = get_footprint(tool)
    runs = grind_all(samples, hmap, footprint, kp, contact_n)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    result = summarize(hmap, runs, samples, footprint, kp, contact_n)
    if region is not None:
        result["region"] = region_stats(hmap, region)
    result["maps"] = write_maps(out, hmap, runs)
    (out / "removal.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


__all__ = ["BAG_MAX_GAP", "GROUND_TRUTH_TOPICS", "MAP_FILES", "SETPOINT_TOPICS", "ToolSamples", "by_paint", "grind_all", "layer_stats",
           "planned_samples", "read_ground_truth", "read_setpoints", "box_region", "region_stats", "removal_map", "removal_report", "summarize", "support_region", "write_maps"]
