"""The one ROS node a command-line helper talks through (call_trigger, wait_for, record_demos,
and the ``geo-dmp grind`` clients)."""
from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Any, Iterator

from .supervised_cli import defer_teardown, run_deferred_teardowns


@contextmanager
def client_node(prefix: str, *, unique: bool = True, **init_kwargs: Any) -> Iterator[Any]:
    """rclpy initialised (``rclpy.init(**init_kwargs)``) and a node named ``PREFIX_PID`` (with
    ``unique=False``: ``PREFIX``) for the block; destroyed and shut down afterwards, Ctrl-C
    included (under :func:`~.supervised_cli.run_supervised`: after the exit code is reported).
    rclpy is imported here, late, so ``--help`` works without a ROS environment."""
    import rclpy

    run_deferred_teardowns()  # rclpy's default context is initialised once at a time
    rclpy.init(args=None, **init_kwargs)
    node = rclpy.create_node(f"{prefix}_{os.getpid()}" if unique else prefix)
    try:
        yield node
    finally:
        teardown_after_report(node)


def teardown_after_report(node: Any) -> None:
    """Destroy ``node`` and shut rclpy down: once the supervised helper's exit code is reported
    (:func:`~.supervised_cli.defer_teardown`), else now."""
    import rclpy

    def teardown() -> None:
        node.destroy_node()
        rclpy.try_shutdown()

    if not defer_teardown(teardown):
        teardown()
