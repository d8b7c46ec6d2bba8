"""Print the arm's joints (rad) at the hover pose where the first demonstration pass begins.

Usage (the sim_bridge's ``initial_joints`` parameter, so the cell starts above the first line)::

    python -m geo_dmp_ros.tools.start_joints --part chamfer
    # -> [0.123456, ...]

The pass is the craftsman's default for the part (raster line 0 of 5, or the chamfer edge) with
the pen for the chamfer and the disc otherwise unless ``--tool`` is given. Exits 1 with the
reason if the pose is out of reach or an argument is bad. ROS-free.
"""
from __future__ import annotations

import argparse
import sys
from typing import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.start_joints", description=__doc__.split("\n")[0])
    parser.add_argument("--part", default="gentle", help="gentle | curved | ridge | coated | chamfer")
    parser.add_argument("--tool", choices=("disc", "pen"), default=None, help="default: pen on the chamfer, else disc")
    args = parser.parse_args(argv)

    from ..robot.kinematics import DEFAULT_POSTURE, RobotModel
    from ..core.craftsman import make_pass

    tool = args.tool or ("pen" if args.part == "chamfer" else "disc")
    try:
        p, q = make_pass(args.part).hover_pose
        res = RobotModel(tool).solve_ik(p, q, DEFAULT_POSTURE)
    except ValueError as exc:  # UnreachableTargetError is a ValueError
        print(f"start_joints: {exc}", file=sys.stderr)
        return 1
    print("[" + ", ".join(f"{v:.6f}" for v in res.q) + "]")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
