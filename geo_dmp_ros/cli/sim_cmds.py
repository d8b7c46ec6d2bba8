"""``geo-dmp render`` (a picture of the cell) and ``geo-dmp bench sim`` (simulation and
controller costs, real-time factor of the ROS bridge: :mod:`geo_dmp_ros.bench.sim`)."""
from __future__ import annotations

import argparse

from .main import CliError, Command


# -- render -----------------------------------------------------------------------------------
def _add_render_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--part", default="gentle", help="gentle | curved | ridge | coated | chamfer")
    p.add_argument("--tool", default=None, help="disc | pen (default: pen on the chamfer, disc elsewhere)")
    p.add_argument("--out", required=True, help="PNG file to write")
    p.add_argument("--camera", default="cell", help="cell | closeup")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=720)
    p.add_argument("--press", type=float, default=15.0,
                   help="normal force (N) the arm presses with for 1.5 s before the picture; 0 = hover")


def _run_render(args: argparse.Namespace) -> int:
    from ..bench.sim import grinding_pose_cell
    from ..sim.render import RenderUnavailable, render, save_png

    cell = grinding_pose_cell(args.part, args.tool, args.press)
    try:
        image = render(cell, args.camera, args.width, args.height)
    except RenderUnavailable as exc:
        raise CliError(str(exc)) from exc
    out = save_png(image, args.out)
    print(f"wrote {out} ({args.width}x{args.height}, part {args.part}, tool {cell.tool}, "
          f"normal force {cell.normal_force():.1f} N)")
    return 0


# -- bench ------------------------------------------------------------------------------------
def _add_bench_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seconds", type=float, default=6.0, help="length of each real-time run, s")
    p.add_argument("--cycles", type=int, default=2000, help="controller cycles to time")
    p.add_argument("--out", default="bench_sim.json", help="JSON file for the results")
    p.add_argument("--no-ros", action="store_true", help="skip the ROS bridge run")


def _run_bench(args: argparse.Namespace) -> int:
    if args.seconds <= 0 or args.cycles <= 0:
        raise CliError("--seconds and --cycles must be positive")
    from ..bench.sim import run_sim_bench

    return run_sim_bench(args)


COMMANDS = {"render": Command("render a picture of the robot cell to PNG", _add_render_args, _run_render)}
BENCHES = {"sim": Command("simulation, bridge real-time factor and controller cycle costs",
                          _add_bench_args, _run_bench)}
