"""``geo-dmp grind``: ask the running cell for a grind from A to B (a ROS client)."""
from __future__ import annotations

import argparse

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "Z"), required=True, help="start on the part, m (world)")
    p.add_argument("--goal", type=float, nargs=3, metavar=("X", "Y", "Z"), required=True, help="goal on the part, m (world)")
    p.add_argument("--frame", default="world")
    p.add_argument("--no-wait", action="store_true", help="return once the stepper has started")
    p.add_argument("--timeout", type=float, default=30.0, help="service timeout, s")
    p.add_argument("--tool-frame", default="tool_disc_tcp", help="frame of grind/desired_wrench")
    p.add_argument("--no-hover", action="store_true", help="do not bring the tool above the start first")


def _run(args: argparse.Namespace) -> int:
    from ..nodes.grind_client import request_grind

    try:
        out = request_grind(args.start, args.goal, args.frame, wait=not args.no_wait, timeout=args.timeout,
                            tool_frame=args.tool_frame, hover=not args.no_hover)
    except TimeoutError as exc:
        raise CliError(str(exc)) from None
    if not out.planned:
        raise CliError(f"plan refused: {out.message}")
    if not out.started:
        raise CliError(f"the grind did not run to its end: {out.message}")
    print(f"planned {out.samples} samples; {out.message}; progress {out.final_progress:.3f}")
    return 0


COMMANDS = {"grind": Command("plan a grind between two points on the part and run it (needs the cell up)", _add, _run)}
