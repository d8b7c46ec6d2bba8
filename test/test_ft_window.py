"""The controller's ROS-free cycle inputs: the F/T window, the pressing decision, the stamp pacing."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from geo_dmp_ros.robot import control_law as law
from geo_dmp_ros.robot.controller import (EARLY_TOLERANCE_NS, GRID_TOLERANCE_NS, GrindingController, cycle_due,
                                          lockstep_cycle_due)
from geo_dmp_ros.robot.ft_window import PRESSING_WINDOW_NS, FtWindow
from geo_dmp_ros.robot.kinematics import DEFAULT_POSTURE, RobotModel

MS = 1_000_000


def _w(fn: float, fx: float = 0.0) -> np.ndarray:
    """A reading pressing with fn N (environment on tool: force.z = -fn)."""
    return np.array([fx, 0.0, -fn, 0.0, 0.1 * fn, 0.0])


# -- the cycle's wrench ----------------------------------------------------------------------------

def test_cycle_wrench_is_the_mean_of_the_cycle_readings() -> None:
    win = FtWindow()
    np.testing.assert_array_equal(win.cycle_wrench(60.0), np.zeros(6))  # nothing yet: zeros
    for k, fn in enumerate((10.0, 12.0, 14.0, 16.0)):
        win.add(k * MS, _w(fn, fx=k))
    assert win.count == 4
    np.testing.assert_allclose(win.cycle_wrench(60.0), _w(13.0, fx=1.5), rtol=0, atol=1e-12)
    assert win.count == 0
    # The next cycle starts afresh.
    win.add(4 * MS, _w(20.0))
    np.testing.assert_array_equal(win.cycle_wrench(60.0), _w(20.0))


def test_cycle_wrench_without_readings_is_the_latest() -> None:
    win = FtWindow()
    win.add(0, _w(3.0))
    win.add(MS, _w(5.0))
    win.cycle_wrench(60.0)
    latest = win.cycle_wrench(60.0)
    assert latest is win.latest
    np.testing.assert_array_equal(latest, _w(5.0))


def test_cycle_wrench_is_the_peak_over_max_force() -> None:
    """One reading over max_force among weaker ones: the law gets that one, not the mean."""
    win = FtWindow()
    for k, fn in enumerate((10.0, 70.0, 10.0, 10.0)):
        win.add(k * MS, _w(fn))
    np.testing.assert_array_equal(win.cycle_wrench(60.0), _w(70.0))
    # The peak is the cycle's: a later cycle's weaker readings are averaged again.
    for k, fn in enumerate((10.0, 20.0), start=4):
        win.add(k * MS, _w(fn))
    np.testing.assert_allclose(win.cycle_wrench(60.0), _w(15.0), atol=1e-12)
    # At max_force itself the mean stands; the peak is the strongest press (largest -w[2]).
    for k, fn in enumerate((60.0, 20.0, -5.0), start=6):
        win.add(k * MS, _w(fn))
    np.testing.assert_allclose(win.cycle_wrench(60.0), _w(25.0), atol=1e-12)
    win.add(9 * MS, _w(-80.0))  # pulling, not pressing: never the peak's case
    win.add(10 * MS, _w(-90.0))
    np.testing.assert_allclose(win.cycle_wrench(60.0), _w(-85.0), atol=1e-12)


# -- the pressing mean -------------------------------------------------------------------------------

def test_pressing_mean_covers_the_last_20_ms_by_stamp() -> None:
    win = FtWindow()
    assert win.pressing_mean() is None
    for k in range(21):  # 0 .. 20 ms at 1 kHz: all within 20 ms of the newest
        win.add(k * MS, _w(float(k)))
    assert win.pressing_mean() == pytest.approx(10.0)
    win.add(21 * MS, _w(21.0))  # the 0 ms reading falls out
    assert win.pressing_mean() == pytest.approx(np.mean(np.arange(1, 22)))
    # A slower driver (every 10 ms): the window is 20 ms whatever the rate.
    slow = FtWindow()
    for k, fn in enumerate((1.0, 2.0, 3.0, 4.0)):
        slow.add(k * 10 * MS, _w(fn))
    assert slow.pressing_mean() == pytest.approx(3.0)  # 10, 20, 30 ms
    assert PRESSING_WINDOW_NS == 20 * MS
    # The cycle's wrench does not touch the pressing window.
    win.cycle_wrench(60.0)
    assert win.pressing_mean() == pytest.approx(np.mean(np.arange(1, 22)))


def test_pressing_mean_restarts_when_the_clock_goes_back() -> None:
    win = FtWindow()
    for k in range(10):
        win.add(1000 * MS + k * MS, _w(30.0))
    win.add(5 * MS, _w(2.0))  # the driver restarted
    assert win.pressing_mean() == 2.0


# -- contact detection ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return RobotModel("disc")


def test_pressing_decision(robot) -> None:
    ctl = GrindingController(robot)
    contact = ctl.params.contact_force
    assert not ctl.pressing(None, False)  # before reset: no law state
    assert ctl.pressing(None, True)
    ctl.reset(DEFAULT_POSTURE)
    assert not ctl.pressing(None, False) and not ctl.pressing(contact, False)  # the threshold is exclusive
    assert ctl.pressing(contact + 0.1, False)  # contact felt
    assert ctl.pressing(0.0, True)  # a force wanted
    for phase, presses in ((law.Phase.FREE, False), (law.Phase.APPROACH, True), (law.Phase.CONTACT, True)):
        ctl.state = replace(ctl.state, phase=phase)
        assert ctl.pressing(None, False) is presses
    # A retract under way presses, a finished one does not, whatever force is asked for.
    ctl.state = replace(ctl.state, phase=law.Phase.CONTACT, ff_force=10.0)
    ctl.trip("test")
    assert ctl.in_fault and not ctl.retract_done
    assert ctl.pressing(None, False) and ctl.pressing(None, True)
    ctl.state = replace(ctl.state, ff_force=0.0, lift=ctl.params.lift_distance)
    assert ctl.retract_done
    assert not ctl.pressing(None, True) and not ctl.pressing(0.0, True)
    assert ctl.pressing(contact + 1.0, False)  # still felt: pressing


# -- stamp pacing ----------------------------------------------------------------------------------

def test_cycle_due_every_control_period_of_stamps() -> None:
    rate = 125.0  # 8 ms
    assert cycle_due(123, None, rate)
    assert not cycle_due(8 * MS - EARLY_TOLERANCE_NS - 1, 0, rate)
    assert cycle_due(8 * MS - EARLY_TOLERANCE_NS, 0, rate)  # half a 1 kHz period early is on time
    assert cycle_due(30 * MS, 0, rate)  # dropped messages: due at once, not slower
    assert not cycle_due(5 * MS, 5 * MS, rate)
    assert cycle_due(4 * MS, 5 * MS, rate)  # the driver's clock went back
    # 1 kHz stamps with a little jitter pace a 125 Hz cycle: every 8th.
    last, ticks = None, []
    for k in range(80):
        stamp = k * MS + (100_000 if k % 3 else -100_000)
        if cycle_due(stamp, last, rate):
            last = stamp
            ticks.append(k)
    assert ticks == list(range(0, 80, 8))


def test_lockstep_cycle_due_on_the_grid_once() -> None:
    rate = 125.0
    assert lockstep_cycle_due(16 * MS, None, rate)
    assert not lockstep_cycle_due(16 * MS, 16 * MS, rate)  # the same stamp again
    assert lockstep_cycle_due(24 * MS, 16 * MS, rate)
    assert lockstep_cycle_due(24 * MS + GRID_TOLERANCE_NS - 1, 16 * MS, rate)
    assert lockstep_cycle_due(24 * MS - GRID_TOLERANCE_NS + 1, 16 * MS, rate)
    assert not lockstep_cycle_due(24 * MS + GRID_TOLERANCE_NS, 16 * MS, rate)
    assert not lockstep_cycle_due(20 * MS, 16 * MS, rate)  # between grid points
    ticks = [k for k in range(50) if lockstep_cycle_due(k * MS, None, rate)]
    assert ticks == list(range(0, 50, 8))
    # A rate whose period is not whole nanoseconds: rounded.
    assert lockstep_cycle_due(3 * 3_333_333, None, 300.0) and lockstep_cycle_due(3 * 3_333_334, None, 300.0)
