"""Run a dmp_stepper that learned from a demonstration bag, in a running cell: hover above the
demonstration's first pose, start the stepper, wait for the pass to finish; with ``--methods``,
once per method, the cell brought back to its start configuration between them.

Usage: python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag BAG --stepper /dmp_stepper
       [--methods geo quat] [--tool-frame tool_pen_tcp] [--timeout S]
       [--record [--recorder /demo_recorder]]
Exit 0 when every pass completed, 1 with a one-line reason otherwise. ``--record``: the
recorder's ``~/start`` before the hover, ``~/stop`` after the pass (in any case), from this
process; stdout then says ``recording to PATH`` first (with ``--methods``: each line is
prefixed ``METHOD: ``, and each reproduction ends in ``METHOD: reproduced: ...`` or
``METHOD: FAILED: ...``).

``--methods geo quat`` sets the stepper's ``method`` before each reproduction and, before the
second and later ones, disables the controller, resets the simulation (``/sim_bridge/reset``)
and enables the controller again: one cell instead of one per method (a chamfer pass winds the
arm 270 degrees about the tool axis; driven back to the start, it would take the short way
round into joint 7's limit). A simulated cell only: a real arm has no reset.
"""
from __future__ import annotations

import argparse
import sys

from geometry_msgs.msg import PoseStamped

from ..io.bag_demo import read_demo_bag
from ..nodes.conversions import pose_to_msg


def _completed(out) -> bool:
    return out.started and (out.final_progress >= 0.999 or out.message.startswith("done"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.reproduce_in_cell", description=__doc__.splitlines()[0])
    ap.add_argument("--demo-bag", required=True)
    ap.add_argument("--stepper", default="/dmp_stepper")
    ap.add_argument("--methods", nargs="+", default=None, metavar="METHOD",
                    help="reproduce once per method (the stepper's method parameter), the simulated cell reset "
                         "between them")
    ap.add_argument("--sim", default="/sim_bridge", help="with --methods: the simulation to reset")
    ap.add_argument("--controller", default="/impedance_controller",
                    help="with --methods: the controller disabled across the reset")
    ap.add_argument("--tool-frame", default="tool_pen_tcp")
    ap.add_argument("--timeout", type=float, default=600.0, help="for each pass, s")
    ap.add_argument("--record", action="store_true", help="record the hover and the pass to a bag")
    ap.add_argument("--recorder", default="/demo_recorder", help="with --record: the demo_recorder node")
    args = ap.parse_args(argv)
    demo = read_demo_bag(args.demo_bag)
    first = PoseStamped()
    first.header.frame_id = "world"
    pose_to_msg(demo.p[0], demo.q[0], first.pose)
    if args.methods is None:
        return _once(args, first)
    return _each_method(args, first)


def _once(args: argparse.Namespace, first: PoseStamped) -> int:
    from ..clients.grind_client import reproduce

    try:
        out = reproduce(first, args.stepper, args.tool_frame, done_timeout=args.timeout,
                        recorder=args.recorder if args.record else None,
                        on_record=lambda bag: print(f"recording to {bag}", flush=True))
    except (TimeoutError, ValueError) as exc:
        print(f"reproduce_in_cell: {exc}", file=sys.stderr)
        return 1
    if out.recording_warning:
        print(f"reproduce_in_cell: warning: {out.recording_warning}", file=sys.stderr)
    if not _completed(out):
        print(f"reproduce_in_cell: {out.message} (progress {out.final_progress:.3f})", file=sys.stderr)
        return 1
    print(f"reproduced: {out.message}")
    return 0


def _each_method(args: argparse.Namespace, first: PoseStamped) -> int:
    import rclpy

    from ..clients.grind_client import reproduce_with, restart_cell
    from ..nodes.grind_motion import set_parameter

    failed = []
    rclpy.init()
    node = rclpy.create_node("geo_dmp_reproduce_client")
    try:
        for i, method in enumerate(args.methods):
            try:
                if i:
                    restart_cell(node, args.sim, args.controller)
                # (60 s: the first call may wait for the cell's start-up, as scripts/demo.sh starts
                # this beside it; cell_up.sh gives the nodes as long.)
                set_parameter(node, args.stepper, "method", method, 60.0)
                out = reproduce_with(node, first, args.stepper, args.tool_frame, done_timeout=args.timeout,
                                     recorder=args.recorder if args.record else None,
                                     on_record=lambda bag, m=method: print(f"{m}: recording to {bag}", flush=True))
            except (TimeoutError, ValueError) as exc:
                failed.append(method)
                print(f"{method}: FAILED: {exc}", flush=True)
                continue
            if out.recording_warning:
                print(f"reproduce_in_cell: {method}: warning: {out.recording_warning}", file=sys.stderr)
            if _completed(out):
                print(f"{method}: reproduced: {out.message}", flush=True)
            else:
                failed.append(method)
                print(f"{method}: FAILED: {out.message} (progress {out.final_progress:.3f})", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    if failed:
        print(f"reproduce_in_cell: not completed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
