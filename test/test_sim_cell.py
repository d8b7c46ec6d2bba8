"""The MuJoCo cell without ROS: F/T sign and compensation, torque limits, workpiece geometry,
and the closed loop with the grinding controller (force hold, a pass over the curved part)."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from geo_dmp_ros.robot import control_law as law
from geo_dmp_ros.robot.controller import GrindingController
from geo_dmp_ros.sim.cell import Cell

CONTROL_STEPS = 8  # 125 Hz controller over 1 kHz physics
PART_ONLY = np.array([0, 0, 1, 0, 0, 0], dtype=np.uint8)  # ray casts see the workpiece group only


@pytest.fixture(scope="module")
def gentle() -> Cell:
    return Cell("gentle", "disc")


def _run(cell: Cell, ctl: GrindingController, seconds: float, target, record=None) -> None:
    n = int(round(seconds / (CONTROL_STEPS * cell.dt)))
    for k in range(n):
        t = k * CONTROL_STEPS * cell.dt
        p, q, fn = target(t)
        ctl.set_targets(p, q, fn)
        cell.step(ctl.update(cell.q, cell.wrench()), CONTROL_STEPS)
        if record is not None:
            record(t, p, q)


def test_wrench_is_zero_at_rest_in_free_space(gentle: Cell) -> None:
    gentle.reset_above((0.6, 0.0), 0.02)
    gentle.step(gentle.q, 200)
    assert not gentle.in_contact()
    np.testing.assert_allclose(gentle.wrench(), 0.0, atol=1e-3)  # tool weight compensated


def test_wrench_is_environment_on_tool_in_sensor_frame(gentle: Cell) -> None:
    # Press by moving the set-point 8 mm along the tool axis into the part.
    gentle.reset_above((0.6, 0.0), 0.002)
    q0 = gentle.q
    jac = gentle.robot.jacobian(q0)
    _, rot = gentle.robot.fk_matrix(q0)
    q_set = q0 + np.linalg.pinv(jac) @ np.concatenate([0.008 * rot[:, 2], np.zeros(3)])
    gentle.step(q_set, 1500)
    assert gentle.in_contact()
    fn = gentle.normal_force()
    assert 5.0 < fn < 40.0
    _, r_s = gentle.sensor_pose()
    f_true = gentle.contact_force_world()
    # The environment pushes the tool back up: out of the part, against +z_tool.
    assert f_true @ rot[:, 2] < 0
    np.testing.assert_allclose(r_s @ gentle.wrench()[:3], f_true, atol=0.05)
    assert fn == pytest.approx(-(f_true @ rot[:, 2]), abs=0.05)


def test_torque_limits_hold(gentle: Cell) -> None:
    gentle.reset()
    far = gentle.q + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.6, 0.6])  # 900 N m asked of 40 N m joints
    gentle.step(far, 5)
    st = gentle.state
    assert st.saturated
    assert np.all(np.abs(st.tau) <= gentle.robot.tau_max + 1e-9)
    assert np.abs(st.tau[5]) == pytest.approx(40.0)
    q, qd, tau = gentle.joint_lists()  # what the bridge publishes: the state's values
    assert q == st.q.tolist() and qd == st.qd.tolist() and tau == st.tau.tolist()


def test_step_refuses_unsafe_set_points(gentle: Cell) -> None:
    gentle.reset()
    with pytest.raises(ValueError, match="NaN"):
        gentle.step(np.full(7, np.nan))
    with pytest.raises(ValueError, match="limits"):
        gentle.step(gentle.q + np.array([3.5, 0, 0, 0, 0, 0, 0]))
    with pytest.raises(ValueError, match="7 joint"):
        gentle.step(np.zeros(6))


@pytest.mark.parametrize("part", ["gentle", "curved", "ridge"])
def test_heightfield_matches_the_design_model(part: str) -> None:
    cell = Cell(part, "disc")
    m, d = cell.model, cell.data
    rng = np.random.default_rng(4)
    geomid = np.zeros(1, dtype=np.int32)
    errs = []
    for x, y in rng.uniform(-0.14, 0.14, (30, 2)) + np.array([0.6, 0.0]):
        origin = np.array([x, y, 0.5])
        dist = mujoco.mj_ray(m, d, origin, np.array([0.0, 0.0, -1.0]), PART_ONLY, 1, -1, geomid)
        assert m.geom(geomid[0]).name == "part"
        errs.append(abs((origin[2] - dist) - cell.part.height(x, y)))
    assert max(errs) < 5e-5  # triangulation error of the 2 mm grid


def test_chamfer_part_geometry() -> None:
    cell = Cell("chamfer", "pen")
    m, d = cell.model, cell.data
    geomid = np.zeros(1, dtype=np.int32)
    part = cell.part
    for phi in np.deg2rad([150.0, 200.0, 271.0, 333.0, 390.0]):
        n = part.chamfer_normal(phi)
        start = part.edge_point(phi) + 0.05 * n
        dist = mujoco.mj_ray(m, d, start, -n, PART_ONLY, 1, -1, geomid)
        assert m.geom(geomid[0]).name.startswith("chamfer_")
        assert dist == pytest.approx(0.05, abs=3e-5)  # faceted cone within 30 um
    # The gap of the C (around +y) is empty.
    gap = part.edge_point(np.deg2rad(90.0)) + 0.05 * part.chamfer_normal(np.deg2rad(90.0))
    assert mujoco.mj_ray(m, d, gap, -part.chamfer_normal(np.deg2rad(90.0)), PART_ONLY, 1, -1, geomid) < 0 or \
        not m.geom(geomid[0]).name.startswith("chamfer_")


def test_hold_20_newtons_on_a_free_form_surface(gentle: Cell) -> None:
    xy = (0.6, 0.05)
    gentle.reset_above(xy, 0.005)
    ctl = GrindingController(gentle.robot, law.LawParams())
    ctl.reset(gentle.q)
    p, q = gentle.pose_above(xy, 0.0)
    forces: list[float] = []

    def record(t: float, *_: object) -> None:
        if t >= 1.5:  # settled
            forces.append(gentle.normal_force())

    _run(gentle, ctl, 1.5 + 3.0, lambda t: (p, q, 20.0), record)
    err = np.asarray(forces) - 20.0
    assert ctl.last_info is not None and ctl.last_info.phase == law.Phase.CONTACT
    assert abs(err.mean()) < 0.5
    assert np.sqrt(np.mean(err**2)) < 1.0


def test_pass_over_the_curved_surface() -> None:
    cell = Cell("curved", "disc")
    x, y0, length, v, fn_d, settle = 0.6, -0.1, 0.2, 0.02, 15.0, 1.5
    cell.reset_above((x, y0), 0.003)
    ctl = GrindingController(cell.robot, law.LawParams())
    ctl.reset(cell.q)
    f_err: list[float] = []
    t_err: list[float] = []

    def target(t: float):
        y = y0 + min(max(0.0, t - settle) * v, length)
        p, q = cell.pose_above((x, y), 0.0)
        return p, q, fn_d

    def record(t: float, p, q) -> None:
        if t >= settle + 0.5:
            pm, _ = cell.tool_pose()
            n = -cell.part.normal(p[0], p[1])
            e = pm - p
            t_err.append(float(np.linalg.norm(e - (e @ n) * n)))
            f_err.append(cell.normal_force() - fn_d)

    _run(cell, ctl, settle + length / v, target, record)
    assert np.sqrt(np.mean(np.square(f_err))) < 1.5
    assert max(t_err) < 1e-3
    p_end, _ = cell.tool_pose()
    assert p_end[1] == pytest.approx(y0 + length, abs=2e-3)
