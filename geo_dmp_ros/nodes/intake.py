"""Subscriptions that a node's own thread reads, instead of one executor callback per message.

The rclpy executor spends about 0.3-0.45 ms of Python on every callback here, so a 1 kHz stream
costs a third of a core before the callback does anything. A subscription in an
:class:`IntakeGroup` is never served by the executor: the thread that needs the data takes the
waiting messages (raw CDR bytes, decoded with :mod:`.cdr`) when it needs them, the DDS history
(its QoS depth) holding what arrived in between, and can block on them with a
:class:`SubscriptionWaiter` (an rcl wait set: no Python runs until a message is there).
"""
from __future__ import annotations

from typing import Any, Sequence

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.subscription import Subscription


class IntakeGroup(CallbackGroup):
    """A callback group the executor never runs: its subscriptions are read by their owner."""

    def can_execute(self, entity: Any) -> bool:
        return False

    def beginning_execution(self, entity: Any) -> bool:
        return False

    def ending_execution(self, entity: Any) -> None:
        pass


class RawIntake:
    """One topic's raw messages, taken by the caller's thread.

    Parameters
    ----------
    node : Node
        The node that owns the subscription (created here, in an :class:`IntakeGroup`).
    msg_type : type
        The topic's message class (matching only; messages arrive as bytes).
    topic : str
        Topic name (relative names resolve in the node's namespace, remaps apply).
    qos : QoSProfile
        Its depth is how many messages may wait between two takes.
    group : IntakeGroup, optional
        Shared group (one is made if not given).
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile,
                 group: IntakeGroup | None = None) -> None:
        self.msg_type = msg_type
        self.subscription: Subscription = node.create_subscription(
            msg_type, topic, lambda _m: None, qos, callback_group=group or IntakeGroup(), raw=True)

    def take(self) -> bytes | None:
        """The oldest waiting message, or None."""
        handle = self.subscription.handle
        with handle:
            taken = handle.take_message(self.msg_type, True)
        return None if taken is None else taken[0]

    def drain(self, limit: int = 10_000) -> list[bytes]:
        """Every waiting message, oldest first (at most ``limit``)."""
        return [data for data, _info in self.drain_info(limit)]

    def drain_info(self, limit: int = 10_000) -> list[tuple[bytes, dict[str, Any]]]:
        """Every waiting message with its rmw message info, oldest first (at most ``limit``).

        The info is rclpy's dict: ``source_timestamp`` and ``received_timestamp`` (ns, system
        clock), ``publication_sequence_number`` (the writer's count, 1 first: a gap is a message
        lost on the way; None where the middleware does not tell)."""
        out: list[tuple[bytes, dict[str, Any]]] = []
        handle = self.subscription.handle
        take, msg_type = handle.take_message, self.msg_type
        with handle:
            while len(out) < limit:
                taken = take(msg_type, True)
                if taken is None:
                    break
                out.append((taken[0], taken[1]))
        return out

    def latest(self) -> bytes | None:
        """The newest waiting message (older ones are dropped), or None."""
        msgs = self.drain()
        return msgs[-1] if msgs else None


class SubscriptionWaiter:
    """Block the calling thread until any of some intake subscriptions has a message.

    Parameters
    ----------
    node : Node
        Whose context the wait set lives in.
    intakes : sequence of RawIntake or Subscription
        What to wait for (subscriptions no executor serves).
    """

    def __init__(self, node: Node, intakes: Sequence[RawIntake | Subscription]) -> None:
        self._context = node.context
        self._subs = [i.subscription if isinstance(i, RawIntake) else i for i in intakes]
        self._wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, self._context.handle)

    def wait(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for a message on any of the subscriptions; True if one is
        there (it stays there for the caller to take)."""
        ws = self._wait_set
        handles = [s.handle for s in self._subs]
        with self._context.handle:
            for h in handles:
                h.__enter__()
            try:
                ws.clear_entities()
                for h in handles:
                    ws.add_subscription(h)
                ws.wait(max(0, int(timeout_s * 1e9)))
                return bool(ws.get_ready_entities("subscription"))
            finally:
                for h in handles:
                    h.__exit__(None, None, None)


__all__ = ["IntakeGroup", "RawIntake", "SubscriptionWaiter"]
