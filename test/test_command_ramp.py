"""sim/command_ramp: the simulated drive's first-order hold between the controller's set-points."""
import numpy as np
import pytest

from geo_dmp_ros.sim.command_ramp import CommandRamp


def test_a_command_is_reached_by_a_linear_ramp_over_its_steps_then_held():
    ramp = CommandRamp(np.zeros(7), steps=8)
    assert np.array_equal(ramp.step(), np.zeros(7))  # nothing commanded: the start holds
    target = np.linspace(0.1, 0.7, 7)
    ramp.command(target)
    seen = np.array([ramp.step() for _ in range(10)])
    for k in range(8):
        np.testing.assert_allclose(seen[k], target * (k + 1) / 8, rtol=0, atol=1e-15)
    assert np.array_equal(seen[7], target) and np.array_equal(seen[9], target)  # exact at the end, then held
    assert np.array_equal(ramp.value, target) and np.array_equal(ramp.target, target)


def test_a_command_mid_ramp_starts_from_where_the_set_point_is_no_jump():
    ramp = CommandRamp(np.zeros(3), steps=4)
    ramp.command(np.ones(3))
    ramp.step(), ramp.step()  # half-way: 0.5
    ramp.command(-np.ones(3))
    out = np.array([ramp.step() for _ in range(4)])
    np.testing.assert_allclose(out[:, 0], [0.5 - 1.5 * k / 4 for k in range(1, 5)], atol=1e-15)
    steps = np.abs(np.diff(np.vstack([[0.5] * 3, out]), axis=0))
    assert steps.max() <= 1.5 / 4 + 1e-15  # never more than the ramp's slope per step


def test_one_step_is_the_zero_order_hold_and_hold_jumps_without_a_ramp():
    zoh = CommandRamp(np.zeros(2), steps=1)
    zoh.command([0.3, -0.2])
    assert np.array_equal(zoh.step(), [0.3, -0.2])  # whole at the next step, as before the ramp
    ramp = CommandRamp(np.zeros(2), steps=8)
    ramp.command([1.0, 1.0])
    ramp.step()
    ramp.hold([0.2, 0.4])  # the drive holds the measured joints: there at once, and it stays
    assert np.array_equal(ramp.step(), [0.2, 0.4]) and np.array_equal(ramp.step(), [0.2, 0.4])


def test_the_returned_set_point_is_a_copy():
    ramp = CommandRamp(np.zeros(2), steps=2)
    out = ramp.step()
    out[:] = 9.0
    assert np.array_equal(ramp.step(), [0.0, 0.0])


@pytest.mark.parametrize("steps", [0, -1, 2.5])
def test_a_ramp_needs_a_whole_positive_number_of_steps(steps):
    with pytest.raises(ValueError, match="steps must be an integer >= 1"):
        CommandRamp(np.zeros(7), steps=steps)
