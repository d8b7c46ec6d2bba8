"""The cell's QoS profiles, named by what a topic carries (every node builds its QoS here).

- :data:`SENSOR`: the streams (1 kHz state, the set-points, progress): best effort, keep last 5,
  volatile (rclpy's ``qos_profile_sensor_data``), so a late sample is dropped, never queued.
- :data:`LATEST`: a stream read for its newest sample only (polled feedback): best effort,
  depth 1.
- :data:`LATCHED`: a state, a model, a plan or a reference that a late subscriber must still
  get: reliable, transient local, depth 1.
- :data:`STATUS_HISTORY`: a ``~/status`` whose late subscribers see the recent story (the
  stepper, the sequencer): reliable, transient local, depth 10.
- :func:`keep_last` for anything else (a recorder or player that matches what it finds, a probe's
  deep queue).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data


def keep_last(depth: int, *, reliable: bool, latched: bool = False) -> QoSProfile:
    """Keep-last ``depth``, reliable or best effort, transient local (``latched``) or volatile."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def best_effort(depth: int) -> QoSProfile:
    """Keep last ``depth``, best effort, volatile."""
    return keep_last(depth, reliable=False)


def latched(depth: int = 1) -> QoSProfile:
    """Keep last ``depth``, reliable, transient local."""
    return keep_last(depth, reliable=True, latched=True)


SENSOR: QoSProfile = qos_profile_sensor_data
LATEST: QoSProfile = best_effort(1)
LATCHED: QoSProfile = latched(1)
STATUS_HISTORY: QoSProfile = latched(10)
