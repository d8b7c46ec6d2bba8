"""The cell report's time handling: transients counted in the simulation's own time."""
from __future__ import annotations

import numpy as np

from geo_dmp_ros.experiments.cell_report import Streams, grinding_mask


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
