"""The cell's QoS profiles (nodes/qos.py): what each name promises, and every profile in the
package built there (no ad-hoc QoSProfile(...) elsewhere)."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

pytest.importorskip("rclpy")
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy  # noqa: E402

from geo_dmp_ros.nodes import qos  # noqa: E402

PACKAGE = Path(__file__).resolve().parents[1] / "geo_dmp_ros"


@pytest.mark.parametrize("profile, depth, reliability, durability", [
    (qos.SENSOR, 5, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
    (qos.LATEST, 1, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
    (qos.LATCHED, 1, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
    (qos.STATUS_HISTORY, 10, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
    (qos.best_effort(64), 64, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.VOLATILE),
    (qos.latched(50), 50, ReliabilityPolicy.RELIABLE, DurabilityPolicy.TRANSIENT_LOCAL),
    (qos.keep_last(5, reliable=True), 5, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE),
])
def test_each_profile_is_what_its_name_says(profile, depth, reliability, durability) -> None:
    assert profile.history == HistoryPolicy.KEEP_LAST and profile.depth == depth
    assert profile.reliability == reliability and profile.durability == durability


def test_profiles_are_built_in_one_place() -> None:
    ad_hoc = [f"{f.relative_to(PACKAGE)}:{n}" for f in sorted(PACKAGE.rglob("*.py")) if f.name != "qos.py"
              for n, line in enumerate(f.read_text().splitlines(), 1)
              if re.search(r"QoSProfile\(|qos_profile_sensor_data", line)]
    assert not ad_hoc, f"QoS built outside nodes/qos.py: {ad_hoc}"
