"""Run a dmp_stepper that learned from a demonstration bag, in a running cell: hover above the
demonstration's first pose, start the stepper, wait for the pass to finish.

Usage: python -m geo_dmp_ros.tools.reproduce_in_cell --demo-bag BAG --stepper /dmp_stepper
       [--tool-frame tool_pen_tcp] [--timeout S]
Exit 0 when the pass completed, 1 with a one-line reason otherwise.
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
    args = ap.parse_args(argv)
    demo = read_demo_bag(args.demo_bag)
    first = PoseStamped()
    first.header.frame_id = "world"
    pose_to_msg(demo.p[0], demo.q[0], first.pose)
    out = reproduce(first, args.stepper, args.tool_frame, done_timeout=args.timeout)
    if not (out.started and (out.final_progress >= 0.999 or out.message.startswith("done"))):
        print(f"reproduce_in_cell: {out.message} (progress {out.final_progress:.3f})", file=sys.stderr)
        return 1
    print(f"reproduced: {out.message}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
