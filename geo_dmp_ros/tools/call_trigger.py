"""Call std_srvs/Trigger services and print their messages (a ``ros2 service call`` stand-in).

Usage::

    python -m geo_dmp_ros.tools.call_trigger /demonstrator/demonstrate --timeout 120
    python -m geo_dmp_ros.tools.call_trigger /demo_recorder/start /demonstrator/demonstrate \
        --finally /demo_recorder/stop --timeout 120

Calls the services one after the other from one process (so nothing waits for a Python start-up
between them) and prints each response's message on its own line of stdout. The first failure
stops the sequence; the ``--finally`` services are called in any case, afterwards (their
failures are reported but do not change the exit code). ``--timeout`` applies to each call,
waiting for the service to appear included; ``SERVICE@SECONDS`` gives one call its own (a
recorder's start or stop answers at once, and a recorder that has gone deaf must not hold a
sequence up for a pass's timeout: seen after a 2 s host stall, when a stop waited 300 s).

Exit codes: 0 all succeeded, 1 a response said failure (its message also goes to stderr), 2 a
service did not answer in time, 130 Ctrl-C (the ``--finally`` services are still called).
Uses ``ROS_DOMAIN_ID`` from the environment.
"""
from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Sequence

from .client_node import client_node
from .supervised_cli import run_supervised


def call(node: Any, service: str, timeout: float) -> tuple[int, str]:
    """Call Trigger ``service`` on ``node``: (exit code 0/1/2, message or why it failed)."""
    import rclpy
    from std_srvs.srv import Trigger

    deadline = time.monotonic() + timeout
    client = node.create_client(Trigger, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            return 2, f"{service} not available after {timeout:g} s"
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=max(0.1, deadline - time.monotonic()))
        resp = future.result() if future.done() else None
        if resp is None:
            return 2, f"{service} did not answer within {timeout:g} s"
        return (0 if resp.success else 1), resp.message
    finally:
        node.destroy_client(client)


def split_timeout(arg: str, default: float) -> tuple[str, float]:
    """``/a/b@5`` -> (``/a/b``, 5.0); ``/a/b`` -> (``/a/b``, ``default``). Raises ValueError on a
    bad or non-positive number."""
    name, sep, secs = arg.rpartition("@")
    if not sep:
        return arg, default
    try:
        value = float(secs)
    except ValueError:
        raise ValueError(f"{arg!r}: the timeout after '@' must be seconds") from None
    if not value > 0 or not name:
        raise ValueError(f"{arg!r}: expected SERVICE@SECONDS with SECONDS > 0")
    return name, value


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.call_trigger",
                                     description=(__doc__ or "").split("\n")[0])
    parser.add_argument("services", nargs="+", metavar="SERVICE",
                        help="e.g. /demo_recorder/start, or /demo_recorder/start@10 (its own timeout, s)")
    parser.add_argument("--finally", dest="always", nargs="+", default=[], metavar="SERVICE",
                        help="services called afterwards in any case")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds per call (default 10)")
    args = parser.parse_args(argv)
    if not args.timeout > 0:
        parser.error("--timeout must be > 0")
    try:
        services = [split_timeout(a, args.timeout) for a in args.services]
        always = [split_timeout(a, args.timeout) for a in args.always]
    except ValueError as exc:
        parser.error(str(exc))

    code = 0
    try:
        with client_node("call_trigger") as node:
            try:
                for service, timeout in services:
                    code, msg = call(node, service, timeout)
                    if code == 2:
                        print(f"call_trigger: {msg}", file=sys.stderr)
                        break
                    print(msg, flush=True)
                    if code == 1:
                        print(f"call_trigger: {service} failed: {msg}", file=sys.stderr)
                        break
            except KeyboardInterrupt:
                code = 130
            for service, timeout in always:
                c, msg = call(node, service, timeout)
                if c == 0:
                    print(msg, flush=True)
                else:
                    print(f"call_trigger: {service} failed: {msg}", file=sys.stderr)
            return code
    except KeyboardInterrupt:
        return 130

if __name__ == "__main__":
    raise SystemExit(run_supervised("call_trigger", main))
