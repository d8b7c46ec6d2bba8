"""The impedance controller's ``~/status`` as its listeners read it (the stepper, the clients).

The controller publishes a JSON object (``state``, ``fault``, ``phase``, ...) on change,
reliable and transient local with depth 1: a late subscriber gets its current state.
"""
from __future__ import annotations

import json

from .qos import LATCHED

#: How the controller publishes ``~/status``: reliable, transient local, depth 1 (its latest state).
CONTROLLER_STATUS_QOS = LATCHED
#: Controller states that end a running pass (latched until the controller's reset; its
#: transient ``sensor_lost`` either recovers or becomes ``sensor_fault``).
CONTROLLER_FAULT_STATES: tuple[str, ...] = ("fault", "sensor_fault")


def controller_fault(text: str) -> tuple[str, str] | None:
    """(state, reason) when the status ``text`` reports a fault that ends a pass, ("", "") when it
    reports any other state, None when it is not a controller status at all."""
    try:
        st = json.loads(text)
    except ValueError:
        return None
    if not isinstance(st, dict):
        return None
    state = str(st.get("state", ""))
    if state not in CONTROLLER_FAULT_STATES:
        return "", ""
    return state, str(st.get("fault") or "") or "no reason given"


__all__ = ["CONTROLLER_FAULT_STATES", "CONTROLLER_STATUS_QOS", "controller_fault"]
