"""The cell report: transients counted in the simulation's own time; over the pass, the real-time
factor, the set-point gaps and the executed tool point's lateral deviation from the set-points' path
(a synthetic execution bag with exactly known numbers); failed grinds listed."""
from __future__ import annotations

import json

import numpy as np
import pytest

from geo_dmp_ros.experiments import pass_metrics as pm
from geo_dmp_ros.experiments.cell_report import (FORCE_FILTER_S, Streams, contact_intervals, grind_metrics, grinding_mask,
                                                   moving_average)
from geo_dmp_ros.io.bag_writer import BagWriter, default_typestore


def _streams(rtf: float | None) -> Streams:
    """A 10 s recording pressing 20 N from t = 2 s; the clock (if any) runs at ``rtf``."""
    t = np.arange(0.0, 10.0, 0.001)
    fn_des = np.where(t >= 2.0, 20.0, 0.0)
    fn = np.where(t >= 2.0, 19.0, 0.0)
    t_clock = np.arange(0.0, 10.0, 0.008) if rtf is not None else np.zeros(0)
    sim = 100.0 + rtf * t_clock if rtf is not None else np.zeros(0)
    empty3 = np.zeros((0, 3))
    return Streams(t, np.zeros((len(t), 3)), np.tile([1.0, 0, 0, 0], (len(t), 1)), t, fn, t, empty3, t, fn_des,
                   np.zeros(0), t_clock, sim)


def test_sim_time_follows_the_recorded_clock() -> None:
    s = _streams(0.5)
    assert np.isclose(s.real_time_factor, 0.5)
    assert np.allclose(s.sim_time(np.array([0.0, 4.0, 9.992])), [100.0, 102.0, 104.996])
    # Just outside the clock's ticks: extrapolated at its rate, not clamped.
    assert np.isclose(s.sim_time(np.array([9.996]))[0], 104.998)
    assert np.isnan(_streams(None).real_time_factor)
    assert np.allclose(_streams(None).sim_time(np.array([1.5])), [1.5])  # no clock: bag time


def test_settle_window_is_counted_in_simulated_time() -> None:
    """0.5 simulated seconds at a real-time factor of 0.5 are 1 s of the bag."""
    for rtf, settled_from in ((None, 2.5), (1.0, 2.5), (0.5, 3.0), (0.25, 4.0)):
        s = _streams(rtf)
        mask = grinding_mask(s.t_wrench, s, 3.0, settle_s=0.5)
        first = s.t_wrench[np.argmax(mask)]
        assert abs(first - settled_from) < 0.01, (rtf, first)
        assert mask[s.t_wrench > settled_from + 0.01].all()


# --- A synthetic execution bag with exactly known clock, set-point stamps and tool path --------
#
# Times in integer microseconds of the bag (the clock's first tick is the bag's first message).
#   clock          every 8 ms over 0-12 s; simulated time runs at 1.0, then 0.95 from 2 s to 10 s,
#                  then 1.0 again: RTF 0.95 over the pass, (111.6 - 100) / 12 over the bag.
#   set-points     grind/desired_pose + grind/desired_wrench stamped every 1 ms from 1 s to 11 s,
#                  received 0.2 ms later; stamps 5.001-5.002 s and 7.001-7.009 s never arrive (gaps
#                  of 3 and 10 ms); stamps 6.000-6.004 s arrive together at 6.0046 s (a 5.4 ms gap
#                  in receive times only). 20 N commanded from 1.9 s to 10.1 s. The path is a
#                  counter-clockwise arc of radius 50 mm at 20 mm/s, tool axis straight down.
#   ft_sensor      19 N measured from 2 s to 10 s (1 kHz, received on the set-points' grid).
#   sim/tool_pose  125 Hz; 30 ms behind the set-points along the arc, 0.3 mm (before 6 s) and then
#                  0.6 mm outside it (to the right of the feed), 0.2 mm above it.
# Grinding: set-points received 2.0002-10.0002 s (stamps 2.000-10.000 s); 1000 poses in contact.

T0_NS = 1_700_000_000 * 10**9
CENTER, RADIUS, SPEED, LAG = np.array([0.6, 0.0, 0.1]), 0.05, 0.02, 0.030
MISSING_MS = {5001, 5002, *range(7001, 7010)}
BURST_MS, BURST_RECV_US = range(6000, 6005), 6_004_600
DOWN = (0.0, 1.0, 0.0, 0.0)  # wxyz: the tool's z axis along world -z


def _sim_us(t_us: int, rtf: float) -> float:
    """Simulated time (us) at bag time t_us: 1.0 before 2 s and after 10 s, ``rtf`` between."""
    if t_us <= 2_000_000:
        return 100e6 + t_us
    if t_us <= 10_000_000:
        return 102e6 + rtf * (t_us - 2_000_000)
    return 102e6 + rtf * 8e6 + (t_us - 10_000_000)


def _arc(tau_s: float, outward: float = 0.0, up: float = 0.0) -> np.ndarray:
    th = SPEED * tau_s / RADIUS
    return CENTER + np.array([(RADIUS + outward) * np.cos(th), (RADIUS + outward) * np.sin(th), up])


def _write_execution_bag(path, rtf: float = 0.95, clock: bool = True, dip_ms: range = range(0)):
    store = default_typestore()
    T = store.types
    Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
    V, P, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Quaternion"]

    def stamp(ns: int):
        return Time(sec=ns // 10**9, nanosec=ns % 10**9)

    def pose(ns: int, p, q=DOWN) -> bytes:
        msg = T["geometry_msgs/msg/PoseStamped"](Header(stamp(ns), "world"), T["geometry_msgs/msg/Pose"](
            P(*map(float, p)), Q(x=q[1], y=q[2], z=q[3], w=q[0])))
        return store.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped")

    def wrench(ns: int, fz: float) -> bytes:
        msg = T["geometry_msgs/msg/WrenchStamped"](Header(stamp(ns), "tool"), T["geometry_msgs/msg/Wrench"](
            V(0.0, 0.0, fz), V(0.0, 0.0, 0.0)))
        return store.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped")

    us = 1000  # ns per us
    with BagWriter(path) as bag:
        ch = {name: bag.add_topic(name, kind) for name, kind in (
            ("clock", "rosgraph_msgs/msg/Clock"), ("grind/desired_pose", "geometry_msgs/msg/PoseStamped"),
            ("grind/desired_wrench", "geometry_msgs/msg/WrenchStamped"), ("ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped"),
            ("sim/tool_pose", "geometry_msgs/msg/PoseStamped"))}
        if clock:
            for t_us in range(0, 12_000_001, 8000):
                sim_ns = int(round(_sim_us(t_us, rtf) * us))
                bag.write(ch["clock"], store.serialize_cdr(T["rosgraph_msgs/msg/Clock"](stamp(sim_ns)), "rosgraph_msgs/msg/Clock"),
                          T0_NS + t_us * us)
        else:  # the bag must still start at 0 s
            bag.write(ch["ft_sensor/wrench"], wrench(T0_NS, 0.0), T0_NS)
        for k in range(1000, 11001):  # set-points, stamp k ms
            if k in MISSING_MS:
                continue
            st_ns = T0_NS + k * 10**6
            recv = T0_NS + (BURST_RECV_US if k in BURST_MS else k * 1000 + 200) * us
            bag.write(ch["grind/desired_pose"], pose(st_ns, _arc(k * 1e-3)), recv)
            bag.write(ch["grind/desired_wrench"], wrench(st_ns, 20.0 if 1900 <= k <= 10100 else 0.0), recv)
        for k in range(1500, 10501):  # F/T: fn = -force.z
            ns = T0_NS + (k * 1000 + 200) * us
            pressing = 2000 <= k <= 10000 and k not in dip_ms
            bag.write(ch["ft_sensor/wrench"], wrench(ns, -19.0 if pressing else 0.0), ns)
        for j in range(0, 1126):  # ground truth, 125 Hz from 1.5002 s
            t_us = 1_500_200 + 8000 * j
            out = 0.3e-3 if t_us < 6_000_000 else 0.6e-3
            bag.write(ch["sim/tool_pose"], pose(T0_NS + t_us * us, _arc(t_us * 1e-6 - LAG, out, 0.2e-3)), T0_NS + t_us * us)
    return path


@pytest.fixture(scope="module")
def slow_bag(tmp_path_factory):
    return _write_execution_bag(tmp_path_factory.mktemp("bags") / "slow")


@pytest.fixture(scope="module")
def slow(slow_bag):
    return grind_metrics(slow_bag, "curved")[0]


def test_real_time_factor_over_the_pass_from_the_recorded_clock(slow) -> None:
    m = slow
    assert m["pass"]["window_s"] == pytest.approx([2.0002, 10.0002], abs=1e-9)
    assert m["real_time_factor_pass"] == pytest.approx(0.95, abs=1e-9)
    assert m["real_time_factor"] == pytest.approx(11.6 / 12.0, abs=1e-9)  # the whole bag
    assert m["representative"] is False
    assert "slower than real time" in m["representative_reason"] and "0.950" in m["representative_reason"]


def test_setpoint_gaps_over_the_pass_by_stamp_and_by_receive_time(slow) -> None:
    m = slow
    st, rc = m["pass"]["setpoints_stamped"], m["pass"]["setpoints_received"]
    n = 8001 - len(MISSING_MS)  # stamps 2.000-10.000 s
    assert st["n"] == rc["n"] == n == 7990
    assert st["gaps_over_limit"] == 2  # 3 ms and 10 ms: what the recorder holds of the stepper's stream
    assert st["missing_periods"] == 2 + 9
    assert st["max_gap_ms"] == pytest.approx(10.0, abs=1e-6)
    assert st["mean_hz"] == pytest.approx((n - 1) / 8.0, abs=1e-6)
    assert rc["gaps_over_limit"] == 3  # and the 5.4 ms of the late burst, which the stamps do not have
    assert rc["max_gap_ms"] == pytest.approx(10.0, abs=1e-6)
    assert rc["mean_hz"] == pytest.approx((n - 1) / 8.0, abs=1e-6)


def test_lateral_deviation_of_the_executed_point_from_the_setpoint_path(slow) -> None:
    m = slow
    d = m["path_deviation_mm"]
    assert d["samples"] == 1000  # 500 at 0.3 mm, 500 at 0.6 mm outside; the 30 ms lag is along the path
    # To within the chord of the set-points' arc: its sagitta is 0.0001 mm across the 10 ms gap.
    assert d["lateral"]["rms"] == pytest.approx(np.sqrt((0.3**2 + 0.6**2) / 2), abs=2e-6)
    assert d["lateral"]["max"] == pytest.approx(0.6, abs=1.5e-4)
    assert d["lateral"]["mean"] == pytest.approx(0.45, abs=2e-6)  # outward = right of this feed
    assert d["normal"]["rms"] == pytest.approx(0.2, abs=2e-6) and d["normal"]["mean"] == pytest.approx(-0.2, abs=2e-6)
    assert d["distance"]["rms"] == pytest.approx(np.sqrt((0.13 + 0.40) / 2), abs=2e-6)
    assert d["distance"]["max"] == pytest.approx(np.sqrt(0.40), abs=1.5e-4)
    assert d["lateral_rms_within_target"] is True  # 0.474 <= 0.5


def test_representative_at_real_time_and_unknown_without_a_clock(tmp_path) -> None:
    m, _ = grind_metrics(_write_execution_bag(tmp_path / "rt", rtf=1.0), "curved")
    assert m["real_time_factor_pass"] == pytest.approx(1.0, abs=1e-9)
    assert m["representative"] is True and m["representative_reason"] == ""
    m, _ = grind_metrics(_write_execution_bag(tmp_path / "noclock", clock=False), "curved")
    assert np.isnan(m["real_time_factor_pass"]) and m["representative"] is None
    assert m["pass"]["setpoints_stamped"]["gaps_over_limit"] == 2  # the set-points are still measured


def test_lateral_is_across_the_path_and_the_tool_axis() -> None:
    """A straight pass along x with the tool leaning 30 degrees about the feed: a 1 mm offset in
    y is partly across the path and partly along the tool axis."""
    path = np.stack([np.linspace(0.0, 0.1, 101), np.zeros(101), np.zeros(101)], axis=1)
    c, s30 = np.cos(np.radians(30)), np.sin(np.radians(30))
    axes = np.tile([0.0, s30, -c], (101, 1))
    x = np.array([[0.05, 1e-3, 0.0], [0.0503, 0.0, -1e-3]])
    dev = pm.path_deviation(x, path, axes)
    assert np.allclose(dev["lateral"], [-c * 1e-3, s30 * 1e-3], atol=1e-12)
    assert np.allclose(dev["normal"], [s30 * 1e-3, c * 1e-3], atol=1e-12)
    assert np.allclose(dev["distance"], [1e-3, 1e-3], atol=1e-12)
    assert np.allclose(dev["arc"], [0.05, 0.0503], atol=1e-12)


def test_force_plot_filter_and_contact_intervals(slow_bag) -> None:
    """What the report's force plot draws: the measured force through a centred (zero-phase)
    moving average, and the grinding intervals shaded."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 2.0, 0.001)
    step = np.where(t >= 1.0, 20.0, 0.0)
    noisy = step + rng.normal(0.0, 2.0, len(t))
    smooth = moving_average(t, noisy)
    n = int(np.count_nonzero(np.abs(t - 1.0) <= FORCE_FILTER_S / 2))  # samples in a window (25)
    flat = (np.abs(t - 1.0) > FORCE_FILTER_S)
    assert np.std((smooth - step)[flat]) == pytest.approx(2.0 / np.sqrt(n), rel=0.15)  # the 1 kHz noise averaged out
    clean = moving_average(t, step)
    assert np.allclose(clean[flat], step[flat])  # no lag: the step stays where it is
    i = int(np.searchsorted(t, 1.0))  # the step's first sample: the two around it are half-way, symmetrically
    assert clean[i - 1] == pytest.approx(20.0 * (n // 2) / n) and clean[i - 1] + clean[i] == pytest.approx(20.0)
    assert np.allclose(moving_average(t[::-1] * -1.0, step[::-1])[::-1], clean)  # symmetric in time
    assert np.allclose(moving_average(t[::-1], step[::-1])[::-1], clean)  # samples out of order
    # The synthetic execution: 19 N measured from 2 s to 10 s, 20 N commanded from 1.9 s to 10.1 s.
    _, s = grind_metrics(slow_bag, "curved")
    spans = contact_intervals(s.t_wrench, grinding_mask(s.t_wrench, s, 3.0))
    assert spans.shape == (1, 2) and np.allclose(spans[0], [2.0002, 10.0002], atol=1e-9)
    mask = (t > 0.2) & (t < 0.5) | (t > 0.52) & (t < 0.8) | (t > 1.2) & (t < 1.4)  # a 20 ms bounce, then a new pass
    assert np.allclose(contact_intervals(t, mask), [[0.201, 0.799], [1.201, 1.399]], atol=1e-9)
    assert contact_intervals(t, np.zeros(len(t), bool)).shape == (0, 2)


def test_report_lists_failed_grinds_and_flags_unrepresentative_ones(slow_bag, tmp_path) -> None:
    from geo_dmp_ros.cli.main import main

    out = tmp_path / "report"
    reason = "geo-dmp grind: error: the grind did not run to its end: fault: tracking error 12 mm | stopped"
    assert main(["report", "--out", str(out), "--grinds", str(slow_bag), "--failed", f"between_lines={reason}",
                 "--failed", "chamfer_quat="]) == 0
    md = (out / "report.md").read_text()
    summary = md.split("## Summary")[1].split("\n## ")[0]
    rows = {line.split(" | ")[0].strip("| "): line for line in summary.splitlines() if line.startswith("| ")}
    assert rows["slow"].startswith("| slow | 0.950 | 2 | 8.0 | ") and rows["slow"].endswith(" | no |")
    assert "0.474 / 0.600 (met)" in rows["slow"]
    assert "failed: geo-dmp grind: error: the grind did not run to its end: fault: tracking error 12 mm \\| stopped" in rows["between_lines"]
    assert "failed: did not complete" in rows["chamfer_quat"]
    assert "**slow**: not representative: the simulation ran slower than real time" in md
    assert "## Failed grinds" in md and f"- **between_lines**: {reason}" in md
    doc = json.loads((out / "report.json").read_text())
    assert doc["failed"] == {"between_lines": reason, "chamfer_quat": "did not complete"}
    assert doc["grinds"]["slow"]["representative"] is False
    assert doc["grinds"]["slow"]["real_time_factor_pass"] == pytest.approx(0.95, abs=1e-9)
    # Every grind failed: still a report, listing them.
    assert main(["report", "--out", str(tmp_path / "none"), "--failed", "across=did not complete"]) == 0
    assert "| across | - |" in (tmp_path / "none" / "report.md").read_text()
    assert main(["report", "--out", str(tmp_path / "bad"), "--failed", "no-reason-separator"]) == 2


def test_report_shows_what_the_grinds_removed_and_the_chamfer_quality(tmp_path, capsys) -> None:
    """--removal NAME=DIR and --chamfer-quality DIR: their figures in report.md and report.json."""
    from geo_dmp_ros.cli.main import main
    from geo_dmp_ros.core.demonstration import Demonstration
    from geo_dmp_ros.core.parts import get_freeform_part
    from geo_dmp_ros.experiments import removal as rx

    part = get_freeform_part("coated")
    xc, yc, _ = part.center
    y = np.linspace(-0.1, 0.1, 400)  # one pass across both halves at 20 mm/s, 18 N
    pts = part.point(np.full_like(y, xc + 0.05), yc + y)
    demo = Demonstration.from_arrays(np.arange(len(y)) * 0.0005 / 0.02, pts,
                                     part.design_orientation(pts[:, 0], pts[:, 1], (0.0, 1.0, 0.0)), np.full(len(y), 18.0))
    hmap = rx.removal_map("coated", cell=0.002)
    box = rx.box_region(hmap, xc + 0.045, yc - 0.09, xc + 0.055, yc + 0.09)
    rx.removal_report([rx.planned_samples(demo, "line")], hmap, tmp_path / "rm", region=box)
    quality = tmp_path / "cq"
    quality.mkdir()
    (quality / "chamfer_quality.md").write_text("# Chamfer quality\n\n| method | angle |\n|---|---|\n| geo | 45.0 |\n")
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--removal", f"line={tmp_path / 'rm'}",
                 "--chamfer-quality", str(quality)]) == 0
    md = (out / "report.md").read_text()
    row = next(line for line in md.splitlines() if line.startswith("| line |"))
    stats = json.loads((out / "report.json").read_text())["removal"]["line"]["region"]
    assert f"{100 * stats['paint_removed_fraction']:.1f} %" in row and "planned" in row
    assert stats["paint_removed_fraction"] > 0.5  # the box is the pass's own track
    assert "](../rm/paint_after.png)" in row
    assert "## Chamfer quality" in md and "| geo | 45.0 |" in md
    # --video NAME=MP4: linked relative to the report; a missing file is refused.
    (tmp_path / "v.mp4").write_bytes(b"\x00")
    assert main(["report", "--out", str(out), "--removal", f"line={tmp_path / 'rm'}", "--video",
                 f"line={tmp_path / 'v.mp4'}"]) == 0
    assert "- [line](../v.mp4)" in (out / "report.md").read_text()
    capsys.readouterr()
    assert main(["report", "--out", str(out), "--removal", f"line={tmp_path / 'rm'}", "--video", "x=missing.mp4"]) == 2
    assert "expected NAME=MP4 with an existing file" in capsys.readouterr().err
    assert main(["report", "--out", str(out), "--removal", f"x={tmp_path / 'nothing'}"]) == 2
    assert "removal.json not found" in capsys.readouterr().err


def test_errors_against_the_demonstration_at_equal_progress() -> None:
    from geo_dmp_ros.core import quaternion as quat
    from geo_dmp_ros.experiments.cell_report import demonstration_errors

    s = np.linspace(0.0, 0.1, 1001)
    demo_p = np.stack([s, np.zeros_like(s), np.zeros_like(s)], axis=1)
    demo_q = quat.exp(np.stack([np.zeros_like(s), np.zeros_like(s), 2.0 * s], axis=1))  # turning about z along x
    # Executed: 0.5 mm beside every other demonstrated point, turned 2 deg further about x.
    tilt = quat.exp(np.array([np.deg2rad(1.0), 0.0, 0.0]))  # half-angle log: a 2 deg rotation
    p, q = demo_p[::2] + [0.0, 0.5e-3, 0.0], quat.multiply(demo_q[::2], tilt)
    pos_mm, ori_deg = demonstration_errors(p, q, demo_p, demo_q)
    np.testing.assert_allclose(pos_mm, 0.5, atol=1e-9)
    np.testing.assert_allclose(ori_deg, 2.0, atol=1e-6)
    with pytest.raises(ValueError, match="no samples where it ground"):
        demonstration_errors(p, q, np.zeros((0, 3)), np.zeros((0, 4)))


def test_report_measures_chamfer_grinds_against_their_demonstration(slow_bag, tmp_path) -> None:
    from geo_dmp_ros.cli.main import main
    from geo_dmp_ros.core import quaternion as quat
    from geo_dmp_ros.core.demonstration import Demonstration
    from geo_dmp_ros.io.bag_demo import write_demo_bag

    # The demonstration: the set-points' arc itself, the tool turned 3 deg about its own axis.
    t = np.arange(0.0, 10.0, 0.001)
    q = quat.multiply(np.array(DOWN), quat.exp(np.array([0.0, 0.0, np.deg2rad(1.5)])))
    demo = Demonstration.from_arrays(t, np.array([_arc(x) for x in t]), np.tile(q, (len(t), 1)), np.full(len(t), 15.0))
    write_demo_bag(tmp_path / "demo", demo)
    out = tmp_path / "report"
    assert main(["report", "--out", str(out), "--chamfer", str(slow_bag), "--chamfer-demo", str(tmp_path / "demo")]) == 0
    doc = json.loads((out / "report.json").read_text())
    against = doc["grinds"]["chamfer_slow"]["against_demonstration"]
    assert against["orientation_error_deg"]["max"] == pytest.approx(3.0, abs=1e-6)
    # 0.3 then 0.6 mm outside the arc and 0.2 mm above it.
    assert against["position_error_mm"]["max"] == pytest.approx(np.hypot(0.6, 0.2), abs=0.01)
    assert "## Against the demonstration, in contact" in (out / "report.md").read_text()
    assert main(["report", "--out", str(tmp_path / "bad"), "--chamfer", str(slow_bag),
                 "--chamfer-demo", str(tmp_path / "absent")]) == 2


def test_contact_lost_while_pressing_is_counted_in_simulated_time(slow, slow_bag, tmp_path) -> None:
    from geo_dmp_ros.experiments.cell_report import contact_lost_s, read_streams

    assert slow["contact_lost_s"] == 0.0  # touch-down and lift-off are not losses
    assert contact_lost_s(read_streams(slow_bag)) == 0.0
    dipped = read_streams(_write_execution_bag(tmp_path / "dip", dip_ms=range(5000, 5100)))
    # 100 ms of bag time below 1 N mid-pass, at RTF 0.95: 95 ms of simulated time.
    assert contact_lost_s(dipped) == pytest.approx(0.095, abs=0.002)
    assert contact_lost_s(dipped, settle_s=4.0) == 0.0  # inside the settle window: not counted


def test_the_report_draws_several_grinds_figures_in_forked_processes(slow_bag, tmp_path) -> None:
    """Two grinds: the CLI (one thread) draws their figures on two processes; each PNG is the
    figure of its own grind (the same bag twice, under two names)."""
    import shutil
    import subprocess
    import sys

    from PIL import Image

    bags = [tmp_path / "first", tmp_path / "second"]
    for b in bags:
        shutil.copytree(slow_bag, b)
    out = tmp_path / "report"
    run = subprocess.run([sys.executable, "-m", "geo_dmp_ros.cli.main", "report", "--out", str(out),
                          "--grinds", *map(str, bags)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    pngs = [np.asarray(Image.open(out / f"{b.name}.png").convert("L"), float) for b in bags]
    assert pngs[0].shape == pngs[1].shape == (800, 1100)
    # The same data, so the same figure but for its title (the name, at the top).
    differs = np.abs(pngs[0] - pngs[1]) > 0
    assert differs.any() and not differs[60:].any()
