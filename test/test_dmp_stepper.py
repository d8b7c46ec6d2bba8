"""dmp_stepper: the grind/reference carrier (pure) and the node as its own process.

Each multi-process test runs on its own ROS_DOMAIN_ID (the ``ros_domain`` fixture), discovery
on this machine; the stepper is ``.venv/bin/dmp_stepper`` started with Popen and ended by PID;
an rclpy probe in this process talks to it. Rates are asserted loosely (> 500 set-points/s), never timing precision.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import PoseStamped, WrenchStamped  # noqa: E402
from rcl_interfaces.msg import Parameter as ParameterMsg  # noqa: E402
from rcl_interfaces.msg import ParameterType, ParameterValue  # noqa: E402
from rcl_interfaces.srv import GetParameters, SetParameters  # noqa: E402
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data  # noqa: E402
from scipy.spatial import cKDTree  # noqa: E402
from sensor_msgs.msg import PointCloud2, PointField  # noqa: E402
from std_msgs.msg import Float64, String  # noqa: E402

from bag_ros_helpers import LightProbe, read_log, start_node, stop_process  # noqa: E402
from geo_dmp_ros.core.craftsman import CHAMFER_EXPERIMENT_STYLE, chamfer_demonstration  # noqa: E402
from geo_dmp_ros.core.demonstration import Demonstration  # noqa: E402
from geo_dmp_ros.io.csv_io import write_demo_csv  # noqa: E402
from geo_dmp_ros.nodes import conversions as conv  # noqa: E402
from geo_dmp_ros.nodes.status import STATUS_QOS, Status, parse_status  # noqa: E402
from geo_dmp_ros.nodes.reference_msgs import REFERENCE_FIELDS, REFERENCE_QOS, cloud_to_reference, reference_to_cloud  # noqa: E402

STEPPER = "dmp_stepper"
#: Best effort like the stepper's publishers, but deep: a probe descheduled for a few ms still counts
#: what was sent.
DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)


#: The chamfer experiment's craftsman at 60 mm/s with 0.4 s rests, without sensor noise.
_SHORT_STYLE = CHAMFER_EXPERIMENT_STYLE.replace(feed_speed=(0.06, 0.06), rest=0.4).noise_free()


@pytest.fixture(scope="module")
def chamfer() -> tuple[Demonstration, Demonstration]:
    """(reference: the noise-free 60 mm/s chamfer pass at 200 Hz, the same at 1 kHz for distances)."""
    clean = chamfer_demonstration(style=_SHORT_STYLE)[0]
    idx = np.arange(0, len(clean), 5)
    return Demonstration(clean.t[idx], clean.p[idx], clean.q[idx], clean.fn[idx]), clean


# -- the carrier, no ROS graph -----------------------------------------------------------------

def test_reference_cloud_round_trip(chamfer) -> None:
    ref, _ = chamfer
    stamp = conv.stamp_from_ns(1_700_000_000_123_456_789)
    msg = reference_to_cloud(ref, stamp)
    assert msg.header.frame_id == "world" and msg.width == len(ref) and msg.height == 1
    assert [f.name for f in msg.fields] == list(REFERENCE_FIELDS)
    assert all(f.datatype == PointField.FLOAT64 for f in msg.fields)
    back = cloud_to_reference(msg)
    for a, b in ((back.t, ref.t), (back.p, ref.p), (back.q, ref.q), (back.fn, ref.fn)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)

    # Readers go by name: float32 fields in another order, with padding and an extra field.
    order = ("fn", "qz", "qy", "qx", "qw", "s", "z", "y", "x", "t")
    cols = {"t": ref.t, "x": ref.p[:, 0], "y": ref.p[:, 1], "z": ref.p[:, 2], "qw": ref.q[:, 0], "qx": ref.q[:, 1],
            "qy": ref.q[:, 2], "qz": ref.q[:, 3], "fn": ref.fn, "s": np.arange(len(ref), dtype=float)}
    dtype = np.dtype({"names": list(order), "formats": ["<f4"] * len(order),
                      "offsets": [4 * i + (4 if i > 4 else 0) for i in range(len(order))], "itemsize": 48})
    rec = np.zeros(len(ref), dtype)
    for name in order:
        rec[name] = cols[name]
    alt = PointCloud2(height=1, width=len(ref), point_step=48, row_step=48 * len(ref), is_dense=True,
                      fields=[PointField(name=n, offset=dtype.fields[n][1], datatype=PointField.FLOAT32, count=1)
                              for n in order])
    alt.data = rec.tobytes()
    got = cloud_to_reference(alt)
    np.testing.assert_allclose(got.p, ref.p, atol=1e-6)
    np.testing.assert_allclose(got.q, ref.q, atol=1e-6)


def _cloud_with(ref: Demonstration, **columns: Any) -> PointCloud2:
    data = {"t": ref.t, "x": ref.p[:, 0], "y": ref.p[:, 1], "z": ref.p[:, 2], "qw": ref.q[:, 0],
            "qx": ref.q[:, 1], "qy": ref.q[:, 2], "qz": ref.q[:, 3], "fn": ref.fn}
    data.update(columns)
    return reference_to_cloud(Demonstration(data["t"], np.column_stack([data["x"], data["y"], data["z"]]),
                                            np.column_stack([data["qw"], data["qx"], data["qy"], data["qz"]]),
                                            data["fn"]), conv.stamp_from_ns(0))


def test_reference_cloud_refuses_bad_clouds(chamfer) -> None:
    ref, _ = chamfer
    good = reference_to_cloud(ref, conv.stamp_from_ns(0))
    no_fn = reference_to_cloud(ref, conv.stamp_from_ns(0))
    no_fn.fields = [f for f in no_fn.fields if f.name != "fn"]
    with pytest.raises(ValueError, match="lacks field.*fn"):
        cloud_to_reference(no_fn)
    short = reference_to_cloud(ref, conv.stamp_from_ns(0))
    short.data = bytes(good.data)[:-8]
    with pytest.raises(ValueError, match="bytes"):
        cloud_to_reference(short)
    ints = reference_to_cloud(ref, conv.stamp_from_ns(0))
    ints.fields[0].datatype = PointField.UINT32
    with pytest.raises(ValueError, match="float32 or float64"):
        cloud_to_reference(ints)
    x = ref.p[:, 0].copy()
    x[10] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        cloud_to_reference(_cloud_with(ref, x=x))
    t = ref.t.copy()
    t[20] = t[19]
    with pytest.raises(ValueError, match="strictly increasing"):
        cloud_to_reference(_cloud_with(ref, t=t))
    with pytest.raises(ValueError, match="unit quaternion"):
        cloud_to_reference(_cloud_with(ref, qw=2.0 * ref.q[:, 0]))


# -- the node as its own process ----------------------------------------------------------------



class StepperProbe(LightProbe):
    """The probe plus what the stepper publishes, and an echo of desired_pose into tool_pose (a
    :class:`LightProbe`: it keeps up with 1 kHz on a loaded machine)."""

    def __init__(self, domain: int) -> None:
        super().__init__(domain, "stepper_probe")
        n = self.node
        self.status: list[str] = []
        self.poses: list[tuple[float, np.ndarray]] = []
        self.forces: list[float] = []
        self.progress: list[tuple[float, float]] = []
        self.echo = True
        self.hold_pose: PoseStamped | None = None
        self.last_msg: PoseStamped | None = None
        self.pub_tool = n.create_publisher(PoseStamped, "tool_pose", qos_profile_sensor_data)
        self.pub_ref = n.create_publisher(PointCloud2, "grind/reference", REFERENCE_QOS)
        self.parsed: list[Status] = []  # the same, as parsed
        n.create_subscription(String, f"{STEPPER}/status", self._on_status, STATUS_QOS)
        n.create_subscription(PoseStamped, "grind/desired_pose", self._on_pose, DEEP)
        n.create_subscription(WrenchStamped, "grind/desired_wrench",
                              lambda m: self.forces.append(conv.desired_normal_force(m.wrench)), DEEP)
        n.create_subscription(Float64, "grind/progress", lambda m: self.progress.append((time.monotonic(), m.data)), 50)

    def _on_status(self, msg: String) -> None:
        self.parsed.append(parse_status(msg.data))
        self.status.append(self.parsed[-1].text)

    def _on_pose(self, msg: PoseStamped) -> None:
        p, _ = conv.pose_from_msg(msg.pose)
        self.poses.append((time.monotonic(), p))
        self.last_msg = msg
        if self.echo:
            self.pub_tool.publish(msg)
        elif self.hold_pose is not None:
            self.pub_tool.publish(self.hold_pose)

    def saw(self, prefix: str, contains: str = "", since: int = 0) -> bool:
        return any(s.startswith(prefix) and contains in s for s in self.status[since:])

    def wait_status(self, prefix: str, contains: str = "", timeout: float = 30.0, since: int = 0) -> None:
        if not self.spin_until(lambda: self.saw(prefix, contains, since), timeout):
            raise AssertionError(f"no status {prefix!r} ({contains!r}) within {timeout} s; got {self.status}")

    def _params_call(self, srv_type: Any, name: str, request: Any, timeout: float = 15.0) -> Any:
        client = self.node.create_client(srv_type, f"{STEPPER}/{name}")
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"{name} did not appear"
            fut = client.call_async(request)
            self.executor.spin_until_future_complete(fut, timeout_sec=timeout)
            assert fut.done() and fut.result() is not None, f"{name} did not answer"
            return fut.result()
        finally:
            self.node.destroy_client(client)

    def set_string(self, name: str, value: str) -> Any:
        req = SetParameters.Request(parameters=[ParameterMsg(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value))])
        return self._params_call(SetParameters, "set_parameters", req).results[0]

    def get_string(self, name: str) -> str:
        return self._params_call(GetParameters, "get_parameters", GetParameters.Request(names=[name])).values[0].string_value


@pytest.fixture()
def stepper(tmp_path: Path, request, ros_domain: int):
    """Start ``dmp_stepper`` on the test's domain with its parameters; yields (process, probe)."""
    params = request.param
    log = tmp_path / "dmp_stepper.log"
    resolved = {k: (v(tmp_path) if callable(v) else v) for k, v in params.items()}
    proc = start_node(STEPPER, ros_domain, resolved, log)
    probe = None
    try:
        probe = StepperProbe(ros_domain)
        probe.wait_status("", timeout=30.0)  # the node is up (its first status, latched)
        yield proc, probe
    finally:
        if probe is not None:
            probe.close()
        code = stop_process(proc)
        print(f"\n--- dmp_stepper (exit {code}) ---\n" + read_log(log)[-4000:])
        assert code == 0, f"dmp_stepper exited with {code}"


def _rate_over(times: list[float]) -> float:
    """Set-points per second between 0.3 s after the first and 0.3 s before the last."""
    t = np.asarray(times)
    inner = t[(t > t[0] + 0.3) & (t < t[-1] - 0.3)]
    return (len(inner) - 1) / (inner[-1] - inner[0])


def _csv(demo: Demonstration):
    def make(tmp_path: Path) -> str:
        path = tmp_path / "chamfer.csv"
        write_demo_csv(path, demo)
        return str(path)
    return make


_CLEAN_SHORT = chamfer_demonstration(style=_SHORT_STYLE)[0]


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{"speed": 2.0}], indirect=True)
def test_learns_from_reference_streams_and_completes(stepper, chamfer) -> None:
    proc, probe = stepper
    ref, clean = chamfer
    probe.pub_ref.publish(reference_to_cloud(ref, probe.node.get_clock().now().to_msg()))
    probe.wait_status("idle:", "geo skill learned from grind/reference")
    mark = len(probe.status)
    first = probe.call(f"{STEPPER}/start")
    assert first.success, first.message
    again = probe.call(f"{STEPPER}/start")
    assert not again.success and "already running" in again.message

    # A new reference while running is queued, never swapped in: this one is 5 cm higher.
    shifted = Demonstration(ref.t, ref.p + [0.0, 0.0, 0.05], ref.q, ref.fn)
    probe.pub_ref.publish(reference_to_cloud(shifted, probe.node.get_clock().now().to_msg()))
    probe.wait_status("running:", "queued", timeout=10.0, since=mark)
    probe.wait_status("done:", timeout=30.0, since=mark)
    probe.spin_until(lambda: False, 0.3)  # the final set-points and progress
    assert proc.poll() is None
    # The pass's own statuses carry its number; how it ended carries its counts.
    number = int(first.message.split()[2].rstrip(":"))
    mine = [st for st in probe.parsed if st.get("pass") == number]
    assert [st.state for st in mine] == ["running", "done"], [st.text for st in mine]
    done = mine[-1]
    assert done.reason.startswith(f"pass {number}: geo pass complete")
    # The probe's best-effort queue misses what a busy machine makes it miss (in one suite run
    # 19 %, while the stepper learned the queued reference beside its stream); it also gets the
    # final zero-force set-points. What it received must be the stepper's count, give or take that.
    n = done.get("setpoints")
    assert n > 1000 and 0.5 * n < len(probe.poses) <= n + 100, (n, len(probe.poses))
    assert done.get("progress") == pytest.approx(1.0, abs=1e-3)
    assert done.get("seconds") > 0.5 and done.get("missed_periods") >= 0 and done.get("max_late_us") >= 0

    times = [t for t, _ in probe.poses]
    positions = np.array([p for _, p in probe.poses])
    assert len(times) > 1000
    assert _rate_over(times) > 500.0
    assert probe.progress[-1][1] == pytest.approx(1.0, abs=1e-9)
    dist, _ = cKDTree(clean.p).query(positions)
    assert dist.max() < 1e-3, f"set-points leave the reference path by {dist.max() * 1e3:.2f} mm"
    assert 10.0 < max(probe.forces) <= 60.0
    assert probe.forces[-1] == 0.0, "the stream must end with zero desired force"
    # After the pass the queued reference is learned and used by the next start.
    probe.wait_status("idle:", "geo skill learned from grind/reference", since=mark)
    n_before = len(probe.poses)
    assert probe.call(f"{STEPPER}/start").success
    assert probe.spin_until(lambda: len(probe.poses) > n_before + 300, 10.0)
    stop = probe.call(f"{STEPPER}/stop")
    assert stop.success and "stopped at progress" in stop.message
    probe.wait_status("idle:", "stopped by ~/stop", timeout=10.0, since=mark)
    probe.spin_until(lambda: False, 0.2)
    second = np.array([p for _, p in probe.poses[n_before:]])
    assert np.all(np.abs(second[:, 2] - 0.05 - ref.p[0, 2]) < 0.01), "the second pass follows the queued reference"
    assert probe.forces[-1] == 0.0
    assert not probe.call(f"{STEPPER}/stop").success  # nothing runs any more


def _start_csv_pass_past(probe: StepperProbe, progress: float) -> int:
    """Once the skill from the CSV is learned, start a pass and spin until it is past
    ``progress``; returns the status count before the start."""
    probe.wait_status("idle:", "geo skill learned from CSV")
    mark = len(probe.status)
    assert probe.call(f"{STEPPER}/start").success
    assert probe.spin_until(lambda: bool(probe.progress) and probe.progress[-1][1] > progress, 20.0)
    return mark


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{"speed": 2.0, "demo_csv": _csv(_CLEAN_SHORT)}], indirect=True)
def test_phase_stops_while_the_robot_is_held(stepper) -> None:
    _, probe = stepper
    mark = _start_csv_pass_past(probe, 0.25)
    # The robot is held: tool_pose stays at the last set-point for 1 s.
    t_hold = time.monotonic()
    probe.hold_pose = probe.last_msg
    probe.echo = False
    probe.spin_until(lambda: False, 1.0)
    t_release = time.monotonic()
    probe.echo = True
    during = [v for t, v in probe.progress if t_hold + 0.3 < t < t_release]
    at_hold = [v for t, v in probe.progress if t <= t_hold][-1]
    n_during = len([t for t, _ in probe.poses if t_hold < t < t_release])
    assert during and n_during > 500, "the stream goes on while the robot is held"
    assert max(during) - at_hold < 0.015, f"progress ran on while held: {at_hold:.3f} -> {max(during):.3f}"
    assert max(during) - min(during) < 0.003
    probe.wait_status("done:", timeout=20.0, since=mark)
    probe.spin_until(lambda: False, 0.3)  # the last progress message
    assert probe.progress[-1][1] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{"speed": 2.0, "demo_csv": _csv(_CLEAN_SHORT)}], indirect=True)
def test_phase_holds_while_no_tool_pose_comes(stepper) -> None:
    """A stalled driver (no tool_pose at all, not a held robot): the stream goes on, the
    set-point stands still from pose_hold_after (12 ms) on, and the pass resumes with the poses."""
    _, probe = stepper
    mark = _start_csv_pass_past(probe, 0.25)
    t_stop = time.monotonic()
    probe.hold_pose = None
    probe.echo = False  # no tool_pose from here
    assert probe.spin_until(lambda: time.monotonic() > t_stop + 1.0, 2.0)  # the stall: 1 s without tool_pose
    t_resume = time.monotonic()
    probe.echo = True
    held = np.array([p for t, p in probe.poses if t_stop + 0.2 < t < t_resume])
    assert len(held) > 300, "the stream goes on without tool_pose"
    assert np.ptp(held, axis=0).max() == 0.0, f"the set-point moved while no tool_pose came: {np.ptp(held, axis=0)}"
    probe.wait_status("done:", timeout=20.0, since=mark)
    done = [st for st in probe.parsed[mark:] if st.state == "done"][-1]
    assert done.get("pose_holds") >= 1 and done.get("held_periods") > 300, done.text
    assert "the phase held" in done.reason and "without a new tool_pose" in done.reason, done.reason
    assert probe.spin_until(lambda: probe.progress[-1][1] == pytest.approx(1.0, abs=1e-9), 5.0)


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{}], indirect=True)
def test_start_refused_without_a_skill(stepper) -> None:
    _, probe = stepper
    assert probe.saw("idle:", "no skill")
    resp = probe.call(f"{STEPPER}/start")
    assert not resp.success and "no skill learned" in resp.message
    probe.wait_status("refused:", "no skill learned", timeout=5.0)
    assert not probe.call(f"{STEPPER}/stop").success
    assert not probe.poses


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{"method": "classical", "demo_csv": _csv(_CLEAN_SHORT)}], indirect=True)
def test_method_parameter_is_range_checked(stepper) -> None:
    _, probe = stepper
    probe.wait_status("refused:", "method 'classical' refused", timeout=10.0)
    assert probe.get_string("method") == "geo"
    probe.wait_status("idle:", "geo skill learned")
    result = probe.set_string("method", "foo")
    assert not result.successful and "geo, quat, riemannian" in result.reason
    assert probe.get_string("method") == "geo"
    # A valid change re-learns the demonstration with that method; the time-based baseline runs.
    mark = len(probe.status)
    assert probe.set_string("method", "quat").successful
    probe.wait_status("idle:", "quat skill learned", timeout=40.0, since=mark)
    assert probe.call(f"{STEPPER}/start").success
    assert probe.spin_until(lambda: len(probe.poses) > 1500, 10.0)
    assert _rate_over([t for t, _ in probe.poses]) > 500.0
    assert probe.call(f"{STEPPER}/stop").success
    probe.spin_until(lambda: False, 0.2)
    assert probe.forces[-1] == 0.0
    assert probe.saw("idle:", "stopped by ~/stop", since=mark)


@pytest.mark.cell
@pytest.mark.parametrize("stepper", [{"speed": 2.0, "max_force": 10.0, "demo_csv": _csv(_CLEAN_SHORT)}],
                         indirect=True)
def test_a_refused_set_point_stops_the_stream_and_is_never_published(stepper) -> None:
    _, probe = stepper
    probe.wait_status("idle:", "geo skill learned from CSV")
    mark = len(probe.status)
    assert probe.call(f"{STEPPER}/start").success  # the pass presses with up to 22 N
    probe.wait_status("fault:", "above max_force 10 N", timeout=20.0, since=mark)
    probe.spin_until(lambda: False, 0.3)
    assert probe.forces, "the pass started before its force rose above 10 N"
    assert max(probe.forces) <= 10.0
    assert probe.forces[-1] == 0.0
    n = len(probe.poses)
    probe.spin_until(lambda: False, 0.3)
    assert len(probe.poses) == n, "streaming went on after the fault"
    assert probe.call(f"{STEPPER}/start").success  # a fault ends the pass, not the node
    assert probe.call(f"{STEPPER}/stop").success


def test_bench_stream_statistics() -> None:
    from geo_dmp_ros.bench.measure import cpu_seconds, stream_stats

    t = list(np.arange(0, 1000) * 1_000_000)
    t[500:] = [v + 7_000_000 for v in t[500:]]  # one 8 ms gap
    st = stream_stats(t, 0.001)
    assert st["n"] == 1000 and st["max_gap_ms"] == pytest.approx(8.0) and st["gaps_over_5ms"] == 1
    assert st["deviation_us"]["p50"] == pytest.approx(0.0) and st["deviation_us"]["max"] == pytest.approx(7000.0)
    assert st["mean_hz"] == pytest.approx(999 / 1.006)
    with pytest.raises(ValueError, match="at least 2"):
        stream_stats([5], 0.001)
    assert cpu_seconds() > 0.0
