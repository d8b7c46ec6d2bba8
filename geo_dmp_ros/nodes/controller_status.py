"""The impedance controller's ``~/status`` as its listeners read it (the stepper, the clients).

The controller follows the one convention (:mod:`.status`): ``state`` (its mode), ``reason``
(the latched fault, "" without one) and its own fields ``phase``, ``enabled``, ``retract_done``
and ``rejected``. Its listeners want its current state: they subscribe with
:data:`CONTROLLER_STATUS_QOS` (depth 1), or through :class:`ControllerFaultWatch`, which also
tells a fault that is news from one replayed out of the publisher's history.
"""
from __future__ import annotations

import time
from typing import Callable

from rclpy.node import Node
from std_msgs.msg import String

from .status import CURRENT_STATUS_QOS, parse_status

#: How a listener subscribes to the controller's ``~/status``: its current state.
CONTROLLER_STATUS_QOS = CURRENT_STATUS_QOS
#: Controller states that end a running pass (latched until the controller's reset; its
#: transient ``sensor_lost`` either recovers or becomes ``sensor_fault``).
CONTROLLER_FAULT_STATES: tuple[str, ...] = ("fault", "sensor_fault")


def controller_fault(text: str) -> tuple[str, str] | None:
    """(state, reason) when the status ``text`` reports a fault that ends a pass, ("", "") when it
    reports any other state, None when it is not a status message at all."""
    try:
        st = parse_status(text)
    except ValueError:
        return None
    if st.state not in CONTROLLER_FAULT_STATES:
        return "", ""
    return st.state, st.reason or "no reason given"


#: How long (s) a fault replayed from before the subscription waits for a newer status before it
#: counts: the replay of the publisher's history comes as one burst, newest last.
HISTORY_GRACE_S = 0.3


class ControllerFaultWatch:
    """The controller's current fault as one listener sees it.

    The controller publishes its history (depth 10, transient local); a new depth-1 subscription
    gets the newest of it, but it is taken one message at a time as the replay arrives: an old
    fault, cleared since by ``~/reset_fault``, can reach the callback before the ``running`` that
    followed it (test_cell_restarts: a grind's approach ended on the fault of the grind before).
    So each status is judged by its DDS source timestamp: one published after this watch
    subscribed is news and counts at once; a fault published before counts only once it has stood
    :data:`HISTORY_GRACE_S` without a newer status (and then :attr:`predates` says it was already
    there when the listener came). A status older than the newest seen is ignored. Source
    timestamps come from the publisher's wall clock: across machines, a clock behind this one's
    only delays a new fault by the grace.

    Parameters
    ----------
    node : Node
        The listener (the watch subscribes on it; its executor runs the callback).
    topic : str
        The controller's status topic (e.g. ``/impedance_controller/status``).
    grace : float
        :data:`HISTORY_GRACE_S` (s).
    clock : callable
        Monotonic seconds (tests pass their own).
    on_news : callable, optional
        Called (in the executor's thread) with (state, reason) of a fault, ("", "") of any other
        state, for each status that is news: a listener that must act at once (the stepper ends
        its pass).
    """

    def __init__(self, node: Node, topic: str, grace: float = HISTORY_GRACE_S,
                 clock: Callable[[], float] = time.monotonic,
                 on_news: Callable[[str, str], None] | None = None) -> None:
        self._since_ns = time.time_ns()  # DDS stamps samples with the wall clock
        self._grace, self._clock = grace, clock
        self._newest_ns = -1
        self._fault = ("", "")  # (state, reason) of the newest status, ("", "") when it is not a fault
        self._old = False  # the newest status was published before this watch subscribed
        self._received = 0.0
        self._on_news = on_news
        self.subscription = node.create_subscription(String, topic, self.on_status, CONTROLLER_STATUS_QOS)

    def on_status(self, msg: String, info: dict) -> None:
        """The subscription's callback (``info``: rclpy's MessageInfo, ``source_timestamp`` in ns)."""
        fault = controller_fault(msg.data)
        stamp = int(info.get("source_timestamp") or 0)
        if fault is None or stamp < self._newest_ns:
            return
        self._newest_ns = stamp
        self._fault = fault
        self._old = stamp < self._since_ns
        self._received = self._clock()
        if self._on_news is not None and not self._old:
            self._on_news(*fault)

    def fault_state(self) -> tuple[str, str]:
        """(state, reason) of the controller's fault to act on now, ("", "") while it reports none
        (or while a replayed one may yet be followed by the newer status)."""
        if self._fault[0] and self._old and self._clock() - self._received < self._grace:
            return "", ""
        return self._fault

    def fault(self) -> str:
        """:meth:`fault_state` as a person reads it ("state: reason"), "" while none."""
        state, reason = self.fault_state()
        return f"{state}: {reason}" if state else ""

    @property
    def since(self) -> float:
        """When (``clock`` s) the current status came."""
        return self._received

    @property
    def heard(self) -> bool:
        """Whether any status has come (the controller's history included)."""
        return self._newest_ns >= 0

    @property
    def predates(self) -> bool:
        """Whether the current status was published before this watch subscribed (a fault that
        was there already, not one that happened while the listener watched)."""
        return self._old


__all__ = ["CONTROLLER_FAULT_STATES", "CONTROLLER_STATUS_QOS", "HISTORY_GRACE_S", "ControllerFaultWatch",
           "controller_fault"]
