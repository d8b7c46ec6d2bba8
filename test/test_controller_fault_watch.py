"""ControllerFaultWatch: the controller's current fault, as a listener that subscribes late sees it.

The controller's ``~/status`` keeps a history (depth 10, transient local). A new subscriber can
take an old, cleared fault out of the replay before the ``running`` that followed it: once, that
ended a grind's approach on the fault of the grind before (test_cell_restarts). The decision is
tested here with the statuses fed in order and a clock of the test's own; the DDS part (source
timestamps, history replay) with a real publisher and subscriber in the test process.
"""
from __future__ import annotations

import time

import pytest
from bag_ros_helpers import Probe
from std_msgs.msg import String

from geo_dmp_ros.nodes.controller_status import HISTORY_GRACE_S, ControllerFaultWatch
from geo_dmp_ros.nodes.status import STATUS_QOS, Status

FAULT = Status("fault", "set-point stream lost: no grind/desired_pose for 64 ms", {"phase": "FAULT"})
RUNNING = Status("running", "", {"phase": "FREE"})


@pytest.fixture()
def probe(ros_domain: int):
    p = Probe(ros_domain, "watch_probe")
    yield p
    p.close()


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def feed(watch: ControllerFaultWatch, status: Status, stamp_ns: int) -> None:
    watch.on_status(String(data=status.to_json()), {"source_timestamp": stamp_ns})


def test_a_replayed_fault_cleared_since_never_counts(probe: Probe) -> None:
    clock, news = Clock(), []
    watch = ControllerFaultWatch(probe.node, "/ctl/status", clock=clock, on_news=lambda *f: news.append(f))
    before = time.time_ns() - 3_000_000_000
    feed(watch, FAULT, before)  # the replay: the old fault first ...
    assert watch.fault() == ""
    clock.t += 0.5 * HISTORY_GRACE_S
    assert watch.fault() == ""
    feed(watch, RUNNING, before + 2_700_000_000)  # ... then the reset that cleared it
    clock.t += 10.0
    assert watch.fault() == "" and not news  # history is no news


def test_a_fault_that_predates_the_listener_counts_after_the_grace(probe: Probe) -> None:
    clock = Clock()
    watch = ControllerFaultWatch(probe.node, "/ctl/status", clock=clock)
    feed(watch, FAULT, time.time_ns() - 1_000_000_000)
    clock.t += 0.9 * HISTORY_GRACE_S
    assert watch.fault() == ""
    clock.t += 0.2 * HISTORY_GRACE_S
    assert watch.fault() == f"fault: {FAULT.reason}" and watch.predates
    assert watch.fault_state() == ("fault", FAULT.reason)


def test_a_fault_published_while_watching_counts_at_once_and_is_news(probe: Probe) -> None:
    clock, news = Clock(), []
    watch = ControllerFaultWatch(probe.node, "/ctl/status", clock=clock, on_news=lambda *f: news.append(f))
    now = time.time_ns()
    feed(watch, RUNNING, now + 1_000)
    feed(watch, FAULT, now + 2_000)
    assert watch.fault() == f"fault: {FAULT.reason}" and not watch.predates
    assert news == [("", ""), ("fault", FAULT.reason)]
    feed(watch, RUNNING, now + 1_500)  # older than the newest seen: ignored
    assert watch.fault() == f"fault: {FAULT.reason}" and len(news) == 2
    feed(watch, RUNNING, now + 3_000)
    assert watch.fault() == "" and news[-1] == ("", "")


def test_over_dds_the_history_gives_the_current_state(probe: Probe) -> None:
    """A real publisher with the controller's QoS: its fault, then the reset's running, then a
    watch made afterwards reads no fault at any moment; a fault published next is read at once."""
    pub = probe.node.create_publisher(String, "/ctl/status", STATUS_QOS)
    pub.publish(String(data=FAULT.to_json()))
    pub.publish(String(data=RUNNING.to_json()))
    news: list[tuple[str, str]] = []
    watch = ControllerFaultWatch(probe.node, "/ctl/status", on_news=lambda *f: news.append(f))
    seen: list[str] = []
    end = time.monotonic() + 1.0 + HISTORY_GRACE_S
    while time.monotonic() < end:
        probe.executor.spin_once(timeout_sec=0.02)
        seen.append(watch.fault())
    assert watch.heard, "the history never arrived"  # the check below would be empty
    assert set(seen) == {""} and watch.predates and news == []
    pub.publish(String(data=FAULT.to_json()))
    assert probe.spin_until(lambda: bool(watch.fault()), 5.0)
    assert watch.fault() == f"fault: {FAULT.reason}" and not watch.predates
    assert news == [("fault", FAULT.reason)]
