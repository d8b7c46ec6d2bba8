"""Every node's ``~/status``, one convention.

A ``~/status`` message is a std_msgs/String holding one JSON object:

- ``state``: one lower-case word, the node's state after the event (``idle``, ``running``,
  ``done``, ``fault``, ``refused``, ...; each node documents its own);
- ``reason``: a sentence for a person, what happened ("" when the state says it all);
- any fields of the node's own (the stepper's ``pass`` and final counts, the controller's
  ``fault`` and ``phase``, ...), each documented by its node.

It is published on every change, never periodically, with :data:`STATUS_QOS` (reliable,
transient local, depth 10): a late subscriber gets up to the last 10 messages in order, and the
newest is the node's current state. A listener that only wants the current state subscribes
with :data:`CURRENT_STATUS_QOS` (depth 1; compatible with the publisher). ``state: reason``
(:attr:`Status.text`) is how a status is shown to a person and logged.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from rclpy.node import Node
from std_msgs.msg import String

from .qos import LATCHED, STATUS_HISTORY

#: How every node publishes ``~/status``, and how a listener that wants the story subscribes.
STATUS_QOS = STATUS_HISTORY
#: How a listener that only wants the node's current state subscribes.
CURRENT_STATUS_QOS = LATCHED


@dataclass(frozen=True)
class Status:
    """One ``~/status`` message: ``state``, ``reason`` and the node's own ``fields``."""

    state: str
    reason: str = ""
    fields: dict[str, Any] = field(default_factory=dict)

    @property
    def text(self) -> str:
        """``"state: reason"`` (``"state"`` without a reason): how a person reads it."""
        return f"{self.state}: {self.reason}" if self.reason else self.state

    def get(self, name: str, default: Any = None) -> Any:
        """The node's own field ``name`` (``default`` when absent)."""
        return self.fields.get(name, default)

    def to_json(self) -> str:
        return json.dumps({"state": self.state, "reason": self.reason, **self.fields})

    def __str__(self) -> str:
        return self.text


def parse_status(text: str) -> Status:
    """The :class:`Status` in a ``~/status`` message's ``text``. ValueError when ``text`` is not
    a JSON object with a string ``state``."""
    try:
        obj = json.loads(text)
    except ValueError as exc:
        raise ValueError(f"not a ~/status message (not JSON): {text[:80]!r}") from exc
    if not isinstance(obj, dict) or not isinstance(obj.get("state"), str):
        raise ValueError(f"not a ~/status message (no string 'state'): {text[:80]!r}")
    state, reason = obj.pop("state"), obj.pop("reason", "")
    return Status(state, str(reason) if reason is not None else "", obj)


class StatusPublisher:
    """``~/status`` of ``node``, published the one way (:data:`STATUS_QOS`)."""

    def __init__(self, node: Node, topic: str = "~/status") -> None:
        self._pub = node.create_publisher(String, topic, STATUS_QOS)

    def publish(self, state: str, reason: str = "", **fields: Any) -> Status:
        """Publish ``state``, ``reason`` and the node's own ``fields`` (JSON-serialisable); returns
        the :class:`Status` (for the node's log)."""
        status = Status(state, reason, fields)
        self._pub.publish(String(data=status.to_json()))
        return status


def status_collector(into: list[Status]):
    """A subscription callback that parses each ``~/status`` message into ``into`` (a message
    that does not follow the convention is kept as state ``"?"`` with its text as the reason,
    so nothing said is lost)."""
    def on_status(msg: String) -> None:
        try:
            into.append(parse_status(msg.data))
        except ValueError:
            into.append(Status("?", msg.data))
    return on_status


__all__ = ["CURRENT_STATUS_QOS", "STATUS_QOS", "Status", "StatusPublisher", "parse_status", "status_collector"]
