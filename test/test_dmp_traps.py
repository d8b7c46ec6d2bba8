"""The DMP family and the numerical traps of METHOD.md section 9, each with a test that the
naive form fails."""
import dataclasses

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.dmp.euclidean import EuclideanDMP
from geo_dmp_ros.core.dmp.orientation import OrientationDMP, unwrapped_goal_errors
from geo_dmp_ros.core.dmp.goal_error import GoalErrorDMP
from geo_dmp_ros.core.rollout import closed_loop
from geo_dmp_ros.core.skill import SynchronizedSkill, TimeIndexedSkill, fit_skill
from geo_dmp_ros.experiments.chamfer import path_errors


def test_al_dmp_reproduces_a_curve_in_arc_length_and_needs_its_initial_tangent():
    s = np.linspace(0.0, 0.3, 1200)
    y = np.column_stack([0.1 * np.cos(s / 0.1), 0.1 * np.sin(s / 0.1), 0.0 * s])
    dmp = EuclideanDMP.fit(s, y, n_basis=40, start_at_rest=False)
    _, yy, yd = dmp.rollout(n=1200)
    assert np.linalg.norm(yy - y, axis=1).max() < 5e-5
    # |dy/ds| = 1 along an arc-length parameterized path.
    assert np.abs(np.linalg.norm(yd[10:-10], axis=1) - 1).max() < 0.02
    # Started from rest (the time-DMP habit), the same skill leaves the path by millimetres.
    _, y_rest, _ = dataclasses.replace(dmp, z0=None).rollout(n=1200)
    assert np.linalg.norm(y_rest - y, axis=1).max() > 2e-3


def test_goal_change_of_two_degrees_moves_result_by_about_two_degrees(chamfer_clean_short):
    """Trap 1: no division by near-zero components of diag(2 log(g q0*))."""
    skill = SynchronizedSkill.fit(chamfer_clean_short)
    skill.start()
    base = np.array(skill._table)
    for axis in ([0, 0, 1], [1, 0, 0], [0, 1, 0]):
        goal = quat.multiply(quat.from_axis_angle(axis, np.deg2rad(2.0)), skill.orientation.goal)
        skill.start(goal_q=goal)
        moved = quat.angle_error_deg(base[:, 3:7], np.array(skill._table)[:, 3:7])
        assert moved.max() == pytest.approx(2.0, abs=0.3), axis
        assert moved[-1] == pytest.approx(2.0, abs=0.05)


def test_s3_form_amplifies_a_perpendicular_goal_change_beyond_half_a_turn(chamfer_clean_short):
    """Why the Geo-DMP runs in goal-error coordinates: eq. 26 on S3 with > 180 degrees to go."""
    skill = SynchronizedSkill.fit(chamfer_clean_short, geo_form="s3")
    skill.start()
    base = np.array(skill._table)
    goal = quat.multiply(quat.from_axis_angle([1, 0, 0], np.deg2rad(2.0)), skill.orientation.goal)
    skill.start(goal_q=goal)
    assert quat.angle_error_deg(base[:, 3:7], np.array(skill._table)[:, 3:7]).max() > 5.0


def test_sign_flips_in_the_demonstration_give_the_same_skill(chamfer_clean_short):
    """Trap 2: double cover."""
    d = chamfer_clean_short
    flips = np.where((np.arange(len(d)) // 97) % 2 == 0, 1.0, -1.0)[:, None]
    flipped = Demonstration(d.t, d.p, d.q * flips, d.fn)  # bypass from_arrays' own fix
    a, b = SynchronizedSkill.fit(d), SynchronizedSkill.fit(flipped)
    a.start()
    b.start()
    diff = quat.angle_error_deg(np.array(a._table)[:, 3:7], np.array(b._table)[:, 3:7])
    assert diff.max() < 1e-6


@pytest.mark.parametrize("method", ["geo", "riemannian", "quat"])
def test_270_degree_turn_to_90_degree_net_rotation_is_reproduced(chamfer_clean_short, method):
    """Trap 3: the goal error passes 180 degrees; unwrapped, the fit does not fail."""
    d = chamfer_clean_short
    assert quat.angle_error_deg(d.q[0], d.q[-1]) == pytest.approx(90.0, abs=1.0)
    assert np.degrees(d.geodesic_length()) > 260
    e = unwrapped_goal_errors(d.q[-1], d.q)
    assert np.degrees(np.linalg.norm(e[0])) > 260  # the long way round, continuous
    assert np.degrees(np.linalg.norm(np.diff(e, axis=0), axis=1)).max() < 1.0
    ro = closed_loop(fit_skill(d, method, n_basis=30))
    err = path_errors(d, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn)
    assert err.orientation_deg.max() < 1.5
    assert err.position_mm.max() < 0.5


def test_shortest_branch_error_jumps_on_the_same_pass(chamfer_clean_short):
    """The naive (canonical) log flips direction mid-pass: what trap 3 is about."""
    d = chamfer_clean_short
    naive = 2 * quat.log_shortest(quat.multiply(d.q[-1], quat.conjugate(d.q)))
    assert np.degrees(np.linalg.norm(np.diff(naive, axis=0), axis=1)).max() > 90


def test_1khz_demo_with_rests_does_not_oscillate(chamfer_short):
    """Trap 4: rests and 1 kHz sampling; progress must be monotone and errors small."""
    noisy, clean = chamfer_short
    skill = SynchronizedSkill.fit(noisy)
    ro = closed_loop(skill)
    err = path_errors(clean, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn)
    assert err.orientation_deg.max() < 1.0
    assert err.position_mm.max() < 0.5
    # No back-and-forth: the nearest path point advances monotonically (to the noise floor).
    assert np.diff(err.progress).min() > -2e-3
    # The naive pipeline (differentiate raw 1 kHz samples, no rest removal) oscillates.
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(noisy.p, axis=0), axis=1))])
    keep = np.concatenate([[True], np.diff(s) > 0])
    grid = np.linspace(0, s[-1], keep.sum())
    p_raw = np.column_stack([np.interp(grid, s[keep], noisy.p[keep, i]) for i in range(3)])
    naive = EuclideanDMP.fit(grid, p_raw, n_basis=30, smooth=5, start_at_rest=False)
    _, y_naive, _ = naive.rollout(n=len(grid))
    naive_err = path_errors(clean, y_naive, np.tile(clean.q[0], (len(y_naive), 1)), np.zeros(len(y_naive)))
    assert naive_err.position_mm.max() > 5 * err.position_mm.max()


def _closed_circle(turn: float) -> Demonstration:
    t = np.linspace(0, 6, 3001)
    a = 2 * np.pi * (t / 6 - np.sin(2 * np.pi * t / 6) / (2 * np.pi))
    p = np.column_stack([0.6 + 0.05 * np.cos(a), 0.05 * np.sin(a), 0.2 + 0 * a])
    lean = quat.from_axis_angle([0, 1, 0], np.deg2rad(5) * np.sin(a))
    q = quat.multiply(quat.from_axis_angle([0, 0, 1], turn * a / (2 * np.pi)), quat.multiply(quat.from_axis_angle([1, 0, 0], np.pi), lean))
    return Demonstration.from_arrays(t, p, q, 10 + 0 * t)


@pytest.mark.parametrize("method,turn", [("geo", 2 * np.pi), ("geo", 0.0), ("riemannian", 0.0)])
def test_start_equal_goal_closed_pass(method, turn):
    """Trap 6: a closed circle, start == goal, with no special case blowing up. The full tool
    turn (360 degrees, net rotation 0) is only for geo: the time-based Riemannian DMP, fed the
    measured orientation, re-derives e = 2 log(g q*) near |e| = 2 pi, where its axis is undefined."""
    demo = _closed_circle(turn)
    assert np.linalg.norm(demo.p[0] - demo.p[-1]) < 1e-9
    assert quat.distance(demo.q[0], demo.q[-1]) < 1e-6
    ro = closed_loop(fit_skill(demo, method))
    err = path_errors(demo, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn)
    assert np.all(np.isfinite(ro.setpoints.p))
    assert err.position_mm.max() < 0.5
    assert err.orientation_deg.max() < 1.0


def test_time_based_quat_and_riemannian_fit_their_demo(chamfer_clean_short):
    d = chamfer_clean_short
    t = np.linspace(0, d.duration, 1500)
    from geo_dmp_ros.core.resample import interp_quaternions

    q = interp_quaternions(t, d.t - d.t[0], d.q)
    for cls in (OrientationDMP, GoalErrorDMP):
        dmp = cls.fit(t, q, n_basis=60)
        _, qq, _ = dmp.rollout(n=1500)
        assert quat.angle_error_deg(q, qq).max() < 0.5, cls.__name__


def test_bad_demonstrations_are_refused_with_reasons():
    t = np.linspace(0, 1, 20)
    p = np.zeros((20, 3))
    q = np.tile([1.0, 0, 0, 0], (20, 1))
    with pytest.raises(ValueError, match="NaN or inf"):
        Demonstration.from_arrays(t, np.where(np.arange(60).reshape(20, 3) == 7, np.nan, p), q)
    with pytest.raises(ValueError, match="too few samples"):
        Demonstration.from_arrays(t[:2], p[:2], q[:2])
    with pytest.raises(ValueError, match="not strictly increasing"):
        Demonstration.from_arrays(t[::-1], p, q)
    with pytest.raises(ValueError, match="not a unit quaternion"):
        Demonstration.from_arrays(t, p, q * 1.5)
    with pytest.raises(ValueError, match="mismatched lengths"):
        Demonstration.from_arrays(t, p[:19], q)
    with pytest.raises(ValueError, match="never moves"):
        SynchronizedSkill.fit(Demonstration.from_arrays(t, p, q))
    with pytest.raises(ValueError, match="unknown method"):
        fit_skill(Demonstration.from_arrays(t, p + t[:, None] * [0.1, 0, 0], q), "spline")
    with pytest.raises(ValueError, match="speed"):
        TimeIndexedSkill.fit(Demonstration.from_arrays(t, p + t[:, None] * [0.1, 0, 0], q), "quat", n_basis=3).start(speed=0)
