"""Free-form surface commands: ``geo-dmp encode``, ``geo-dmp plan``, ``geo-dmp experiment surface``
and ``geo-dmp bench surface``.

Encode a part from demonstrations (CSV files with columns t,x,y,z,qw,qx,qy,qz,fn, or bag folders
recorded by ``demo_recorder``), then plan a grind between two points of it::

    geo-dmp encode pass_*.csv --out part.gsm
    geo-dmp plan --model part.gsm --start 0.50 -0.10 0.215 --goal 0.70 0.10 0.215 --out ref.csv

``plan`` exits with status 2 and a one-line reason when a point is off the part or outside the
demonstrated region, or the model file is missing or corrupt.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from .main import CliError, Command


# ------------------------------------------------------------------------------------- encode

def _add_encode(p: argparse.ArgumentParser) -> None:
    p.add_argument("demos", nargs="+", metavar="DEMO", help="demonstration CSV files or bag folders (.mcap)")
    p.add_argument("--out", required=True, help="model file to write")
    p.add_argument("--method", choices=("ridge", "lwr"), default="ridge",
                   help="fit of the surface and force fields: regularized least squares (default) or the paper's LWR")
    p.add_argument("--orientation", choices=("relative", "mean"), default="relative",
                   help="orientation field: relative to the encoded surface frame (default) or the paper's intrinsic mean")
    p.add_argument("--frame", choices=("auto", "pca", "xoy", "mean_normal"), default="auto", help="projection plane")
    p.add_argument("--spacing", type=float, default=None, help="kernel spacing, m (default: from the data density)")
    p.add_argument("--smoothing", type=float, default=None, help="ridge smoothing length of the surface, m")
    p.add_argument("--force-smoothing", type=float, default=None, help="ridge smoothing length of the force field, m")
    p.add_argument("--support-radius", type=float, default=None, help="support radius, m (default: from the data density)")
    p.add_argument("--pool-spacing", type=float, default=0.0005,
                   help="thin every demonstration to one sample per this much path, m (0 keeps all; default 0.0005)")
    p.add_argument("--no-merge-repeats", action="store_true", help="pool repeated passes as they are (no DTW mean)")


def read_demonstrations(path: str) -> list:
    """The demonstration in a CSV file, or the passes in a bag folder / .mcap (the samples in
    contact, as the encoder node cuts them; read lazily)."""
    from ..io.csv_io import read_demo_csv

    pth = Path(path)
    if pth.is_dir() or pth.suffix == ".mcap":
        from ..io.bag_demo import read_demo_passes

        return read_demo_passes(pth)
    return [read_demo_csv(pth)]


def _run_encode(args: argparse.Namespace) -> int:
    from ..core.surface_model import encode
    from ..io.surface_model_file import save_surface_model

    demos = [demo for d in args.demos for demo in read_demonstrations(d)]
    t0 = time.perf_counter()
    model = encode(
        demos, surface_method=args.method, force_method=args.method, orientation_method=args.orientation,
        frame=args.frame, spacing=args.spacing, smoothing=args.smoothing, force_smoothing=args.force_smoothing,
        support_radius=args.support_radius, pool_spacing=args.pool_spacing, merge_repeats=not args.no_merge_repeats,
    )
    elapsed = time.perf_counter() - t0
    save_surface_model(args.out, model)
    print(summary_text(model.info))
    print(f"encoded in {elapsed:.2f} s -> {args.out}")
    return 0


def summary_text(info: dict) -> str:
    """Human-readable summary of an encoding (points, support area, fit residuals)."""
    r = info["residuals"]
    k = info["kernels"]
    m = info["methods"]
    return "\n".join([
        f"demonstrations {info['demonstrations']} -> {info['passes']} passes, {info['points']} points "
        f"(plane: {info['frame_kind']}, gap between passes {1000 * info['density']['gap_m']:.1f} mm)",
        f"support: {1e4 * info['support_area_m2']:.0f} cm^2 within {1000 * info['support_radius_m']:.1f} mm of a demonstration point",
        f"kernels: {k['shape'][0]} x {k['shape'][1]} at {1000 * k['spacing_m']:.1f} mm; "
        f"surface {m['surface']}, force {m['force']}, orientation {m['orientation']} "
        f"(radius {1000 * info['orientation_radius_m']:.1f} mm)",
        f"fit residuals: height rms {1000 * r['height_rms_m']:.3f} mm max {1000 * r['height_max_m']:.3f} mm; "
        f"force rms {r['force_rms_n']:.2f} N max {r['force_max_n']:.2f} N; "
        f"tool axis vs fitted normal rms {r['tool_axis_vs_fitted_normal_rms_deg']:.2f} deg",
    ])


# --------------------------------------------------------------------------------------- plan

def _add_plan(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="model file written by `geo-dmp encode`")
    p.add_argument("--start", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"), help="start point, m")
    p.add_argument("--goal", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"), help="goal point, m")
    p.add_argument("--out", required=True, help="reference CSV (t,x,y,z,qw,qx,qy,qz,fn); with --raster, OUT_000.csv, ...")
    p.add_argument("--step", type=float, default=0.001, help="arc-length spacing of the samples, m (default 0.001)")
    p.add_argument("--feed", type=float, default=0.02, help="feed rate for the time stamps, m/s (default 0.02)")
    p.add_argument("--max-offset", type=float, default=0.02,
                   help="how far start and goal may lie from the encoded surface, m (default 0.02)")
    p.add_argument("--raster", type=float, default=None, metavar="STEP_OVER",
                   help="plan a raster of passes parallel to start->goal with this step-over, m")


def _run_plan(args: argparse.Namespace) -> int:
    from ..core.surface_planner import plan_pass, plan_raster
    from ..io.csv_io import write_demo_csv
    from ..io.surface_model_file import load_surface_model

    for name in ("step", "feed", "max_offset"):
        val = getattr(args, name)
        if not (np.isfinite(val) and val > 0):
            raise CliError(f"--{name.replace('_', '-')} must be > 0, got {val}")
    model = load_surface_model(args.model)
    if args.raster is None:
        ref = plan_pass(model, args.start, args.goal, step=args.step, feed=args.feed, max_offset=args.max_offset)
        write_demo_csv(args.out, ref)
        print(f"{len(ref)} samples, {ref.path_length():.4f} m, {ref.duration:.2f} s at {args.feed} m/s, "
              f"force {ref.fn.min():.1f}..{ref.fn.max():.1f} N -> {args.out}")
        return 0
    passes = plan_raster(model, args.start, args.goal, args.raster, step=args.step, feed=args.feed, max_offset=args.max_offset)
    out = Path(args.out)
    for k, ref in enumerate(passes):
        path = out.with_name(f"{out.stem}_{k:03d}{out.suffix or '.csv'}")
        write_demo_csv(path, ref)
    total = sum(r.path_length() for r in passes)
    print(f"{len(passes)} passes, {total:.3f} m in total -> {out.with_name(out.stem + '_NNN' + (out.suffix or '.csv'))}")
    return 0


# --------------------------------------------------------------------------------- experiment

def _add_experiment(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder (results.json, results.md, PNGs)")
    p.add_argument("--seed", type=int, default=1, help="seed of the simulated craftsman")
    p.add_argument("--parts", nargs="+", default=None, help="built-in parts (default: all)")
    p.add_argument("--quick", action="store_true", help="fewer, shorter passes (a smoke run)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs")


def _run_experiment(args: argparse.Namespace) -> int:
    from ..experiments.surface import results_markdown, run_surface_experiment

    payload = run_surface_experiment(args.out, seed=args.seed, parts=args.parts, quick=args.quick, plots=not args.no_plots)
    print(results_markdown(payload))
    print(f"written: {Path(args.out) / 'results.json'}")
    return 0


# -------------------------------------------------------------------------------------- bench

def _add_bench(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="bench_surface.json", help="JSON output file")
    p.add_argument("--sizes", type=int, nargs="+", default=[1000, 3000, 10000, 30000, 100000],
                   help="numbers of demonstration points")
    p.add_argument("--repeats", type=int, default=3, help="timing runs per size (the median is reported)")
    p.add_argument("--plans", type=int, default=20, help="plan requests timed")
    p.add_argument("--quick", action="store_true",
                   help="plan on a model from a lighter raster (one demonstration per line at 50 Hz)")


def _skill_fitter():
    """The synchronized skill's fit, if the skill module is there (None otherwise)."""
    try:
        from ..core import skill
    except ImportError:
        return None, None
    for cls_name in ("GrindingSkill", "SynchronizedSkill"):
        cls = getattr(skill, cls_name, None)
        if cls is not None and hasattr(cls, "fit"):
            return cls.fit, f"{cls_name}.fit"
    return None, None


def _run_bench(args: argparse.Namespace) -> int:
    from ..core.surface_model import encode
    from ..core.surface_planner import plan_pass
    from ..experiments.surface import bench_demonstrations, crossing_passes
    from ..core.parts import get_freeform_part

    if args.repeats < 1 or args.plans < 1 or any(n < 100 for n in args.sizes):
        raise CliError("--repeats and --plans must be >= 1 and every size >= 100")
    part = get_freeform_part("curved")
    rows = []
    print(f"{'points':>8} {'encode s':>9} {'CPU s':>9} {'us/point':>9}")
    for n in sorted(args.sizes):
        demos = bench_demonstrations(part, n, seed=0)
        times, cpu = [], []
        for _ in range(args.repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            model = encode(demos, pool_spacing=0.0, merge_repeats=False)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        med, med_cpu = float(np.median(times)), float(np.median(cpu))
        rows.append({"points": int(model.info["points"]), "encode_s": med, "encode_s_all": times,
                     "encode_cpu_s": med_cpu, "us_per_point": 1e6 * med / model.info["points"]})
        print(f"{model.info['points']:>8d} {med:>9.3f} {med_cpu:>9.3f} {1e6 * med / model.info['points']:>9.1f}")
    # Growth exponent of encode time against points (least squares on log-log, largest sizes).
    pts = np.array([r["points"] for r in rows], float)
    secs = np.array([r["encode_cpu_s"] for r in rows], float)
    exponent = float(np.polyfit(np.log(pts[-3:]), np.log(secs[-3:]), 1)[0]) if len(rows) >= 3 else float("nan")
    print(f"encode CPU time ~ points^{exponent:.2f} over the largest three sizes")

    # Plan latency: a 0.3 m pass on a model from the default demonstrations.
    from ..core.craftsman import SURFACE_EXPERIMENT_STYLE, raster_demonstrations

    style = SURFACE_EXPERIMENT_STYLE.replace(repeats=1, rate=50.0) if args.quick else SURFACE_EXPERIMENT_STYLE
    model = encode(raster_demonstrations(part, np.random.default_rng(0), style))
    fit, fit_name = _skill_fitter()
    c = np.asarray(part.center)
    start = part.point(c[0] - 0.15 + 0.005, c[1] + 0.01)
    goal = part.point(c[0] + 0.15 - 0.005, c[1] + 0.01)
    # Wall time and this process's CPU time: on a shared machine the CPU time is the figure
    # that other jobs disturb least.
    # Plans and fits are timed in separate loops so that one does not disturb the other's
    # caches (or leave BLAS threads spinning into the other's CPU time).
    plan_ms, plan_cpu, fit_ms, fit_cpu, lengths = [], [], [], [], []
    for _ in range(args.plans):
        t0, c0 = time.perf_counter(), time.process_time()
        ref = plan_pass(model, start, goal)
        plan_ms.append(1e3 * (time.perf_counter() - t0))
        plan_cpu.append(1e3 * (time.process_time() - c0))
        lengths.append(ref.path_length())
    if fit is not None:
        for _ in range(args.plans):
            t0, c0 = time.perf_counter(), time.process_time()
            fit(ref)
            fit_ms.append(1e3 * (time.perf_counter() - t0))
            fit_cpu.append(1e3 * (time.process_time() - c0))
    plan = {"pass_length_m": float(np.median(lengths)), "samples": len(ref),
            "plan_ms_median": float(np.median(plan_ms)), "plan_ms_max": float(np.max(plan_ms)),
            "plan_cpu_ms_median": float(np.median(plan_cpu)),
            "skill_fit": fit_name,
            "skill_fit_ms_median": float(np.median(fit_ms)) if fit_ms else None,
            "skill_fit_cpu_ms_median": float(np.median(fit_cpu)) if fit_cpu else None,
            "plan_plus_fit_ms_median": float(np.median(plan_ms) + np.median(fit_ms)) if fit_ms else None,
            "crossing_passes": len(crossing_passes(part))}
    print(f"plan of a {plan['pass_length_m']:.3f} m pass ({plan['samples']} samples): "
          f"median {plan['plan_ms_median']:.1f} ms wall ({plan['plan_cpu_ms_median']:.1f} ms CPU), "
          f"max {plan['plan_ms_max']:.1f} ms (target < 50 ms)")
    if fit_ms:
        print(f"  + {fit_name}: median {plan['skill_fit_ms_median']:.1f} ms wall "
              f"({plan['skill_fit_cpu_ms_median']:.1f} ms CPU) -> plan + fit (sum of medians) "
              f"{plan['plan_plus_fit_ms_median']:.1f} ms")
    else:
        print("  (no skill module: fit not timed)")
    payload = {"bench": "surface", "machine": platform.platform(), "python": platform.python_version(),
               "encode": rows, "encode_exponent": exponent, "plan": plan}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(payload, indent=2))
    print(f"written: {out}")
    return 0


COMMANDS = {
    "encode": Command("encode a free-form surface (shape, force, orientation) from demonstrations", _add_encode, _run_encode),
    "plan": Command("plan a grinding reference between two points of an encoded surface", _add_plan, _run_plan),
}
EXPERIMENTS = {
    "surface": Command("free-form surfaces: encode simulated craftsman rasters, plan crossing passes, compare to the design",
                       _add_experiment, _run_experiment),
}
BENCHES = {
    "surface": Command("surface encoding time vs points and plan latency", _add_bench, _run_bench),
}
