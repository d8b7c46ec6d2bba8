"""The free-form surface experiment (the paper's Section IV.B, Fig. 15-17), against a design model.

For each built-in part of :mod:`geo_dmp_ros.core.parts` the simulated craftsman
(:func:`geo_dmp_ros.core.craftsman.raster_demonstrations`, style
:data:`~geo_dmp_ros.core.craftsman.SURFACE_EXPERIMENT_STYLE`) grinds a raster of passes (one-way,
along +x, stepping over in y like a real raster; each line demonstrated ``repeats`` times) with
human-like imperfections: uneven speed with a ramp in and out, lateral wobble, tilt and yaw
wobble of the tool, position noise, force noise and drift. The tool is held along the design
normal with the feed direction as x (z_tool into the part).

The demonstrations are encoded by each method, then passes between start and goal points that
cross the demonstrated passes (the paper's a1-a7) are planned and compared with the design
model: position error = normal distance to the design surface, orientation error = angle to
the design tool frame (z_tool = -normal, x_tool = the demonstrated feed direction), tilt error
= angle of the tool axis alone, force error = planned minus design force.

Methods: ``paper`` (LWR surface and force, intrinsic mean of the raw orientations),
``ridge+mean`` (least-squares fields, the paper's orientation mean: isolates the orientation
change), ``ridge+mean-wide`` (the same over the wide radius the relative field uses: isolates
the frame from the radius) and ``default`` (least-squares fields, orientation relative to the
encoded surface).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..core import quaternion as quat
from ..core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations
from ..core.demonstration import Demonstration
from ..core.parts import FREEFORM_PARTS, SURFACE_EXPERIMENT_PARTS, FreeFormPart, get_freeform_part
from ..core.surface_model import SurfaceModel, encode
from ..core.surface_planner import plan_pass

Array = NDArray[np.float64]

#: Targets of the issue (the paper reached 3 mm and 8 degrees).
TARGET_POSITION_MM = 1.5
TARGET_ORIENTATION_DEG = 3.0

METHODS: dict[str, dict[str, Any]] = {
    "paper": {"surface_method": "lwr", "force_method": "lwr", "orientation_method": "mean"},
    "ridge+mean": {"surface_method": "ridge", "force_method": "ridge", "orientation_method": "mean"},
    # The paper's mean over the radius the relative field uses (2 gaps of the 20 mm raster):
    # shows whether the gain is the wider average or the surface-relative frame.
    "ridge+mean-wide": {"surface_method": "ridge", "force_method": "ridge", "orientation_method": "mean",
                        "orientation_radius": 0.038, "orientation_thin": 0.038 / 6},
    "default": {"surface_method": "ridge", "force_method": "ridge", "orientation_method": "relative"},
}


#: Start and goal of the planned passes in part-local (x, y), metres: across the demonstrated
#: lines, diagonal, and along x midway between two lines (a6, a7; the default raster has lines
#: at y = +-10, +-30, ... mm), like the paper's a1-a7.
CROSSING_PASSES: tuple[tuple[str, tuple[float, float], tuple[float, float]], ...] = (
    ("a1", (-0.08, -0.11), (-0.08, 0.11)),
    ("a2", (0.0, -0.11), (0.0, 0.11)),
    ("a3", (0.08, -0.11), (0.08, 0.11)),
    ("a4", (-0.11, -0.11), (0.11, 0.11)),
    ("a5", (-0.11, 0.11), (0.11, -0.11)),
    ("a6", (-0.12, 0.0), (0.12, 0.0)),
    ("a7", (0.12, -0.04), (-0.12, -0.04)),
)


def crossing_passes(part: FreeFormPart) -> list[tuple[str, Array, Array]]:
    """(name, start, goal) world points on the design surface for :data:`CROSSING_PASSES`."""
    xc, yc, _ = part.center
    return [(name, part.point(xc + a[0], yc + a[1]), part.point(xc + b[0], yc + b[1])) for name, a, b in CROSSING_PASSES]


@dataclass(frozen=True)
class PassErrors:
    """Errors of a planned pass against the design model, per sample.

    Attributes
    ----------
    position : ndarray (N,)
        Signed normal distance to the design surface, m.
    orientation : ndarray (N,)
        Angle to the design tool frame, degrees.
    tilt : ndarray (N,)
        Angle between the tool axis and the design inward normal, degrees.
    force : ndarray (N,)
        Planned minus design force, N.
    """

    position: Array
    orientation: Array
    tilt: Array
    force: Array


def pass_errors(part: FreeFormPart, ref: Demonstration) -> PassErrors:
    """Compare a planned reference with the design model of ``part``."""
    x, y, z = ref.p.T
    gx, gy = part.gradient(x, y)
    # First-order normal distance; exact for a plane, off by curvature * error^2 (nanometres here).
    dn = (z - part.height(x, y)) / np.sqrt(1.0 + gx**2 + gy**2)
    ang = quat.angle_error_deg(part.design_orientation(x, y), ref.q)
    z_tool = quat.rotate(ref.q, np.array([0.0, 0.0, 1.0]))
    tilt = np.degrees(np.arccos(np.clip(np.sum(z_tool * -part.normal(x, y), axis=1), -1.0, 1.0)))
    return PassErrors(dn, ang, tilt, ref.fn - part.force(x, y))


def _rms(x: Array) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def summarize(errors: Sequence[PassErrors]) -> dict[str, float]:
    """Max and RMS of every error over all samples of all passes (mm, degrees, N)."""
    pos = np.concatenate([e.position for e in errors])
    ori = np.concatenate([e.orientation for e in errors])
    tilt = np.concatenate([e.tilt for e in errors])
    frc = np.concatenate([e.force for e in errors])
    return {
        "pos_max_mm": 1e3 * float(np.max(np.abs(pos))), "pos_rms_mm": 1e3 * _rms(pos),
        "ori_max_deg": float(np.max(ori)), "ori_rms_deg": _rms(ori),
        "tilt_max_deg": float(np.max(tilt)), "tilt_rms_deg": _rms(tilt),
        "force_max_n": float(np.max(np.abs(frc))), "force_rms_n": _rms(frc),
    }


def support_grid_errors(part: FreeFormPart, model: SurfaceModel, step: float = 0.002) -> dict[str, float]:
    """Errors of the model's fields on a ``step`` grid over everything its support accepts
    (not only along planned passes): the worst case anywhere a plan could go."""
    xc, yc, _ = part.center
    hx, hy = part.half_size
    gx, gy = np.meshgrid(np.arange(xc - hx - 0.01, xc + hx + 0.01, step), np.arange(yc - hy - 0.01, yc + hy + 0.01, step))
    uv, _ = model.frame.to_uvh(part.point(gx.ravel(), gy.ravel()))
    uv = uv[model.support.contains(uv)]
    p, q, f, _ = model.query(uv, check=False)
    ref = Demonstration(np.arange(len(p), dtype=float), p, q, f)
    e = pass_errors(part, ref)
    out = summarize([e])
    out["ori_p99_deg"] = float(np.percentile(e.orientation, 99))
    out["points"] = int(len(p))
    return out


def run_part(part: FreeFormPart, demos: Sequence[Demonstration], methods: dict[str, dict[str, Any]]) -> tuple[dict[str, Any], dict[str, SurfaceModel], dict[str, list[Demonstration]]]:
    """Encode ``demos`` with every method, plan the crossing passes, measure the errors."""
    result: dict[str, Any] = {}
    models: dict[str, SurfaceModel] = {}
    refs: dict[str, list[Demonstration]] = {}
    for label, kwargs in methods.items():
        t0 = time.perf_counter()
        model = encode(demos, **kwargs)
        t_enc = time.perf_counter() - t0
        errs, plan_ms, planned = [], [], []
        per_pass = {}
        for name, a, b in crossing_passes(part):
            t1 = time.perf_counter()
            ref = plan_pass(model, a, b)
            plan_ms.append(1e3 * (time.perf_counter() - t1))
            e = pass_errors(part, ref)
            errs.append(e)
            planned.append(ref)
            per_pass[name] = {k: round(v, 4) for k, v in summarize([e]).items()}
            per_pass[name]["length_m"] = round(ref.path_length(), 4)
        result[label] = {**summarize(errs), "encode_s": t_enc, "plan_ms_median": float(np.median(plan_ms)),
                         "per_pass": per_pass, "support_grid": support_grid_errors(part, model),
                         "settings": kwargs, "encoding": model.info}
        models[label] = model
        refs[label] = planned
    return result, models, refs


def run_surface_experiment(out_dir: str | Path, seed: int = 1, parts: Sequence[str] | None = None,
                           quick: bool = False, plots: bool = True,
                           methods: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run the experiment and write results.json, results.md and the PNGs into ``out_dir``.

    Parameters
    ----------
    out_dir : str or Path
    seed : int
        Seed of the craftsman's random imperfections.
    parts : sequence of str, optional
        Built-in part names (:data:`~geo_dmp_ros.core.parts.SURFACE_EXPERIMENT_PARTS` by default).
    quick : bool
        One demonstration per line recorded at 50 Hz and only the ``paper`` and ``default``
        methods: a smoke run of a few seconds.
    plots : bool
        Write the PNGs.
    methods : dict, optional
        Label -> keyword arguments of :func:`encode`; :data:`METHODS` by default.

    Returns
    -------
    dict
        The payload written to results.json.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = list(parts) if parts else list(SURFACE_EXPERIMENT_PARTS)
    style = SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=50.0) if quick else SURFACE_EXPERIMENT_STYLE
    if methods is None:
        methods = {k: METHODS[k] for k in ("paper", "default")} if quick else METHODS
    payload: dict[str, Any] = {
        "experiment": "surface", "seed": seed, "quick": quick, "craftsman": asdict(style),
        "targets": {"pos_max_mm": TARGET_POSITION_MM, "ori_max_deg": TARGET_ORIENTATION_DEG},
        "passes": [{"name": n, "start_local": a, "goal_local": b} for n, a, b in CROSSING_PASSES],
        "parts": {},
    }
    for name in names:
        part = get_freeform_part(name)
        rng = np.random.default_rng([seed, list(FREEFORM_PARTS).index(name)])
        demos = raster_demonstrations(part, rng, style)
        result, models, refs = run_part(part, demos, methods)
        payload["parts"][name] = {"description": part.description, "demonstrations": len(demos),
                                  "samples": int(sum(len(d) for d in demos)), "methods": result}
        if plots:
            from .surface_plots import plot_fields, plot_passes

            best = "default" if "default" in models else next(iter(models))
            plot_fields(out / f"surface_{name}_fields.png", part, models[best], demos)
            plot_passes(out / f"surface_{name}_passes.png", part, demos, refs[best], [n for n, _, _ in CROSSING_PASSES])
    d = payload["parts"]
    payload["meets_targets"] = {
        label: all(d[n]["methods"][label]["pos_max_mm"] <= TARGET_POSITION_MM
                   and d[n]["methods"][label]["ori_max_deg"] <= TARGET_ORIENTATION_DEG for n in d)
        for label in methods
    }
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    (out / "results.md").write_text(results_markdown(payload) + "\n")
    return payload


def results_markdown(payload: dict[str, Any]) -> str:
    """The results table (one row per part and method)."""
    lines = [
        f"Surface experiment (seed {payload['seed']}{', quick' if payload['quick'] else ''}): planned passes "
        f"{', '.join(p['name'] for p in payload['passes'])} vs the design model; targets max "
        f"{payload['targets']['pos_max_mm']} mm and {payload['targets']['ori_max_deg']} deg.",
        "",
        "| part | method | pos max mm | pos rms mm | ori max deg | ori rms deg | tilt max deg | tilt rms deg "
        "| force max N | force rms N | encode s | plan ms |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, pr in payload["parts"].items():
        for label, r in pr["methods"].items():
            lines.append(
                f"| {name} | {label} | {r['pos_max_mm']:.2f} | {r['pos_rms_mm']:.2f} | {r['ori_max_deg']:.2f} | "
                f"{r['ori_rms_deg']:.2f} | {r['tilt_max_deg']:.2f} | {r['tilt_rms_deg']:.2f} | {r['force_max_n']:.2f} | "
                f"{r['force_rms_n']:.2f} | {r['encode_s']:.2f} | {r['plan_ms_median']:.1f} |"
            )
    lines += [
        "",
        "Over the whole support (every 2 mm grid point the model accepts, not only the planned passes):",
        "",
        "| part | method | points | pos max mm | pos rms mm | ori max deg | ori p99 deg | tilt max deg | force max N |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, pr in payload["parts"].items():
        for label, r in pr["methods"].items():
            g = r["support_grid"]
            lines.append(f"| {name} | {label} | {g['points']} | {g['pos_max_mm']:.2f} | {g['pos_rms_mm']:.2f} | "
                         f"{g['ori_max_deg']:.2f} | {g['ori_p99_deg']:.2f} | {g['tilt_max_deg']:.2f} | {g['force_max_n']:.2f} |")
    lines.append("")
    legend = {
        "paper": "LWR surface and force, intrinsic mean of the raw orientations (radius = support radius)",
        "ridge+mean": "ridge least-squares fields, the paper's orientation mean",
        "ridge+mean-wide": "as ridge+mean with the orientation radius of the default (38 mm)",
        "default": "ridge least-squares fields, orientation relative to the encoded surface frame",
    }
    methods = next(iter(payload["parts"].values()))["methods"] if payload["parts"] else {}
    lines += [f"- {k}: {legend.get(k, 'custom settings')}" for k in methods]
    lines.append("- position: normal distance to the design surface; orientation: angle to the design tool frame "
                 "(z = -normal, x = demonstrated feed); tilt: tool axis alone; force: planned minus design")
    lines.append("")
    lines.append("Meets targets on every part: " + ", ".join(f"{k}: {'yes' if v else 'no'}" for k, v in payload["meets_targets"].items()))
    return "\n".join(lines)


def bench_demonstrations(part: FreeFormPart, n_points: int, seed: int = 0) -> list[Demonstration]:
    """Craftsman passes over ``part`` totalling about ``n_points`` samples (for the benchmark):
    the raster of :data:`~geo_dmp_ros.core.craftsman.SURFACE_EXPERIMENT_STYLE` with one
    demonstration per line, the recording rate scaled to reach the count."""
    base = SURFACE_EXPERIMENT_STYLE.replace(repeats=1)
    rng = np.random.default_rng(seed)
    probe = raster_demonstrations(part, np.random.default_rng(seed), base.replace(rate=20.0))
    per_hz = sum(len(d) for d in probe) / 20.0
    rate = max(n_points / per_hz, 2.0)
    return raster_demonstrations(part, rng, base.replace(rate=rate))
