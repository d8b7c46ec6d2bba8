"""The one ROS node a command-line helper talks through (call_trigger, wait_for, record_demos)."""
from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any, Iterator


@contextmanager
def client_node(prefix: str) -> Iterator[Any]:
    """rclpy initialised and a node named ``PREFIX_PID`` for the block; destroyed and shut down
    afterwards, Ctrl-C included. rclpy is imported here, late, so ``--help`` works without a ROS
    environment."""
    import rclpy

    rclpy.init(args=None)
    node = rclpy.create_node(f"{prefix}_{os.getpid()}")
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
