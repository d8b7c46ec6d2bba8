"""The one ``~/status`` convention (geo_dmp_ros.nodes.status): the message form, its parsing,
and that every node publishes its status through it."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from geo_dmp_ros.nodes.controller_status import controller_fault
from geo_dmp_ros.nodes.status import CURRENT_STATUS_QOS, STATUS_QOS, Status, parse_status

NODES = Path(__file__).resolve().parents[1] / "geo_dmp_ros" / "nodes"


def test_a_status_round_trips_with_its_fields() -> None:
    st = Status("done", "pass 3: geo pass complete", {"pass": 3, "setpoints": 1200, "missed_periods": 0})
    text = st.to_json()
    assert json.loads(text) == {"state": "done", "reason": "pass 3: geo pass complete", "pass": 3,
                                "setpoints": 1200, "missed_periods": 0}
    back = parse_status(text)
    assert back == st and back.get("pass") == 3 and back.get("absent", "x") == "x"
    assert back.text == str(back) == "done: pass 3: geo pass complete"
    assert Status("idle").text == "idle" and parse_status('{"state": "idle"}').reason == ""


@pytest.mark.parametrize("text", ["idle: waiting", "[1, 2]", '{"reason": "no state"}', '{"state": 3}', ""])
def test_a_message_off_the_convention_is_refused_with_why(text: str) -> None:
    with pytest.raises(ValueError, match="not a ~/status message"):
        parse_status(text)


def test_controller_faults_are_read_from_the_convention() -> None:
    assert controller_fault(Status("fault", "no contact within 30 mm", {"phase": "FAULT"}).to_json()) == (
        "fault", "no contact within 30 mm")
    assert controller_fault(Status("sensor_fault").to_json()) == ("sensor_fault", "no reason given")
    assert controller_fault(Status("running", "", {"phase": "PRESS"}).to_json()) == ("", "")
    assert controller_fault("state fault") is None


def test_qos_history_for_publishers_latest_for_listeners() -> None:
    assert STATUS_QOS.depth == 10 and CURRENT_STATUS_QOS.depth == 1
    for q in (STATUS_QOS, CURRENT_STATUS_QOS):  # a listener of either kind matches the publisher
        assert q.reliability == STATUS_QOS.reliability and q.durability == STATUS_QOS.durability


def test_every_node_publishes_its_status_through_the_convention() -> None:
    """No node builds a ``~/status`` publisher of its own; each one that reports state uses
    StatusPublisher."""
    own = re.compile(r"create_publisher\([^)]*[\"']~/status[\"']")
    users = []
    for path in sorted(NODES.glob("*.py")):
        src = path.read_text()
        assert not own.search(src), f"{path.name} publishes ~/status on its own"
        if "StatusPublisher(self" in src:
            users.append(path.stem)
    assert users == ["demonstrator", "dmp_stepper", "grind_sequencer", "impedance_controller", "surface_encoder",
                     "trajectory_generator"]
