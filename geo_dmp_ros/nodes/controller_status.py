"""The impedance controller's ``~/status`` as its listeners read it (the stepper, the clients).

The controller follows the one convention (:mod:`.status`): ``state`` (its mode), ``reason``
(the latched fault, "" without one) and its own fields ``phase``, ``enabled``, ``retract_done``
and ``rejected``. Its listeners want its current state: they subscribe with
:data:`CONTROLLER_STATUS_QOS` (depth 1).
"""
from __future__ import annotations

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


__all__ = ["CONTROLLER_FAULT_STATES", "CONTROLLER_STATUS_QOS", "controller_fault"]
