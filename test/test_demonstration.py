"""The Demonstration record: merging recorded streams, the contact segments of a recording."""
import numpy as np
import pytest

from geo_dmp_ros.core.demonstration import Demonstration


def test_contact_segment_drops_approach_and_lift_off():
    t = np.linspace(0, 10, 1001)
    fn = np.where((t > 2) & (t < 8), 15.0, 0.0)
    fn[300] = 0.5  # a brief dip splits the contact: the longest run wins
    p = np.column_stack([t, 0 * t, 0 * t])
    d = Demonstration.from_arrays(t, p, np.tile([1.0, 0, 0, 0], (len(t), 1)), fn)
    seg = d.contact_segment(fn_min=2.0)
    assert seg.t[0] == pytest.approx(3.01) and seg.t[-1] == pytest.approx(7.99)
    assert np.all(seg.fn > 2.0)
    with pytest.raises(ValueError, match="no contact"):
        d.contact_segment(fn_min=20.0)


def test_contact_segments_cut_a_recording_into_its_passes():
    t = np.linspace(0, 20, 2001)
    pressed = ((t > 1) & (t < 5)) | ((t > 8) & (t < 8.3)) | ((t > 11) & (t < 16))
    fn = np.where(pressed, 12.0, 0.3)
    fn[(t > 12) & (t < 12.2)] = 1.5  # a dip in a light touch does not end the pass
    d = Demonstration.from_arrays(t, np.column_stack([t, 0 * t, 0 * t]), np.tile([1.0, 0, 0, 0], (len(t), 1)), fn)
    passes = d.contact_segments(fn_min=2.0, min_duration=0.5, bridge=0.3)
    # The 0.3 s touch at 8 s is not a pass.
    assert [(round(s.t[0], 2), round(s.t[-1], 2)) for s in passes] == [(1.01, 4.99), (11.01, 15.99)]
    assert len(d.contact_segments(fn_min=2.0, bridge=0.0)) == 3
    assert d.contact_segments(fn_min=20.0) == []


def test_from_streams_merges_pose_and_force_at_their_own_times():
    # Poses at 100 Hz, out of order and with a repeated stamp; force at 1 kHz over a shorter span.
    tp = np.arange(0, 2_000_000_000, 10_000_000)
    p = np.column_stack([tp * 1e-9, 0 * tp, 0 * tp])
    q = np.tile([1.0, 0, 0, 0], (len(tp), 1))
    order = np.r_[np.arange(50, len(tp)), np.arange(50), [60]]
    tw = np.arange(200_000_000, 1_800_000_000, 1_000_000)
    fn = 5.0 + tw * 1e-9
    d = Demonstration.from_streams(tp[order] + 10**18, p[order], q[order], tw + 10**18, fn)
    # Kept: poses within 50 ms of the force span, sorted, one per stamp; t from the first kept.
    assert d.t[0] == 0.0 and d.p[0, 0] == pytest.approx(0.15)
    assert d.p[-1, 0] == pytest.approx(1.84) and np.all(np.diff(d.t) > 0)
    within = (d.p[:, 0] > 0.2) & (d.p[:, 0] < 1.799)
    np.testing.assert_allclose(d.fn[within], 5.0 + d.p[within, 0], atol=1e-9)
    # Outside the force span: its end values.
    assert d.fn[0] == pytest.approx(5.2) and d.fn[-1] == pytest.approx(6.799)
    with pytest.raises(ValueError, match="hardly overlap"):
        Demonstration.from_streams(tp, p, q, tw + 10**10, fn)
    with pytest.raises(ValueError, match="force samples"):
        Demonstration.from_streams(tp, p, q, tw[:1], fn[:1])


def _still_then_moving(lead_s: float, tail_s: float, rate: float = 125.0) -> Demonstration:
    """At rest for ``lead_s`` (creeping 1 um/s, as an arm settling), a 2 s min-jerk move of
    0.1 m along x, at rest for ``tail_s``."""
    t = np.arange(0.0, lead_s + 2.0 + tail_s, 1.0 / rate)
    u = np.clip((t - lead_s) / 2.0, 0.0, 1.0)
    x = 0.1 * (10 * u**3 - 15 * u**4 + 6 * u**5) + 1e-6 * t
    return Demonstration.from_arrays(t, np.column_stack([x, 0 * t, 0 * t]), np.tile([1.0, 0, 0, 0], (len(t), 1)),
                                     np.where((u > 0.2) & (u < 0.8), 10.0, 0.0))


def test_without_still_ends_pins_where_the_motion_begins_whatever_the_wait():
    # The same move, recorded after a wait of 0.13 s or 0.23 s: once trimmed, the same samples.
    a, b = (_still_then_moving(lead, tail).without_still_ends() for lead, tail in ((0.128, 0.3), (0.232, 0.05)))
    assert len(a) == len(b) and a.t[0] == 0.0 == b.t[0]
    assert np.allclose(a.p, b.p, atol=1e-6) and np.array_equal(a.fn, b.fn)
    # One still sample either side of the motion, no more: the first and last steps move.
    speed = np.linalg.norm(np.diff(a.p, axis=0), axis=1) / np.diff(a.t)
    assert speed[0] > 0.002 and speed[-1] > 0.002
    assert 1.8 < a.duration < 2.0  # (a min-jerk move creeps below 2 mm/s at either end)


def test_a_tremor_before_the_tool_sets_off_does_not_move_the_cut():
    # demoV5: the recording's first samples twitched at 1-4 mm/s (0.03 mm in all), then the arm
    # stood still until it set off; cut at the first moving sample, it began 64 ms early.
    clean = _still_then_moving(0.232, 0.05)
    twitch = clean.p.copy()
    twitch[1:4, 0] += np.array([1e-5, 3e-5, 1e-5])  # a few hundredths of a millimetre
    shaken = Demonstration.from_arrays(clean.t, twitch, clean.q, clean.fn)
    speed = np.linalg.norm(np.diff(shaken.p, axis=0), axis=1) / np.diff(shaken.t)
    assert speed[:3].max() > 0.002  # moving, by the speed alone
    a, b = clean.without_still_ends(), shaken.without_still_ends()
    assert len(a) == len(b) and np.allclose(a.p, b.p, atol=1e-9)


def test_without_still_ends_keeps_a_turn_in_place_and_a_recording_that_never_stops():
    t = np.linspace(0.0, 2.0, 251)
    angle = np.where(t > 1.0, 0.5 * (t - 1.0), 0.0)  # still for 1 s, then turns at 0.5 rad/s
    q = np.column_stack([np.cos(angle / 2), 0 * t, 0 * t, np.sin(angle / 2)])
    d = Demonstration.from_arrays(t, np.zeros((len(t), 3)), q, np.zeros(len(t)))
    turned = d.without_still_ends()
    assert turned.duration == pytest.approx(1.0, abs=0.01)  # the turn is motion
    moving = Demonstration.from_arrays(t, np.column_stack([0.01 * t, 0 * t, 0 * t]), np.tile([1.0, 0, 0, 0], (251, 1)),
                                       np.zeros(251))
    assert len(moving.without_still_ends()) == 251
    still = Demonstration.from_arrays(t, np.zeros((251, 3)), np.tile([1.0, 0, 0, 0], (251, 1)), np.zeros(251))
    assert still.without_still_ends() is still
