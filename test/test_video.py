"""``geo-dmp video``: an MP4 of a grind rendered from its bag's ground truth (MuJoCo offscreen).

The bag is a short real execution: the simulated cell (MuJoCo, the grinding controller) in the
air, coming down on the coated part and grinding 30 mm across the paint's step, its ground truth
(joint_states and ft_sensor/wrench at 1 kHz, sim/tool_pose at 125 Hz) and set-points written
with the project's bag writer as sim_bridge and the stepper publish them (no ROS).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.cli.main import main
from geo_dmp_ros.experiments.cell_report import moving_average
from geo_dmp_ros.io.bag_writer import BagWriter

imageio = pytest.importorskip("imageio.v2")

T0_NS = 1_800_000_000 * 10**9
HOVER_S, DOWN_S, FEED_S, END_S = 0.5, 1.0, 1.5, 3.0  # in the air, then pressing, then feeding
FEED, FORCE = 0.02, 15.0  # m/s, N
START_XY = (0.62, -0.015)


def _magenta(frame: np.ndarray) -> int:
    """Pixels of the force arrow's colour (magenta: nothing else in the cell is)."""
    f = frame.astype(int)
    return int(np.count_nonzero((f[..., 0] > 170) & (f[..., 2] > 170) & (f[..., 1] < 90)))


def _grind_bag(path: Path) -> Path:
    from geo_dmp_ros.nodes import cdr
    from geo_dmp_ros.robot import control_law as law
    from geo_dmp_ros.robot import model as desc
    from geo_dmp_ros.robot.controller import GrindingController
    from geo_dmp_ros.sim.cell import Cell

    cell = Cell("coated", "disc")
    cell.reset_above(START_XY, 0.006)
    ctl = GrindingController(cell.robot, law.LawParams())
    ctl.reset(cell.q)
    hover = cell.pose_above(START_XY, 0.006)
    js, wr = cdr.JointStateWriter(desc.JOINT_NAMES), cdr.WrenchWriter(desc.FT_FRAME)
    pose, world = cdr.PoseWriter("world"), cdr.PoseWriter("world")
    with BagWriter(path) as bag:
        ch = {name: bag.add_topic(name, kind) for name, kind in (
            ("joint_states", "sensor_msgs/msg/JointState"), ("ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped"),
            ("sim/tool_pose", "geometry_msgs/msg/PoseStamped"), ("grind/desired_pose", "geometry_msgs/msg/PoseStamped"),
            ("grind/desired_wrench", "geometry_msgs/msg/WrenchStamped"))}
        for k in range(int(round(END_S / (8 * cell.dt)))):  # 125 Hz control over 1 kHz physics
            t = k * 8 * cell.dt
            if t < HOVER_S:
                p, q, fn = *hover, 0.0
            else:
                y = START_XY[1] + FEED * min(max(t - DOWN_S, 0.0), FEED_S)
                p, q, fn = *cell.pose_above((START_XY[0], y), 0.0), FORCE
            ctl.set_targets(p, q, fn)
            ns = T0_NS + int(round(cell.t * 1e9))
            sec, nsec = divmod(ns, 10**9)
            bag.write(ch["grind/desired_pose"], world.pack(sec, nsec, p, (*q[1:], q[0])), ns)
            bag.write(ch["grind/desired_wrench"], wr.pack(sec, nsec, (0.0, 0.0, fn, 0.0, 0.0, 0.0)), ns)
            q_set = ctl.update(cell.q, cell.wrench())
            for i in range(8):
                cell.step(q_set, 1)
                ns = T0_NS + int(round(cell.t * 1e9))
                sec, nsec = divmod(ns, 10**9)
                bag.write(ch["joint_states"], js.pack(sec, nsec, cell.q, cell.qd, np.zeros(7)), ns)
                bag.write(ch["ft_sensor/wrench"], wr.pack(sec, nsec, cell.wrench()), ns)
                if i == 7:
                    pt, qt = cell.tool_pose()
                    bag.write(ch["sim/tool_pose"], pose.pack(sec, nsec, pt, (*qt[1:], qt[0])), ns)
    return path


@pytest.fixture(scope="module")
def grind(tmp_path_factory) -> Path:
    return _grind_bag(tmp_path_factory.mktemp("video") / "grind")


def _frames(path: Path) -> list[np.ndarray]:
    with imageio.get_reader(path) as reader:
        return [np.asarray(f) for f in reader]


@pytest.mark.slow
def test_video_of_a_grind_from_its_ground_truth(grind: Path, tmp_path: Path, capsys) -> None:
    from geo_dmp_ros.experiments import grind_video as gv

    gt = gv.read_ground_truth(grind)
    assert gt.clock == "header stamps"
    duration = gt.span[1] - gt.span[0]
    assert duration == pytest.approx(END_S, abs=0.01)
    fn = np.interp(gt.t_joints, gt.t_wrench, gt.fn)
    assert fn[gt.t_joints < HOVER_S].max() < 0.5 and np.median(fn[gt.t_joints > DOWN_S]) > 10.0  # air, then grinding

    out = tmp_path / "grind.mp4"
    assert main(["video", str(grind), "--part", "coated", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "coating ground" in printed and "15 fps" in printed and "480x360" in printed
    frames = _frames(out)
    assert abs(len(frames) - duration * 15) <= 2
    assert all(f.shape == (360, 480, 3) for f in frames)
    # The arm moves: early and late frames differ (and so does the coating under the path).
    diff = np.abs(frames[0].astype(int) - frames[-1].astype(int)).max(axis=2)
    assert np.count_nonzero(diff > 40) > 1000
    # The force arrow shows exactly where the tool presses (the force shown is smoothed).
    times = gv.frame_times(gt.span, 15.0, 1.0)
    f_at = np.interp(times, gt.t_wrench, moving_average(gt.t_wrench, gt.fn, gv.FORCE_WINDOW_S))
    magenta = np.array([_magenta(f) for f in frames])
    assert np.all(magenta[f_at > 5.0] > 30), magenta
    assert np.all(magenta[times < HOVER_S] == 0), magenta
    # Faster playback, a window and another size: fewer frames of that size.
    fast = tmp_path / "fast.mp4"
    assert main(["video", str(grind), "--part", "coated", "--out", str(fast), "--speed", "2", "--start", "1",
                 "--end", "3", "--size", "160x120", "--fps", "10", "--camera", "cell", "--no-coating"]) == 0
    frames = _frames(fast)
    assert abs(len(frames) - 2.0 * 10 / 2) <= 1 and frames[0].shape == (120, 160, 3)


def test_the_coating_is_ground_away_where_the_tool_went(grind: Path) -> None:
    """Preston's law on the ground truth, frame by frame, as `geo-dmp removal` on the whole bag."""
    from geo_dmp_ros.experiments import grind_video as gv
    from geo_dmp_ros.experiments import removal as rx

    gt = gv.read_ground_truth(grind)
    with gv.GrindRenderer(gt, gv.VideoOptions(part="coated", width=64, height=48)) as gr:
        painter = gr.painter
        assert painter is not None
        before = painter.texture()
        for t in gv.frame_times(gt.span, 15.0, 1.0):
            painter.advance(t)
        painter.advance(np.inf)
        after = painter.texture()
    whole = rx.grind_all([rx.read_ground_truth(grind)], rx.removal_map("coated"), rx.get_footprint("disc"))[0]
    assert painter.removed_volume == pytest.approx(whole.volume, rel=1e-3)
    assert painter.removed_volume > 0
    changed = np.any(before != after, axis=2)
    assert 0 < np.count_nonzero(changed) < 0.2 * changed.size


def test_video_refuses_bad_input(grind: Path, tmp_path: Path, capsys) -> None:
    from geo_dmp_ros.core.demonstration import Demonstration
    from geo_dmp_ros.io.bag_demo import write_demo_bag
    from geo_dmp_ros.io.bag_reader import read_topics

    # A bag with the tool pose and the force but no joint states (and no simulator pose).
    data = read_topics(grind, ["sim/tool_pose"])["sim/tool_pose"]
    t = np.array([r.log_time_ns for r, _ in data]) * 1e-9
    p = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for _, m in data])
    q = np.array([[m.pose.orientation.w, m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z] for _, m in data])
    no_truth = tmp_path / "no_truth"
    write_demo_bag(no_truth, Demonstration.from_arrays(t - t[0], p, q, np.full(len(t), 10.0)))
    out = tmp_path / "v.mp4"
    assert main(["video", str(no_truth), "--part", "coated", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no ground truth to render" in err and "/joint_states and /sim/tool_pose not in the bag" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    for argv, says in (
        (["--part", "nope"], "unknown part 'nope'"),
        (["--part", "coated", "--tool", "drill"], "unknown tool 'drill'"),
        (["--part", "coated", "--size", "big"], "--size must be WIDTHxHEIGHT"),
        (["--part", "coated", "--size", "481x360"], "must be even"),
        (["--part", "coated", "--camera", "top"], "unknown camera 'top'"),
        (["--part", "coated", "--speed", "0"], "speed must be in (0, 100]"),
        (["--part", "coated", "--start", "10"], "holds nothing of the bag"),
    ):
        assert main(["video", str(grind), "--out", str(out), *argv]) == 2, argv
        err = capsys.readouterr().err
        assert says in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert main(["video", str(grind), "--part", "coated", "--out", str(tmp_path / "v.gif")]) == 2
    assert "must name an .mp4 file" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob(".*.tmp.mp4"))
