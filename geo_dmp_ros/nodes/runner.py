"""The Jazzy ``main()`` every node uses: init, spin, clean shutdown on Ctrl-C or SIGTERM."""
from __future__ import annotations

import signal
import sys
from typing import Callable, Sequence

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node

from .signals import interrupt_on


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None, threads: int = 1) -> int:
    """Create the node with ``factory`` and spin it until shutdown.

    SIGTERM is turned into a normal shutdown so that ``destroy_node`` (and with it any
    ``on_shutdown`` cleanup such as closing a bag) runs, as on Ctrl-C.
    """
    # Installed before rclpy.init: rclpy's own SIGTERM handler then chains to it after waking
    # the executor. Installed after, it replaces rclpy's, and a node whose executor has nothing
    # to wake it (no timer, no incoming message: e.g. sim_bridge with no controller) never
    # runs it and ignores SIGTERM.
    interrupt_on(signal.SIGTERM)
    rclpy.init(args=list(args) if args is not None else sys.argv)
    node = None
    executor = MultiThreadedExecutor(num_threads=threads) if threads > 1 else SingleThreadedExecutor()
    try:
        node = factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown()
    return 0
