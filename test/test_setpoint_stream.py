"""core.setpoint_stream: the stream's set-point gate and its two sources, no ROS graph."""
from __future__ import annotations

import math

import numpy as np
import pytest

from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.setpoint_stream import QUAT_NORM_TOL, GeoSource, TimeSource, check_setpoint
from geo_dmp_ros.core.skill import fit_skill

OK = (0.5, 0.0, 0.3, 1.0, 0.0, 0.0, 0.0, 12.0)
LAST = (0.5, 0.0, 0.3)
JUMP2 = 0.01 ** 2


@pytest.fixture(scope="module")
def demo(chamfer_clean_short) -> Demonstration:
    """The noise-free 60 mm/s chamfer pass at 200 Hz."""
    clean = chamfer_clean_short
    idx = np.arange(0, len(clean), 5)
    return Demonstration(clean.t[idx], clean.p[idx], clean.q[idx], clean.fn[idx])


# -- the gate ------------------------------------------------------------------------------------

def test_gate_passes_valid_set_points_and_zeroes_a_small_negative_force() -> None:
    assert check_setpoint(OK, LAST, 60.0, 0.5, JUMP2) == (12.0, "")
    assert check_setpoint(OK[:7] + (-0.2,), LAST, 60.0, 0.5, JUMP2) == (0.0, "")  # regression ripple: 0 N
    assert check_setpoint(OK[:7] + (-0.5,), LAST, 60.0, 0.5, JUMP2) == (0.0, "")  # the tolerance itself
    assert check_setpoint(OK[:7] + (60.0,), LAST, 60.0, 0.5, JUMP2) == (60.0, "")  # max_force itself
    assert check_setpoint(OK[:7] + (0.0,), LAST, 60.0, 0.0, JUMP2) == (0.0, "")
    nearly_unit = 1.0 + 0.5 * QUAT_NORM_TOL
    assert check_setpoint(OK[:3] + (nearly_unit, 0.0, 0.0, 0.0, 5.0), LAST, 60.0, 0.5, JUMP2) == (5.0, "")
    # A skill's raw row carries its path derivatives after the eighth entry: ignored.
    assert check_setpoint(OK + (1.0,) * 7, LAST, 60.0, 0.5, JUMP2) == (12.0, "")


def test_gate_refusals_say_why() -> None:
    nan, inf = float("nan"), float("inf")
    row = (nan,) + OK[1:]
    assert check_setpoint(row, LAST, 60.0, 0.5, JUMP2) == (12.0, f"non-finite value in set-point {row}")
    row = OK[:7] + (inf,)
    assert check_setpoint(row, LAST, 60.0, 0.5, JUMP2) == (inf, f"non-finite value in set-point {row}")
    long_row = OK[:4] + (nan,) + OK[5:] + (9.0,) * 7  # the message shows the set-point's 8 values only
    assert check_setpoint(long_row, LAST, 60.0, 0.5, JUMP2)[1] == f"non-finite value in set-point {long_row[:8]}"
    assert check_setpoint(OK[:3] + (0.9, 0.0, 0.0, 0.0, 5.0), LAST, 60.0, 0.5, JUMP2) == (
        5.0, "orientation is not a unit quaternion (norm 0.900000000)")
    assert check_setpoint(OK[:7] + (-2.0,), LAST, 60.0, 0.5, JUMP2) == (
        -2.0, "desired force -2.000 N is negative (below -0.5 N)")
    assert check_setpoint(OK[:7] + (-0.2,), LAST, 60.0, 0.0, JUMP2) == (
        -0.2, "desired force -0.200 N is negative (below -0 N)")
    assert check_setpoint(OK[:7] + (61.0,), LAST, 60.0, 0.5, JUMP2) == (
        61.0, "desired force 61.000 N is above max_force 60 N")
    assert check_setpoint((0.52,) + OK[1:], LAST, 60.0, 0.5, JUMP2) == (
        12.0, "position jumps 20.000 mm from the previous set-point (max_jump 10 mm)")
    # The bound is exclusive: a step of max_jump itself is refused.
    at = check_setpoint((0.01, 0.0, 0.0) + OK[3:], (0.0, 0.0, 0.0), 60.0, 0.5, JUMP2)
    assert at == (12.0, "position jumps 10.000 mm from the previous set-point (max_jump 10 mm)")
    # A small negative force passes the force check as 0 N, then the jump check refuses the row.
    assert check_setpoint((0.52,) + OK[1:7] + (-0.2,), LAST, 60.0, 0.5, JUMP2)[0] == 0.0


def test_gate_checks_in_order() -> None:
    """Non-finite first, then the quaternion, the force, the jump."""
    bad_q_nan_f = OK[:3] + (0.9, 0.0, 0.0, 0.0, float("nan"))
    assert check_setpoint(bad_q_nan_f, LAST, 60.0, 0.5, JUMP2)[1].startswith("non-finite")
    bad_q_big_f = (0.6,) + OK[1:3] + (0.9, 0.0, 0.0, 0.0, 99.0)
    assert check_setpoint(bad_q_big_f, LAST, 60.0, 0.5, JUMP2)[1].startswith("orientation")
    big_f_jump = (0.6,) + OK[1:7] + (99.0,)
    assert "max_force" in check_setpoint(big_f_jump, LAST, 60.0, 0.5, JUMP2)[1]


# -- the geo source ------------------------------------------------------------------------------

def _fed_back(src: GeoSource | TimeSource, periods: int = 1, limit: int = 200_000) -> list[tuple]:
    """Advance with the set-points taken as the measurement until done: [(row, progress, done)]."""
    row, out = src.first, []
    for _ in range(limit):
        row, progress, done = src.advance((row[0], row[1], row[2]), (row[3], row[4], row[5], row[6]), periods)
        out.append((row, progress, done))
        if done:
            return out
    raise AssertionError("the source never reported done")


def test_geo_source_starts_at_the_skill_start_and_runs_to_the_end(demo) -> None:
    skill = fit_skill(demo, "geo")
    src = GeoSource(skill, 2.0, None, None, 0.001)
    assert len(src.first) == 8 and all(isinstance(v, float) for v in src.first)
    np.testing.assert_allclose(src.first[:3], skill.reference.p[0], atol=1e-6)
    assert src.length == skill.length
    assert check_setpoint(src.first, src.first[:3], 60.0, 0.5, JUMP2) == (max(src.first[7], 0.0), "")
    steps = _fed_back(src)
    progress = np.array([p for _, p, _ in steps])
    assert np.all(np.diff(progress) >= 0.0) and progress[-1] == 1.0
    assert [d for _, _, d in steps].count(True) == 1
    last_row = steps[-1][0]
    np.testing.assert_allclose(last_row[:3], skill.reference.p[-1], atol=2e-3)
    # Every row the stream would publish passes the gate (a 1 kHz step moves far less than 10 mm).
    prev = src.first
    for row, _, _ in steps:
        assert check_setpoint(row, (prev[0], prev[1], prev[2]), 60.0, 0.5, JUMP2)[1] == ""
        prev = row


def test_geo_source_catches_up_missed_periods_in_one_call(demo) -> None:
    """From rest on the path, k periods in one call advance k times as far as one period."""
    skill = fit_skill(demo, "geo")
    first = GeoSource(skill, 1.0, None, None, 0.001).first
    p0, q0 = first[:3], first[3:7]
    one = GeoSource(skill, 1.0, None, None, 0.001).advance(p0, q0, 1)[1]
    five = GeoSource(skill, 1.0, None, None, 0.001).advance(p0, q0, 5)[1]
    assert one > 0.0 and five == pytest.approx(5.0 * one, rel=1e-12)
    # Catching up in bigger steps ends in fewer calls.
    n1 = len(_fed_back(GeoSource(skill, 2.0, None, None, 0.001), 1))
    n4 = len(_fed_back(GeoSource(skill, 2.0, None, None, 0.001), 4))
    assert n4 == pytest.approx(n1 / 4, rel=0.05)


def test_geo_source_refuses_a_bad_speed(demo) -> None:
    with pytest.raises(ValueError, match="speed"):
        GeoSource(fit_skill(demo, "geo"), 0.0, None, None, 0.001)


# -- the time-indexed source ---------------------------------------------------------------------

@pytest.mark.parametrize("method", ["quat", "riemannian"])
def test_time_based_baselines_run_on_their_own_state_unless_fed_back(demo, method) -> None:
    """Without feedback the stream is the open-loop DMP whatever the measurement says (every 4th
    period lands on a DMP step, those between are interpolated); with it, a held measurement
    changes the set-points."""
    skill = fit_skill(demo, method)
    sp = skill.start(dt=0.004)
    open_loop = []
    for _ in range(300):
        sp = skill.step(sp.p, sp.q, 0.004)
        open_loop.append(np.r_[sp.p, sp.q])
    held_p, held_q = tuple(demo.p[0]), tuple(demo.q[0])
    rows = {}
    for feedback in (False, True):
        src = TimeSource(fit_skill(demo, method), 1.0, None, None, 0.001, 4, feedback)
        rows[feedback] = np.array([src.advance(held_p, held_q, 1)[0][:7] for _ in range(1200)])
    landed = rows[False][3::4]
    signs = np.sign(np.sum(landed[:, 3:7] * np.array(open_loop)[:, 3:7], axis=1))
    np.testing.assert_allclose(landed[:, :3], np.array(open_loop)[:, :3], atol=1e-12)
    np.testing.assert_allclose(landed[:, 3:7] * signs[:, None], np.array(open_loop)[:, 3:7], atol=1e-12)
    assert np.linalg.norm(rows[True][:, :3] - rows[False][:, :3], axis=1).max() > 1e-3


def test_time_source_interpolates_between_steps(demo) -> None:
    skill = fit_skill(demo, "quat")
    src = TimeSource(skill, 1.0, None, None, 0.001, 4, False)
    a = src.first
    p, q = a[:3], a[3:7]
    rows = [src.advance(p, q, 1) for _ in range(4)]
    b, progress_b, done_b = rows[3]
    assert not done_b and progress_b == skill.progress > 0.0
    for k, (row, progress, _) in enumerate(rows, start=1):
        f = k / 4
        np.testing.assert_allclose(row[:3], (1 - f) * np.array(a[:3]) + f * np.array(b[:3]), atol=1e-12)
        assert row[7] == pytest.approx((1 - f) * a[7] + f * b[7], abs=1e-12)
        assert math.sqrt(sum(v * v for v in row[3:7])) == pytest.approx(1.0, abs=1e-12)
        assert progress == pytest.approx(f * progress_b, abs=1e-15)


def test_time_source_catches_up_missed_periods_in_one_call(demo) -> None:
    """Open loop, k periods in one call land where k single periods do."""
    skill = fit_skill(demo, "quat")
    single = TimeSource(skill, 1.0, None, None, 0.001, 4, False)
    p, q = single.first[:3], single.first[3:7]
    for _ in range(10):
        row_1, progress_1, done_1 = single.advance(p, q, 1)
    burst = TimeSource(fit_skill(demo, "quat"), 1.0, None, None, 0.001, 4, False)
    row_b, progress_b, done_b = burst.advance(p, q, 3)
    row_b, progress_b, done_b = burst.advance(p, q, 7)
    assert (row_b, progress_b, done_b) == (row_1, progress_1, done_1)
    assert not done_1


def test_time_source_ends_on_the_last_step_and_stays_there(demo) -> None:
    skill = fit_skill(demo, "quat")
    src = TimeSource(skill, 4.0, None, None, 0.001, 4, False)
    steps = _fed_back(src)
    assert [d for _, _, d in steps].count(True) == 1 and steps[-1][1] == 1.0
    assert len(steps) % 4 == 0  # done only once the last skill step is landed on, not while approaching it
    last = steps[-1][0]
    p, q = last[:3], last[3:7]
    for periods in (1, 5, 50):
        assert src.advance(p, q, periods) == (last, 1.0, True)


def test_time_source_refuses_a_bad_speed(demo) -> None:
    with pytest.raises(ValueError, match="speed"):
        TimeSource(fit_skill(demo, "quat"), -1.0, None, None, 0.001, 4, False)
