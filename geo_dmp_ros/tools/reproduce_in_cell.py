"""Run a dmp_stepper that learned from a demonstration bag, in a running cell: hover above the
demonstration's first pose, start the stepper, wait for the pass to finish.

Usage: python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag BAG --stepper /dmp_stepper
       [--tool-frame tool_pen_tcp] [--timeout S] [--record [--recorder /demo_recorder]]
Exit 0 when the pass completed, 1 with a one-line reason otherwise. ``--record``: the recorder's
``~/start`` before the hover, ``~/stop`` after the pass (in any case), from this process; the
first line of stdout is then ``recording to PATH``.
"""
from __future__ import annotations

import argparse
import sys

from geometry_msgs.msg import PoseStamped

from ..io.bag_demo import read_demo_bag
from ..nodes.conversions import pose_to_msg
from ..clients.grind_client import reproduce


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.reproduce_in_cell", description=__doc__.splitlines()[0])
    ap.add_argument("--demo-bag", required=True)
    ap.add_argument("--stepper", default="/dmp_stepper")
    ap.add_argument("--tool-frame", default="tool_pen_tcp")
    ap.add_argument("--timeout", type=float, default=600.0, help="for the whole pass, s")
    ap.add_argument("--record", action="store_true", help="record the hover and the pass to a bag")
    ap.add_argument("--recorder", default="/demo_recorder", help="with --record: the demo_recorder node")
    args = ap.parse_args(argv)
    demo = read_demo_bag(args.demo_bag)
    first = PoseStamped()
    first.header.frame_id = "world"
    pose_to_msg(demo.p[0], demo.q[0], first.pose)
    try:
        out = reproduce(first, args.stepper, args.tool_frame, done_timeout=args.timeout,
                        recorder=args.recorder if args.record else None,
                        on_record=lambda bag: print(f"recording to {bag}", flush=True))
    except (TimeoutError, ValueError) as exc:
        print(f"reproduce_in_cell: {exc}", file=sys.stderr)
        return 1
    if out.recording_warning:
        print(f"reproduce_in_cell: warning: {out.recording_warning}", file=sys.stderr)
    if not (out.started and (out.final_progress >= 0.999 or out.message.startswith("done"))):
        print(f"reproduce_in_cell: {out.message} (progress {out.final_progress:.3f})", file=sys.stderr)
        return 1
    print(f"reproduced: {out.message}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
