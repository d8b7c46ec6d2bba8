"""The synchronization claim: position, orientation and force stay in step when the feed
changes or the arm is held back; the time-based baselines do not."""
import numpy as np
import pytest

from geo_dmp_ros.core.rollout import closed_loop
from geo_dmp_ros.core.skill import SynchronizedSkill, fit_skill
from geo_dmp_ros.experiments.chamfer import path_errors


@pytest.fixture(scope="module")
def geo_skill(chamfer_short):
    return SynchronizedSkill.fit(chamfer_short[0])


def test_hold_mid_pass_geo_stays_on_path_time_based_leaves_it(chamfer_short, geo_skill):
    noisy, clean = chamfer_short
    hold = (0.5 * noisy.duration, 1.5)
    geo = closed_loop(geo_skill, hold=hold)
    quat_ro = closed_loop(fit_skill(noisy, "quat"), hold=hold)
    g = path_errors(clean, geo.setpoints.p, geo.setpoints.q, geo.setpoints.fn)
    q = path_errors(clean, quat_ro.setpoints.p, quat_ro.setpoints.q, quat_ro.setpoints.fn)
    assert g.position_mm.max() < 0.5
    assert g.orientation_deg.max() < 1.0
    # The clock ran on while held: released, the time-based set-points cut across the part.
    assert q.position_mm.max() > 3.0
    # Geo's set-point never ran away from the held arm (phase stopping + lead cap).
    held = (geo.setpoints.t >= hold[0] + 0.05) & (geo.setpoints.t < hold[0] + hold[1])
    lead_mm = np.linalg.norm(geo.setpoints.p[held] - geo.measured_p[held], axis=1) * 1e3
    assert lead_mm.max() < geo_skill.max_lead * 1e3 + 0.5
    # And the pass took the hold longer, instead of skipping the held stretch.
    nominal = closed_loop(geo_skill)
    assert geo.setpoints.duration == pytest.approx(nominal.setpoints.duration + hold[1], abs=0.3)


def test_force_stays_attached_to_the_place_through_a_hold(chamfer_short, geo_skill):
    noisy, clean = chamfer_short
    ro = closed_loop(geo_skill, hold=(0.4 * noisy.duration, 1.0))
    err = path_errors(clean, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn)
    moving = err.progress > 0.06  # past the force ramp-up
    assert np.sqrt(np.mean(err.force_n[moving] ** 2)) < 0.6


@pytest.mark.parametrize("speed", [0.5, 2.0])
def test_feed_rate_changes_duration_not_shape(chamfer_short, geo_skill, speed):
    noisy, clean = chamfer_short
    nominal = closed_loop(geo_skill)
    ro = closed_loop(geo_skill, speed=speed)
    assert ro.setpoints.duration == pytest.approx(nominal.setpoints.duration / speed, rel=0.05)
    err = path_errors(clean, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn)
    assert err.position_mm.max() < 0.5
    assert err.orientation_deg.max() < 1.0


def test_constant_feed_and_new_goal(chamfer_short, geo_skill):
    noisy, clean = chamfer_short
    sp = geo_skill.start(feed=0.03)
    steps = 0
    while not sp.done and steps < 100000:
        sp = geo_skill.step(sp.p, sp.q, 0.001)
        steps += 1
        if steps == 2000:
            # Progress is combined length: the tool's own speed is at most the feed.
            assert 0.015 < np.linalg.norm(sp.v) <= 0.0301
    assert sp.done
    assert steps * 0.001 == pytest.approx(geo_skill.length / 0.03, rel=0.03)
    goal = clean.p[-1] + np.array([0.0, 0.0, 0.003])
    ro = closed_loop(geo_skill, goal_p=goal)
    assert np.linalg.norm(ro.setpoints.p[-1] - goal) < 2e-4


def test_bad_execution_arguments_are_refused(geo_skill):
    with pytest.raises(ValueError, match="speed"):
        geo_skill.start(speed=-1)
    with pytest.raises(ValueError, match="feed"):
        geo_skill.start(feed=float("nan"))
    with pytest.raises(ValueError, match="hold"):
        closed_loop(geo_skill, hold=(-1.0, 1.0))
