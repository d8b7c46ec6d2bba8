"""The simulated craftsman (ROS-free): raster and chamfer passes, their human-like variation,
reach, the pass player's feedback logic, and one pass played through the MuJoCo cell and the
grinding controller without ROS."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from geo_dmp_ros.core import craftsman as cm
from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demo_pass import DemoPass
from geo_dmp_ros.core.parts import CHAMFER_PART, CHAMFER_TILT_DEG, FREEFORM_PARTS
from geo_dmp_ros.sim.pass_player import PassPlayer

GENTLE = FREEFORM_PARTS["gentle"]


def _z_axis(q: np.ndarray) -> np.ndarray:
    return quat.rotate(q, np.array([0.0, 0.0, 1.0]))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


# -- raster geometry ---------------------------------------------------------------------------
@pytest.mark.parametrize("direction", ["x", "y"])
def test_raster_lines_cover_the_part_minus_the_margin(direction: str) -> None:
    part = FREEFORM_PARTS["curved"]
    x0, x1, y0, y1 = cm.raster_region(part, margin=0.02)
    assert (x0, x1) == pytest.approx((cm.RASTER_X_RANGE["curved"][0], 0.73))
    assert (y0, y1) == pytest.approx((-0.13, 0.13))
    lines = cm.raster_lines(part, 5, direction=direction, margin=0.02)
    assert lines.shape == (5, 2, 2)
    feed, cross = (0, 1) if direction == "x" else (1, 0)
    c = lines[:, 0, cross]
    lo, hi = (y0, y1) if direction == "x" else (x0, x1)
    assert c[0] == pytest.approx(lo) and c[-1] == pytest.approx(hi)
    assert np.allclose(np.diff(c), np.diff(c)[0])  # even step-over
    # Boustrophedon: every other line runs backwards; each spans the region along the feed.
    span = np.diff(lines[:, :, feed], axis=1)[:, 0]
    assert np.all(np.sign(span) == [1, -1, 1, -1, 1])
    assert np.allclose(np.abs(span), (x1 - x0) if direction == "x" else (y1 - y0))
    assert np.all(part.contains(lines[..., 0], lines[..., 1], margin=0.02 - 1e-12))


def test_raster_step_over_is_kept_about_the_middle() -> None:
    lines = cm.raster_lines(GENTLE, 4, step_over=0.03)
    assert lines[:, 0, 1] == pytest.approx([-0.045, -0.015, 0.015, 0.045])
    with pytest.raises(ValueError, match="more than"):
        cm.raster_lines(GENTLE, 5, step_over=0.08)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(part="teapot"), "unknown part"),
        (dict(part="gentle", pattern="chamfer"), "needs part 'chamfer'"),
        (dict(part="chamfer", pattern="raster"), "free-form part"),
        (dict(part="chamfer", index=1), "one pass"),
        (dict(part="gentle", pattern="spiral"), "pattern must be"),
        (dict(part="gentle", index=5), "pass index"),
        (dict(part="gentle", n_passes=0), "positive integer"),
        (dict(part="gentle", direction="z"), "direction"),
        (dict(part="gentle", step_over=-0.01), "step_over"),
        (dict(part="gentle", margin=0.2), "leaves less than"),
        (dict(part="gentle", speed=0.0), "speed"),
        (dict(part="gentle", speed=float("nan")), "speed"),
        (dict(part="gentle", seed=-1), "seed"),
    ],
)
def test_bad_requests_are_refused_with_the_reason(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cm.make_pass(**kwargs)


def test_bad_styles_are_refused() -> None:
    with pytest.raises(ValueError, match="feed_speed"):
        cm.CraftsmanStyle(feed_speed=(0.03, 0.01))
    with pytest.raises(ValueError, match="clearance"):
        cm.CraftsmanStyle(clearance=0.0)
    with pytest.raises(ValueError, match="touch_gap"):
        cm.CraftsmanStyle(touch_gap=0.05)


# -- one raster pass ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def raster() -> DemoPass:
    return cm.raster_pass("gentle", 1, n_passes=5, seed=3)


def test_a_raster_pass_is_approach_touch_press_pass_release_lift(raster: DemoPass) -> None:
    names = [s.name for s in raster.segments]
    assert names == ["approach", "touch", "press", "pass", "release", "lift"]
    style = cm.CELL_STYLE
    line = raster.segment("pass")
    start, end = line.p[0], line.p[-1]
    # Hover above the start along the tool axis, come down without force, press, lift at the end.
    hover, _ = raster.hover_pose
    assert np.linalg.norm(hover - start) == pytest.approx(style.clearance)
    assert hover[2] > start[2] + 0.9 * style.clearance  # from above
    assert np.all(raster.segment("approach").fn == 0.0)
    assert raster.segment("touch").wait_for_contact
    assert raster.segment("touch").fn[-1] == pytest.approx(style.touch_force)
    assert raster.segment("press").fn[-1] == pytest.approx(line.fn[0])
    assert raster.segment("release").fn[-1] == 0.0 and np.all(raster.segment("lift").fn == 0.0)
    top, _ = raster.end_pose
    assert np.linalg.norm(top - end) == pytest.approx(style.clearance)
    # Line 1 of 5 runs backwards along x at the second cross position.
    assert end[0] < start[0]
    assert start[1] == pytest.approx(cm.raster_lines(GENTLE, 5)[1, 0, 1], abs=1.5e-3)
    demo = raster.nominal()
    assert demo.t[-1] == pytest.approx(raster.duration)
    assert len(demo) == sum(len(s.t) for s in raster.segments) - (len(raster.segments) - 1)


def test_the_pass_is_on_the_design_surface_with_human_variation(raster: DemoPass) -> None:
    line = raster.segment("pass")
    x, y, z = line.p.T
    np.testing.assert_allclose(z, GENTLE.height(x, y), atol=1e-12)
    # Speed: non-uniform, 15-30 mm/s while moving (after the start-up ramp).
    v = np.linalg.norm(np.diff(line.p, axis=0), axis=1) / np.diff(line.t)
    cruise = v[(line.t[1:] > 1.0) & (line.t[1:] < line.t[-1] - 1.0)]
    assert 0.015 * 0.99 <= cruise.min() and cruise.max() <= 0.030 * 1.01
    assert cruise.std() / cruise.mean() > 0.05
    assert v[0] < 0.5 * cruise.mean() and v[-1] < 0.5 * cruise.mean()  # speeds up, slows down
    # Lateral wobble about 1 mm peak.
    lateral = np.abs(y - y[0])
    assert 0.4e-3 < lateral.max() < 1.3e-3
    # Tilt wobble 2-3 degrees off the design normal.
    tilt = _angle_deg(_z_axis(line.q), -GENTLE.normal(x, y))
    assert 1.9 < tilt.max() < 3.05
    # Force: the design force map with up to 10 % variation, and some variation.
    ratio = line.fn / GENTLE.force(x, y)
    assert 0.9 - 1e-9 <= ratio.min() and ratio.max() <= 1.1 + 1e-9
    assert ratio.max() - ratio.min() > 0.05
    # x_tool along +x world on every line (one orientation field for the whole raster).
    x_tool = quat.rotate(line.q, np.array([1.0, 0.0, 0.0]))
    assert np.all(x_tool[:, 0] > 0.99)


def test_the_same_seed_gives_the_same_pass_and_speed_only_rescales_time() -> None:
    a = cm.raster_pass("curved", 2, seed=5)
    b = cm.raster_pass("curved", 2, seed=5)
    c = cm.raster_pass("curved", 2, seed=6)
    fast = cm.raster_pass("curved", 2, seed=5, speed=2.0)
    la, lb, lc, lf = (d.segment("pass") for d in (a, b, c, fast))
    np.testing.assert_array_equal(la.p, lb.p)
    np.testing.assert_array_equal(la.fn, lb.fn)
    assert la.p.shape != lc.p.shape or not np.allclose(la.p, lc.p)
    assert lf.duration == pytest.approx(la.duration / 2, rel=0.02)
    # Every fast sample lies on the slow path (within the 125 Hz sampling of the slow one).
    d = np.min(np.linalg.norm(lf.p[:, None, :] - la.p[None, ::2, :], axis=2), axis=1)
    assert d.max() < 0.5e-3


@pytest.mark.parametrize("name", ["gentle", "curved", "ridge"])
def test_every_raster_line_is_within_reach_of_the_arm(name: str) -> None:
    from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel

    robot = RobotModel("disc")
    for k in range(5):
        demo = cm.raster_pass(name, k, seed=k)
        samples = [demo.hover_pose] + [(s.p[i], s.q[i]) for s in demo.segments for i in range(0, len(s.t), 40)]
        q = DEFAULT_POSTURE
        for p, qd in samples:
            q = robot.solve_ik(p, qd, q).q  # UnreachableTargetError fails the test
            margin = np.degrees(np.min(np.minimum(q - robot.q_min, robot.q_max - q)))
            assert margin > 4.0, f"{name} line {k}: {margin:.1f} deg from a joint limit at {p}"


# -- the chamfer -------------------------------------------------------------------------------
def test_the_chamfer_pass_covers_the_whole_c_with_the_pen_tilted() -> None:
    demo = cm.make_pass("chamfer", seed=2)
    assert demo.pattern == "chamfer" and demo.part == "chamfer"
    line = demo.segment("pass")
    part = CHAMFER_PART
    rel = line.p[:, :2] - np.asarray(part.center)
    phi = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
    phi += 2 * np.pi * np.round((part.phi_start - phi[0]) / (2 * np.pi))
    margin = np.deg2rad(cm.CHAMFER_END_MARGIN_DEG)
    assert phi[0] == pytest.approx(part.phi_start + margin, abs=1e-3)
    assert phi[-1] == pytest.approx(part.phi_end() - margin, abs=1e-3)
    assert np.all(np.diff(phi) >= 0)  # one way round
    # On the chamfer centre line within the ~1 mm wobble, across the face.
    nearest = part.edge_point(phi)
    assert np.max(np.linalg.norm(line.p - nearest, axis=1)) < 1.3e-3
    # The pen 30 degrees off the chamfer normal (about the feed), wobbling 2-3 degrees.
    off = _angle_deg(_z_axis(line.q), -part.chamfer_normal(phi))
    assert np.all(np.abs(off - abs(CHAMFER_TILT_DEG)) < 3.05)
    # The tool turns ~264 degrees about the vertical along the pass (the paper's trap).
    x_tool = quat.rotate(line.q, np.array([1.0, 0.0, 0.0]))
    yaw = np.unwrap(np.arctan2(x_tool[:, 1], x_tool[:, 0]))
    assert np.degrees(yaw[-1] - yaw[0]) == pytest.approx(264.0, abs=5.0)
    ratio = line.fn / cm.CELL_STYLE.chamfer_force
    assert 0.9 - 1e-9 <= ratio.min() and ratio.max() <= 1.1 + 1e-9


def test_the_chamfer_pass_is_within_reach_of_the_pen() -> None:
    from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel

    robot = RobotModel("pen")
    demo = cm.chamfer_pass(seed=0)
    q = DEFAULT_POSTURE
    for s in demo.segments:
        for i in range(0, len(s.t), 25):
            q = robot.solve_ik(s.p[i], s.q[i], q).q
            assert robot.within_limits(q, np.deg2rad(4.0))


# -- transfer and player ------------------------------------------------------------------------
def test_the_player_holds_the_end_of_a_transfer_until_the_tool_is_there() -> None:
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    hover, q = demo.hover_pose
    start = hover + np.array([-0.05, 0.02, 0.0])
    move = cm.transfer(start, q, hover, q, demo.travel_height)
    assert move is not None and move.wait_to_arrive
    lag = 2.0  # the arm arrives 2 s after the transfer's time

    def slow(t, c):
        if c is None:
            return None, start
        return c.fn, (start if t < move.duration + lag else c.p)

    player = PassPlayer(demo, move, max_error_air=1.0)  # the lag is what is tested here
    t, first_approach = 0.0, None
    cmd = None
    while not player.finished and t < 60.0:
        fn, p = slow(t, cmd)
        cmd = player.step(t, fn, p)
        if cmd.segment == "approach" and first_approach is None:
            first_approach = t
        t += 0.008
    assert player.result is not None and player.result.success, player.result
    # There, and then still for the player's window.
    assert first_approach == pytest.approx(move.duration + lag + player.still_window, abs=0.05)

    never = PassPlayer(demo, move, arrive_timeout=1.0, max_error_air=1.0)
    t = 0.0
    while not never.finished and t < 60.0:
        never.step(t, 0.0, start)
        t += 0.008
    assert never.result is not None and not never.result.success
    assert "did not arrive" in never.result.message


def test_the_player_waits_for_the_tool_to_come_to_rest_before_it_moves_on() -> None:
    # A hold where the tool already is: released only once the arm, converging on the pose at
    # 6 mm/s, then 1 mm/s until 1 s, has stayed put for the player's window (it opens the next
    # recording; the window restarts each time the tool has moved 0.05 mm).
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    hover, q = demo.hover_pose
    player = PassPlayer(demo, cm.hold(hover, q))
    t, first_approach = 0.0, None
    while not player.finished and t < 60.0:
        creep = 0.005 * max(0.0, 0.4 - t) + 0.001 * max(0.0, 1.0 - t)  # m from the pose, shrinking
        cmd = player.step(t, 0.0, hover + [0.0, 0.0, creep])
        if cmd.segment == "approach" and first_approach is None:
            first_approach = t
            break
        t += 0.008
    assert 1.0 + 0.5 * player.still_window <= first_approach <= 1.0 + player.still_window + 0.01
    restless = PassPlayer(demo, cm.hold(hover, q), arrive_timeout=1.0)
    t = 0.0
    while not restless.finished and t < 60.0:
        restless.step(t, 0.0, hover + [0.0, 0.0, 0.001 * np.sin(10.0 * t)])  # within 3 mm, never still
        t += 0.008
    assert restless.result is not None and not restless.result.success
    assert "did not come to rest" in restless.result.message


def test_a_transfer_goes_up_across_and_down() -> None:
    a, qa = np.array([0.55, -0.1, 0.25]), GENTLE.design_orientation(0.55, -0.1)
    b, qb = np.array([0.70, 0.1, 0.23]), quat.multiply(GENTLE.design_orientation(0.7, 0.1),
                                                         quat.from_axis_angle([0, 0, 1.0], 0.3))
    seg = cm.transfer(a, qa, b, qb, travel_height=0.28)
    assert seg is not None and seg.name == "transfer"
    np.testing.assert_allclose(seg.p[0], a) and np.testing.assert_allclose(seg.p[-1], b, atol=1e-12)
    assert seg.p[:, 2].max() == pytest.approx(0.28, abs=1e-4)
    assert np.all(seg.fn == 0)
    assert quat.angle_error_deg(seg.q[-1], qb) < 1e-6
    assert cm.transfer(a, qa, a + 1e-4, qa, 0.3) is None


def _play(demo: DemoPass, feedback, dt: float = 0.008, limit: float = 120.0, **kw):
    player = PassPlayer(demo, **kw)
    t, log = 0.0, []
    cmd = None
    while not player.finished and t < limit:
        fn, p = feedback(t, cmd)
        cmd = player.step(t, fn, p)
        log.append((t, cmd))
        t += dt
    return player, log


def test_the_player_plays_a_pass_that_follows_perfectly() -> None:
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    player, log = _play(demo, lambda t, c: (None, None) if c is None else (c.fn, c.p))
    assert player.result is not None and player.result.success, player.result
    assert player.result.pass_time == pytest.approx(demo.segment("pass").duration, abs=0.02)
    # The contact wait adds the settle time once.
    assert player.result.total_time == pytest.approx(demo.duration + player.settle_time, abs=0.05)
    assert "line" in player.result.message and "whole pass" in player.result.message
    assert [c.segment for _, c in log][-1] == ""


def test_the_player_waits_for_contact_before_the_line() -> None:
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    t_touch = sum(s.duration for s in demo.segments[:2])
    late = 1.5  # contact comes 1.5 s after the touch ended

    def feel(t, c):
        if c is None:
            return None, None
        return (c.fn if t > t_touch + late or c.segment not in ("touch",) else 0.0), c.p

    player, log = _play(demo, feel)
    assert player.result is not None and player.result.success
    first_press = next(t for t, c in log if c.segment == "press")
    assert first_press == pytest.approx(t_touch + late + player.settle_time, abs=0.05)


def test_the_player_gives_up_without_contact_and_lifts() -> None:
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    player, log = _play(demo, lambda t, c: (0.0, None if c is None else c.p), contact_timeout=1.0)
    assert player.result is not None and not player.result.success
    assert "no contact" in player.result.message
    after = [c for _, c in log if c.segment in ("aborting", "")]
    assert after and all(c.fn == 0.0 for c in after)
    assert after[-1].p[2] > after[0].p[2] + 0.02  # lifted along the tool axis


def test_the_player_notices_lost_contact_and_a_stuck_tool() -> None:
    demo = cm.raster_pass("gentle", 0, margin=0.1, speed=2.0)
    t_pass = sum(s.duration for s in demo.segments[:3]) + 0.2 + 1.0  # 1 s into the line

    def lose(t, c):
        return (None, None) if c is None else ((0.0 if t > t_pass else c.fn), c.p)

    player, _ = _play(demo, lose)
    assert player.result is not None and not player.result.success
    assert "contact lost" in player.result.message
    assert player.result.pass_time == pytest.approx(1.0 + player.lost_contact_time, abs=0.15)

    stuck = {}

    def stay(t, c):
        if c is None:
            return None, None
        stuck.setdefault("p", c.p.copy())
        return c.fn, stuck["p"]  # the tool never moves

    player, _ = _play(demo, stay, max_error=0.005, max_error_time=0.5)
    assert player.result is not None and not player.result.success
    assert "from the desired pose" in player.result.message


# -- closed loop without ROS --------------------------------------------------------------------
def test_a_pass_played_through_the_simulated_cell_stays_on_the_surface() -> None:
    from geo_dmp_ros.robot import control_law as law
    from geo_dmp_ros.robot.controller import GrindingController
    from geo_dmp_ros.sim.cell import Cell

    cell = Cell("gentle", "disc")
    demo = cm.raster_pass("gentle", 2, margin=0.1, seed=1)  # a 100 mm line
    cell.reset_to_pose(*demo.hover_pose)
    ctl = GrindingController(cell.robot, law.LawParams())
    ctl.reset(cell.q)
    player = PassPlayer(demo)
    rows = []
    while not player.finished and cell.t < demo.duration + 10.0:
        p, _ = cell.tool_pose()
        cmd = player.step(cell.t, cell.normal_force(), p)
        ctl.set_targets(cmd.p, cmd.q, cmd.fn)
        cell.step(ctl.update(cell.q, cell.wrench()), 8)
        rows.append((cmd.segment, cmd.fn, cell.normal_force(), *p))
    assert player.result is not None and player.result.success, player.result
    seg = np.array([r[0] for r in rows])
    data = np.array([r[1:] for r in rows])
    line = data[seg == "pass"]
    assert np.sqrt(np.mean((line[:, 1] - line[:, 0]) ** 2)) < 1.5  # force tracked
    assert np.all(line[:, 1] > 5.0)
    x, y, z = line[:, 2:].T
    assert np.max(np.abs(z - GENTLE.height(x, y))) < 1e-3


# -- the shipped sample bags --------------------------------------------------------------------
BAGS = Path(__file__).resolve().parents[1] / "bags"


@pytest.mark.parametrize("bag", ["curved_raster/pass_1", "curved_raster/pass_2", "curved_raster/pass_3",
                                 "curved_raster/pass_4", "curved_raster/pass_5", "chamfer/edge"])
def test_the_shipped_bags_are_demonstrations_on_the_part(bag: str) -> None:
    from geo_dmp_ros.io.bag_demo import read_demo_bag

    demo = read_demo_bag(BAGS / bag)
    pressing = demo.fn > 5.0
    k0, k1 = np.flatnonzero(pressing)[[0, -1]]
    assert demo.t[k1] - demo.t[k0] > 7.0  # a whole line in contact
    assert np.mean(pressing[k0:k1 + 1]) > 0.85
    assert demo.fn[0] < 1.0 and demo.fn[-1] < 1.0  # from the air, back to the air
    x, y, z = demo.p[pressing].T
    if bag.startswith("chamfer"):
        part = CHAMFER_PART
        r = np.hypot(x - part.center[0], y - part.center[1])
        assert np.all(np.abs(r - part.radius) < 3e-3)  # along the edge (the face is 5.7 mm wide)
        face = ((r - part.radius) + (z - part.z_edge)) / np.sqrt(2.0)
        assert np.all(np.abs(face) < 1e-3)  # on the chamfer face
        ang = np.unwrap(np.arctan2(y - part.center[1], x - part.center[0]))
        assert np.degrees(np.ptp(ang)) > 250.0  # the whole C
    else:
        part = FREEFORM_PARTS["curved"]
        assert np.all(np.abs(z - part.height(x, y)) < 1e-3)
        assert np.ptp(x) > 0.15 and np.ptp(y) < 8e-3  # along one raster line
        assert np.median(demo.fn[pressing] / part.force(x, y)) == pytest.approx(1.0, abs=0.1)
