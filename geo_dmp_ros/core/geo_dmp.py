"""The length-phase DMPs of the geo method: the Geo-DMP and the AL-DMP.

The paper's Geo-DMP is an orientation DMP whose phase is the geodesic length l (rad) the tool
has turned through on S3, not time; its companion, the AL-DMP, is a position DMP whose phase is
the arc length s (m). Both are fitted here from a demonstration resampled in progress
(:class:`~geo_dmp_ros.core.resample.PhaseReference`, which holds the monotone maps s(lambda)
and l(lambda)); :class:`~geo_dmp_ros.core.skill.SynchronizedSkill` reads them, and the force,
from one progress variable lambda, which is what keeps the three in step.

The Geo-DMP is fitted in goal-error coordinates by default
(:class:`~geo_dmp_ros.core.dmp.goal_error.GoalErrorDMP` over l: a linear DMP on
e = 2 log(g * conj(q)), stable for any remaining rotation). ``form="s3"`` gives the paper's
eq. 26 on S3 (:class:`~geo_dmp_ros.core.dmp.orientation.OrientationDMP` over l), whose spring
turns repulsive across the axis beyond 180 degrees of remaining rotation (METHOD.md).
"""
from __future__ import annotations

from typing import Literal

import numpy as np

from .dmp.euclidean import EuclideanDMP
from .dmp.goal_error import GoalErrorDMP
from .dmp.orientation import OrientationDMP
from .resample import PhaseReference, interp_quaternions, interp_rows, uniform_in

GeoForm = Literal["error", "s3"]

#: Below these totals a pass has no translation (m) or no rotation (rad) worth a DMP.
MIN_ARC = 1e-3
MIN_GEODESIC = float(np.deg2rad(0.5))


def _window(width: float, total: float, step: float) -> int:
    """An odd Savitzky-Golay window of ``width`` (at most an eighth of ``total``), in samples of ``step``."""
    return int(min(width, total / 8) / step) | 1


def fit_al_dmp(ref: PhaseReference, n_basis: int | None, spacing: float, window_m: float,
               a_z: float) -> EuclideanDMP | None:
    """The AL-DMP: position over arc length.

    Parameters
    ----------
    ref : PhaseReference
        The demonstration in progress; ``ref.s`` (M,) arc length in m, ``ref.p`` (M, 3) in m.
    n_basis : int or None
        Kernels (None: generalized cross-validation).
    spacing : float
        Grid spacing in arc length, m.
    window_m : float
        Savitzky-Golay window for the derivatives in arc length, m.
    a_z : float
        Spring gain.

    Returns
    -------
    EuclideanDMP or None
        None when the pass translates less than :data:`MIN_ARC`.
    """
    total = float(ref.s[-1])
    if total <= MIN_ARC:
        return None
    keep, s_grid = uniform_in(ref.s, max(int(total / spacing) + 1, 16))  # rests carry no length
    p_s = interp_rows(s_grid, ref.s[keep], ref.p[keep])
    return EuclideanDMP.fit(s_grid, p_s, n_basis=n_basis, start_at_rest=False, a_z=a_z,
                            smooth=_window(window_m, total, s_grid[1] - s_grid[0]))


def fit_geo_dmp(ref: PhaseReference, n_basis: int | None, rho: float, spacing: float, window_rad: float,
                a_z: float, form: GeoForm = "error") -> GoalErrorDMP | OrientationDMP | None:
    """The Geo-DMP: orientation over geodesic length.

    Parameters
    ----------
    ref : PhaseReference
        The demonstration in progress; ``ref.l`` (M,) geodesic length in rad, ``ref.q`` (M, 4)
        wxyz.
    n_basis : int or None
        Kernels (None: generalized cross-validation).
    rho : float
        Metres per radian of the combined progress: the grid spacing in l is ``spacing / rho``.
    spacing : float
        Progress grid spacing, m.
    window_rad : float
        Savitzky-Golay window for the derivatives in geodesic length, rad.
    a_z : float
        Spring gain.
    form : {"error", "s3"}
        Goal-error coordinates (default) or the paper's S3 form.

    Returns
    -------
    GoalErrorDMP or OrientationDMP or None
        None when the pass turns less than :data:`MIN_GEODESIC`.
    """
    if form not in ("error", "s3"):
        raise ValueError(f"geo_form must be 'error' or 's3', got {form!r}")
    total = float(ref.l[-1])
    if total <= MIN_GEODESIC:
        return None
    keep, l_grid = uniform_in(ref.l, max(int(total * rho / spacing) + 1, 200))
    q_l = interp_quaternions(l_grid, ref.l[keep], ref.q[keep])
    win = _window(window_rad, total, l_grid[1] - l_grid[0])
    dmp_class = OrientationDMP if form == "s3" else GoalErrorDMP
    return dmp_class.fit(l_grid, q_l, n_basis=n_basis, start_at_rest=False, a_z=a_z, smooth=win)
