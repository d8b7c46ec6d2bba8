"""``geo-dmp coverage``: passes that tile the demonstrated area of an encoded part (offline).

::

    geo-dmp coverage --model part.gsm --step-over 0.015 --out cov/            # whole support
    geo-dmp coverage --model part.gsm --step-over 0.015 --out cov/ \\
        --start 0.60 -0.05 0.22 --goal 0.70 -0.05 0.22 --width 0.06          # a 100 mm x 60 mm patch

writes ``cov/pass_000.csv`` ... (t,x,y,z,qw,qx,qy,qz,fn, one per pass in execution order),
``cov/coverage.json`` (the summary of :meth:`geo_dmp_ros.core.coverage.Coverage.summary`) and
``cov/coverage.png`` (the passes over the support). Exits with status 2 and a one-line reason
for a step-over wider than the tool footprint, an empty or too small support, or points off the
part.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", required=True, help="model file written by `geo-dmp encode`")
    p.add_argument("--step-over", type=float, required=True, help="distance between neighbouring passes, m")
    p.add_argument("--out", required=True, help="output folder (pass_NNN.csv, coverage.json, coverage.png)")
    p.add_argument("--tool", default="disc", help="tool whose footprint sets the default width: disc or pen (default disc)")
    p.add_argument("--footprint", type=float, default=None, help="tool footprint width, m (default: the tool's, TOOL_FOOTPRINT_WIDTH in core/coverage.py)")
    p.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="start of the first pass, m (with --goal; default: passes along the support's narrowest direction)")
    p.add_argument("--goal", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="the first pass runs from --start towards this point, m")
    p.add_argument("--width", type=float, default=None,
                   help="cover only the rectangle with the edge start-goal and this extent to its left (negative: right), m")
    p.add_argument("--step", type=float, default=0.001, help="arc-length spacing of the samples, m (default 0.001)")
    p.add_argument("--feed", type=float, default=0.02, help="feed rate for the time stamps, m/s (default 0.02)")
    p.add_argument("--edge-margin", type=float, default=None,
                   help="passes stop this short of the support's edge, m (default: a quarter of the support radius)")
    p.add_argument("--min-length", type=float, default=0.02, help="shortest pass kept, m (default 0.02)")
    p.add_argument("--no-plot", action="store_true", help="skip coverage.png")
    p.add_argument("--force", default="field", metavar="MODE",
                   help="field (the encoded force, default), mean (one constant force: the field's mean over the "
                        "demonstrations, the baseline) or a constant force in newtons")


def _run(args: argparse.Namespace) -> int:
    from ..core.coverage import plan_coverage
    from ..core.surface_planner import constant_force_of
    from ..io.atomic_file import write_text_atomic
    from ..io.csv_io import write_demo_csv
    from ..io.surface_model_file import load_surface_model

    for name in ("step", "feed"):
        val = getattr(args, name)
        if not (np.isfinite(val) and val > 0):
            raise CliError(f"--{name} must be > 0, got {val}")
    if (args.start is None) != (args.goal is None):
        raise CliError("give both --start and --goal, or neither")
    if args.width is not None and args.start is None:
        raise CliError("--width needs --start and --goal (one edge of the rectangle)")
    model = load_surface_model(args.model)
    cov = plan_coverage(model, args.step_over, footprint_width=args.footprint, tool=args.tool, start=args.start,
                        goal=args.goal, width=args.width, step=args.step, feed=args.feed,
                        edge_margin=args.edge_margin, min_length=args.min_length,
                        constant_force=constant_force_of(model, args.force))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for old in out.glob("pass_[0-9][0-9][0-9].csv"):  # a previous, larger coverage must not linger
        old.unlink()
    for k, cp in enumerate(cov.passes):
        write_demo_csv(out / f"pass_{k:03d}.csv", cp.plan)
    s = cov.summary()
    write_text_atomic(out / "coverage.json", json.dumps({"model": str(args.model), "force": args.force, **s}, indent=2))
    if not args.no_plot:
        plot_coverage(out / "coverage.png", model, cov)
    print(f"{s['passes']} passes, {s['total_length_m']:.3f} m, {s['total_duration_s']:.1f} s at {args.feed} m/s; "
          f"step-over {1000 * cov.step_over:.1f} mm, footprint {1000 * cov.footprint_width:.1f} mm: "
          f"{100 * cov.fraction:.1f} % of {1e4 * cov.area:.0f} cm^2 within half a footprint of a pass")
    if cov.trimmed:
        print(f"trimmed where they would leave the support: passes {', '.join(map(str, cov.trimmed))}")
    for k, why in cov.refused:
        print(f"refused line {k}: {why}")
    print(f"-> {out / 'pass_NNN.csv'}, {out / 'coverage.json'}" + ("" if args.no_plot else f", {out / 'coverage.png'}"))
    return 0


def plot_coverage(path: Path, model, cov) -> None:
    """The support (its points), each pass's footprint strip and centre line, numbered, in the
    projection plane (mm)."""
    from ..experiments.plotting import pyplot

    plt = pyplot()

    scale = model.frame.scale
    sup = 1000 * model.support.uv / scale
    fig, ax = plt.subplots(figsize=(7, 6))
    ax.scatter(sup[:, 0], sup[:, 1], s=2, c="0.7", label="support points")
    ax.set_xlim(sup[:, 0].min() - 20, sup[:, 0].max() + 20)
    ax.set_ylim(sup[:, 1].min() - 20, sup[:, 1].max() + 20)
    ax.set_aspect("equal")
    ax.set_xlabel("u, mm")
    ax.set_ylabel("v, mm")
    ax.set_title(f"{len(cov.passes)} passes, step-over {1000 * cov.step_over:.1f} mm, footprint "
                 f"{1000 * cov.footprint_width:.1f} mm: {100 * cov.fraction:.1f} % covered (orange: trimmed)",
                 fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    # The footprint as a line width: points per mm on the (equal-aspect) axes, once laid out.
    per_mm = float(np.diff(ax.transData.transform([(0, 0), (1, 0)])[:, 0])[0]) * 72.0 / fig.dpi
    for k, cp in enumerate(cov.passes):
        uv, _ = model.frame.to_uvh(cp.plan.p)
        uv = 1000 * uv / scale
        color = "tab:orange" if cp.trimmed else "tab:blue"
        ax.plot(uv[:, 0], uv[:, 1], color=color, alpha=0.25, lw=per_mm * 1000 * cov.footprint_width,
                solid_capstyle="butt")
        ax.plot(uv[:, 0], uv[:, 1], color=color, lw=1.0)
        ax.annotate("", xy=uv[-1], xytext=uv[-2], arrowprops={"arrowstyle": "->", "color": color})
        ax.text(uv[0, 0], uv[0, 1], str(k), fontsize=7)
    fig.savefig(path, dpi=120)
    plt.close(fig)


COMMANDS = {"coverage": Command("plan passes at a step-over that tile the demonstrated area of an encoded part",
                                _add, _run)}
