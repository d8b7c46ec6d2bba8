"""How the nodes take parameter changes at run time: validated on set, applied after.

Every node that takes changes registers two callbacks (as ros2/demos does; Jazzy's rclpy has
:meth:`~rclpy.node.Node.add_post_set_parameters_callback`):

- the **on-set** callback (``add_on_set_parameters_callback``) looks at the whole requested
  change and accepts or refuses it, with the reason. It changes nothing the node runs on:
  rclpy may still refuse the change after it (another on-set callback), and only stores the
  values once every one has accepted.
- the **post-set** callback (``add_post_set_parameters_callback``) runs once the values are
  stored (``get_parameter`` returns them) and applies them: swaps in the new configuration,
  resets counters, queues work. It cannot refuse any more. rclpy also calls it for parameters
  declared after it was registered, so the nodes register both callbacks after declaring theirs.

rclpy holds no lock from one to the other, so a node's work (a pass, a playback) may start in
between; each node says in its post-set callback how it guards that. What an on-set callback
had to load to validate (a bag, a CSV) it leaves in a :class:`Pending` slot, so the post-set
callback does not load it again.
"""
from __future__ import annotations

import threading
from typing import Generic, Hashable, TypeVar

V = TypeVar("V")


class Pending(Generic[V]):
    """One value an on-set callback prepared for the post-set callback that follows it.

    The value is kept with the key it was made from (e.g. the file path and topics); the
    post-set callback takes it with the key of the values actually stored, and gets ``None``
    when they differ (another set came in between, or rclpy refused the change after this
    node's on-set callback accepted it), so it never applies a value made for other parameters.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._item: tuple[Hashable, V] | None = None

    def put(self, key: Hashable, value: V) -> None:
        """Keep ``value``, made from ``key`` (replaces what was kept)."""
        with self._lock:
            self._item = (key, value)

    def take(self, key: Hashable) -> V | None:
        """The value kept for ``key`` (and forget it), or ``None`` if none is kept for ``key``."""
        with self._lock:
            item, self._item = self._item, None
        if item is None or item[0] != key:
            return None
        return item[1]


__all__ = ["Pending"]
