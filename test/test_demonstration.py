"""The Demonstration record: the contact segment of a recorded pass."""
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
