"""Demonstrations shared by the surface tests (no ROS)."""
from __future__ import annotations

from typing import Sequence

import numpy as np

from geo_dmp_ros.core.demonstration import Demonstration


def outer_thirds(demos: Sequence[Demonstration], xc: float, half_gap: float = 0.05) -> list[Demonstration]:
    """Each pass cut to its stretches with local x = x - ``xc`` below -``half_gap`` and above
    ``half_gap`` (m): a part demonstrated on two patches with nothing in between."""
    pieces = []
    for d in demos:
        lx = d.p[:, 0] - xc
        for mask in (lx < -half_gap, lx > half_gap):
            idx = np.flatnonzero(mask)
            pieces.append(d.slice(int(idx[0]), int(idx[-1]) + 1))
    return pieces
