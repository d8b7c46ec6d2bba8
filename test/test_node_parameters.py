"""Parameter changes at run time: validated on set, applied after (nodes/parameters.py).

For each node that takes changes (dmp_stepper, impedance_controller, bag_player, demonstrator):
a refused change leaves the node as it was, an accepted one takes effect, and the on-set
callback alone (what rclpy calls before it stores the values, and may still be followed by a
refusal) changes nothing the node runs on.

The nodes are constructed in this process on a fresh default context (on the test's own
ROS_DOMAIN_ID, from the ``ros_domain`` fixture), never spun: ``set_parameters`` calls
the callbacks directly, as the parameter service does. Their signal handlers are put back
afterwards.
"""
from __future__ import annotations

import signal
import time
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402

from geo_dmp_ros.core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration  # noqa: E402
from geo_dmp_ros.core.demonstration import Demonstration  # noqa: E402
from geo_dmp_ros.io.csv_io import write_demo_csv  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: A shipped bag for bag_player (it refuses to start without one).
BAG = ROOT / "bags" / "chamfer" / "edge"


@pytest.fixture()
def construct(ros_domain: int) -> Iterator[Callable[..., Node]]:
    """``construct(factory, *ros_args)``: rclpy initialised with ``ros_args`` (no real-time
    priority for any thread), the node made; destroyed, rclpy shut down and this process's
    SIGINT/SIGTERM handlers restored afterwards."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    made: list[Node] = []

    def make(factory: Callable[[], Node], *ros_args: str) -> Node:
        assert not made, "one node per test"
        rclpy.init(args=["--ros-args", "-p", "thread_priority:=0", *ros_args], domain_id=ros_domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        made.append(factory())
        return made[0]

    try:
        yield make
    finally:
        for node in made:
            node.destroy_node()
        rclpy.try_shutdown()
        for s, handler in saved.items():
            signal.signal(s, handler)


def _wait(cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.02)
    return cond()


def _set(node: Node, **values: object) -> tuple[bool, str]:
    """Set ``values`` atomically as the parameter service does; (successful, reason)."""
    res = node.set_parameters_atomically([Parameter(n, value=v) for n, v in values.items()])
    return res.successful, res.reason


# -- dmp_stepper -------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def demo_csv(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short noise-free chamfer pass as a demonstration CSV (355 samples: learned in ~0.1 s)."""
    style = CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(0.06, 0.06), rest=0.4).noise_free()
    clean = chamfer_demonstration(style=style)[0]
    idx = np.arange(0, len(clean), 20)
    path = tmp_path_factory.mktemp("stepper") / "chamfer.csv"
    write_demo_csv(path, Demonstration(clean.t[idx], clean.p[idx], clean.q[idx], clean.fn[idx]))
    return path


def test_stepper_refused_changes_leave_it_as_it_was(construct, demo_csv: Path, tmp_path: Path) -> None:
    from geo_dmp_ros.nodes.dmp_stepper import DmpStepper

    node = construct(DmpStepper)
    ok, reason = _set(node, method="foo")
    assert not ok and "geo, quat, riemannian" in reason
    ok, reason = _set(node, demo_csv=str(tmp_path / "missing.csv"))
    assert not ok and "demonstration refused" in reason
    ok, reason = _set(node, demo_csv=str(demo_csv), demo_bag=str(BAG))
    assert not ok and "at most one" in reason
    assert (node._method, node._demo, node._job, node._learning, node._learned) == ("geo", None, None, None, None)
    assert node.get_parameter("method").value == "geo" and node.get_parameter("demo_csv").value == ""


def test_stepper_on_set_only_validates_and_post_set_queues(construct, demo_csv: Path) -> None:
    from geo_dmp_ros.nodes.dmp_stepper import DmpStepper

    node = construct(DmpStepper)
    # The on-set callback alone: accepted, the file loaded once, nothing queued or switched.
    res = node._on_set_parameters([Parameter("demo_csv", value=str(demo_csv)), Parameter("method", value="quat")])
    assert res.successful, res.reason
    assert (node._method, node._demo, node._job) == ("geo", None, None)
    # The whole set: the CSV is queued with the new method and learned.
    assert _set(node, demo_csv=str(demo_csv), method="quat") == (True, "")
    # (Learned from the first motion to the last: the pass rests 0.4 s at either end.)
    source = f"CSV {demo_csv} (0.800 s standing still trimmed)"
    assert node._method == "quat" and node._demo is not None and node._demo[1] == source
    assert _wait(lambda: node._learned is not None, 20.0), "the queued CSV was not learned"
    assert (node._learned.method, node._learned.source) == ("quat", source)
    # A new method alone re-learns the current demonstration.
    assert _set(node, method="geo") == (True, "")
    assert _wait(lambda: node._learned.method == "geo", 20.0), "the new method was not learned"


def test_stepper_loads_the_bag_with_the_topics_set_with_it(construct, tmp_path: Path) -> None:
    """The bag and its topic names set together: the on-set callback checks the bag with the new
    names (the ones the post-set callback queues it with), not the stored ones."""
    from geo_dmp_ros.nodes.dmp_stepper import DmpStepper

    node = construct(DmpStepper, "-p", "bag_pose_topic:=/no_such_topic")
    ok, reason = _set(node, demo_bag=str(BAG))
    assert not ok and "demonstration refused" in reason and node._demo is None
    assert _set(node, demo_bag=str(BAG), bag_pose_topic="tool_pose") == (True, "")
    assert node._demo is not None and node._demo[1].startswith(f"bag {BAG} (")


def test_stepper_learns_a_file_from_the_first_motion_to_the_last_unless_told_not_to(construct, demo_csv: Path) -> None:
    from geo_dmp_ros.io.csv_io import read_demo_csv
    from geo_dmp_ros.nodes.dmp_stepper import DmpStepper

    whole = read_demo_csv(demo_csv)
    node = construct(DmpStepper, "-p", "trim_still:=false", "-p", f"demo_csv:={demo_csv}")
    assert node._demo is not None and node._demo[1] == f"CSV {demo_csv}"
    assert node._demo[0].duration == whole.duration
    assert _set(node, trim_still=True, demo_csv="") == (True, "")
    assert _set(node, demo_csv=str(demo_csv)) == (True, "")
    moving = node._demo[0]
    assert node._demo[1] == f"CSV {demo_csv} (0.800 s standing still trimmed)"
    assert moving.t[0] == 0.0 and moving.duration == pytest.approx(whole.duration - 0.8)


# -- impedance_controller ----------------------------------------------------------------------

def test_controller_refused_change_keeps_the_law_and_supervisor(construct) -> None:
    from geo_dmp_ros.nodes.impedance_controller import ImpedanceController

    node = construct(ImpedanceController, "-p", "start_enabled:=false")
    law_before, safety_before, every_before = node.controller.params, node.supervisor.params, node._marker_every
    for values, says in (({"contact_force": 0.2}, "release_force"), ({"workspace_min": [1.5, 0.0, 0.0]}, "workspace"),
                         ({"workspace_max": [1.0, 0.6]}, "3 values"), ({"sensor_recovery": 0.01}, "sensor_recovery")):
        ok, reason = _set(node, **values)
        assert not ok and says in reason, (values, reason)
    assert node.controller.params is law_before and node.supervisor.params is safety_before
    assert node._marker_every == every_before and node.get_parameter("contact_force").value == 2.0


def test_controller_on_set_only_validates_and_post_set_swaps(construct) -> None:
    from geo_dmp_ros.nodes.impedance_controller import ImpedanceController

    node = construct(ImpedanceController, "-p", "start_enabled:=false")
    law_before, safety_before = node.controller.params, node.supervisor.params
    res = node._on_set_parameters([Parameter("max_force", value=55.0), Parameter("setpoint_timeout", value=0.1)])
    assert res.successful, res.reason
    assert node.controller.params is law_before and node.supervisor.params is safety_before
    assert _set(node, max_force=55.0, setpoint_timeout=0.1, marker_rate=12.5) == (True, "")
    assert node.controller.params.max_force == 55.0 and node.supervisor.params.setpoint_timeout == 0.1
    assert node.supervisor.pose.arm_gap == node.supervisor.force.arm_gap == 0.1
    assert node._marker_every == 10  # 125 Hz / 12.5 Hz
    assert node.controller.params.contact_force == law_before.contact_force  # the rest kept


# -- bag_player ---------------------------------------------------------------------------------

def _broken_bag(tmp_path: Path) -> Path:
    """A bag folder whose only file is a truncated copy of BAG's (does not open)."""
    broken = tmp_path / "killed"
    broken.mkdir()
    mcap = next(BAG.glob("*.mcap"))
    (broken / "killed_0.mcap").write_bytes(mcap.read_bytes()[:600])
    return broken


def test_bag_player_refused_change_keeps_the_bag(construct, tmp_path: Path) -> None:
    from geo_dmp_ros.nodes.bag_player import BagPlayer

    node = construct(BagPlayer, "-p", f"bag:={BAG}", "-p", "start_paused:=true")
    info, selected, pubs = node._info, list(node._selected), dict(node._topic_pubs)
    ok, reason = _set(node, bag=str(_broken_bag(tmp_path)))
    assert not ok and reason
    ok, reason = _set(node, topics=["/no_such_topic"])
    assert not ok and reason
    assert node._info is info and node._selected == selected and node._topic_pubs == pubs
    assert node.get_parameter("bag").value == str(BAG)
    # While playing, a change is refused (the playback thread keeps its bag).
    node.play()
    try:
        ok, reason = _set(node, bag=str(BAG))
        assert not ok and "playing" in reason
    finally:
        node._stop.set()
        node._thread.join(5.0)
    assert node._info is info


def test_bag_player_on_set_only_validates_and_post_set_swaps(construct) -> None:
    from geo_dmp_ros.nodes.bag_player import BagPlayer

    node = construct(BagPlayer, "-p", f"bag:={BAG}", "-p", "start_paused:=true", "-p", "topics:=['/tool_pose']")
    assert node._selected == ["/tool_pose"] and list(node._topic_pubs) == ["/tool_pose"]
    info = node._info
    res = node._on_set_parameters([Parameter("topics", value=["/tool_pose", "/ft_sensor/wrench"])])
    assert res.successful, res.reason
    assert node._info is info and node._selected == ["/tool_pose"] and list(node._topic_pubs) == ["/tool_pose"]
    assert _set(node, topics=["/tool_pose", "/ft_sensor/wrench"]) == (True, "")
    assert node._selected == ["/tool_pose", "/ft_sensor/wrench"]
    assert sorted(node._topic_pubs) == ["/ft_sensor/wrench", "/tool_pose"]
    ok, message = node.play()  # the next play plays the new selection
    node._stop.set()
    node._thread.join(5.0)
    assert ok and f"playing {node._info.path}" in message


# -- demonstrator -------------------------------------------------------------------------------

def test_demonstrator_refused_changes_keep_the_walk(construct) -> None:
    from geo_dmp_ros.nodes.demonstrator import Demonstrator

    node = construct(Demonstrator)
    node._count = 2  # two demonstrations made
    config = node._config
    for values, says in (({"speed": 0.0}, "speed"), ({"pass_index": 5}, "pass_index"), ({"part": "teapot"}, "part"),
                         ({"rate": 50.0}, "start-up")):
        ok, reason = _set(node, **values)
        assert not ok and says in reason, (values, reason)
    assert node._busy.acquire(blocking=False)  # as a running demonstration holds it
    try:
        ok, reason = _set(node, n_passes=3)
        assert not ok and "a demonstration is running" in reason
    finally:
        node._busy.release()
    assert node._config is config and node._count == 2 and node.get_parameter("n_passes").value == 5


def test_demonstrator_on_set_only_validates_and_post_set_restarts_the_walk(construct) -> None:
    from geo_dmp_ros.nodes.demonstrator import Demonstrator

    node = construct(Demonstrator)
    node._count = 2
    config = node._config
    res = node._on_set_parameters([Parameter("n_passes", value=3), Parameter("pass_index", value=2)])
    assert res.successful, res.reason
    assert node._config is config and node._count == 2
    assert _set(node, n_passes=3, pass_index=2) == (True, "")
    assert (node._config["n_passes"], node._config["pass_index"], node._count) == (3, 2, 0)
    assert "line 3/3" in node._make_pass(0).description


def test_demonstrator_change_stored_while_a_demonstration_starts_applies_when_it_ends(construct) -> None:
    """The race the post-set callback guards: a demonstration that started after the on-set
    callback accepted keeps its pass and its count; the change comes in when it ends."""
    from geo_dmp_ros.nodes.demonstrator import Demonstrator

    node = construct(Demonstrator)
    config = node._config

    def demonstration_starts(_params: list[Parameter]) -> None:  # runs before the node's post-set
        with node._config_lock:
            assert node._busy.acquire(blocking=False)

    node.add_post_set_parameters_callback(demonstration_starts)
    assert _set(node, seed=7) == (True, "")
    node.remove_post_set_parameters_callback(demonstration_starts)
    assert node._busy.locked() and node._config is config, "applied under a running demonstration"
    node._count += 1  # the demonstration succeeds
    node._finish()
    assert not node._busy.locked()
    assert node._config["seed"] == 7 and node._count == 0 and node._pending_config is None
