"""Wait until services and topics exist in the ROS graph (the shell scripts' readiness probe).

Usage::

    python -m geo_dmp_ros.tools.wait_for --services /sim_bridge/reset /demonstrator/demonstrate \
        --topics /tool_pose --timeout 30

Exits 0 once every named service has a server and every named topic a publisher, 1 on timeout
(naming what is missing), 2 on bad arguments. Names are resolved like a node's in the root
namespace (``tool_pose`` = ``/tool_pose``). Uses ``ROS_DOMAIN_ID`` from the environment.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Sequence

from .client_node import client_node
from .supervised_cli import run_supervised


def _absolute(name: str) -> str:
    return name if name.startswith("/") else "/" + name


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.wait_for", description=__doc__.split("\n")[0])
    parser.add_argument("--services", nargs="*", default=[], metavar="NAME", help="services that must have a server")
    parser.add_argument("--topics", nargs="*", default=[], metavar="NAME", help="topics that must have a publisher")
    parser.add_argument("--timeout", type=float, default=30.0, help="seconds (default 30)")
    parser.add_argument("--quiet", action="store_true", help="print nothing on success")
    args = parser.parse_args(argv)
    if not args.timeout > 0:
        parser.error("--timeout must be > 0")
    if not args.services and not args.topics:
        parser.error("name at least one service or topic")

    import rclpy  # late: --help works without a ROS environment

    services = [_absolute(s) for s in args.services]
    topics = [_absolute(t) for t in args.topics]
    try:
        with client_node("wait_for") as node:
            start = time.monotonic()
            while True:
                have = {name for name, _ in node.get_service_names_and_types()}
                missing = [f"service {s}" for s in services if s not in have]
                missing += [f"topic {t}" for t in topics if node.count_publishers(t) == 0]
                if not missing:
                    if not args.quiet:
                        print(f"ready after {time.monotonic() - start:.1f} s")
                    return 0
                if time.monotonic() - start > args.timeout:
                    print(f"wait_for: not ready after {args.timeout:g} s: missing {', '.join(missing)}",
                          file=sys.stderr)
                    return 1
                rclpy.spin_once(node, timeout_sec=0.2)
    except KeyboardInterrupt:
        return 130

if __name__ == "__main__":
    raise SystemExit(run_supervised("wait_for", main))
