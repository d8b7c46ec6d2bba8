"""The Geo-DMP and the AL-DMP fitted from a demonstration in progress (core/geo_dmp.py): each
reproduces its demonstration over its own length, a pass without rotation or translation gets
none, and a bad form is refused whatever the pass."""
from __future__ import annotations

import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.demonstration import Demonstration
from geo_dmp_ros.core.dmp.goal_error import GoalErrorDMP
from geo_dmp_ros.core.dmp.orientation import OrientationDMP
from geo_dmp_ros.core.geo_dmp import fit_al_dmp, fit_geo_dmp
from geo_dmp_ros.core.resample import DEFAULT_RHO, build_reference, interp_quaternions, interp_rows, uniform_in

FIT = dict(n_basis=None, spacing=0.0005)


@pytest.fixture(scope="module")
def reference(chamfer_clean_short: Demonstration):
    return build_reference(chamfer_clean_short)


@pytest.mark.parametrize("form, cls", [("error", GoalErrorDMP), ("s3", OrientationDMP)])
def test_the_geo_dmp_reproduces_the_orientation_over_geodesic_length(reference, form, cls) -> None:
    dmp = fit_geo_dmp(reference, rho=DEFAULT_RHO, window_rad=0.35, a_z=25.0, form=form, **FIT)
    assert isinstance(dmp, cls)
    l_roll, q_roll, _ = dmp.rollout(n=2000)
    # Its phase is geodesic length: it runs over the demonstration's total turn, in rad.
    assert l_roll[-1] == pytest.approx(reference.l[-1], rel=1e-6)
    keep, _ = uniform_in(reference.l, 2)
    q_demo = interp_quaternions(l_roll, reference.l[keep], reference.q[keep])
    err_deg = np.rad2deg(quat.distance(q_roll, q_demo))
    assert err_deg.max() < 0.25, err_deg.max()  # 0.05 (error) and 0.01 deg (s3) measured over a 272 deg turn
    assert quat.distance(q_roll[-1], reference.q[-1]) < np.deg2rad(0.05)  # it ends at the goal


def test_the_al_dmp_reproduces_the_position_over_arc_length(reference) -> None:
    dmp = fit_al_dmp(reference, window_m=0.02, a_z=25.0, **FIT)
    s_roll, p_roll, _ = dmp.rollout(n=2000)
    assert s_roll[-1] == pytest.approx(reference.s[-1], rel=1e-6)
    keep, _ = uniform_in(reference.s, 2)
    p_demo = interp_rows(s_roll, reference.s[keep], reference.p[keep])
    assert np.linalg.norm(p_roll - p_demo, axis=1).max() < 1e-4  # 7 um measured


def _line(rotate_deg: float, travel_m: float) -> Demonstration:
    """A 2 s pass along x turning about z, at 1 kHz."""
    t = np.linspace(0.0, 2.0, 2001)
    u = 0.5 - 0.5 * np.cos(np.pi * t / 2.0)
    p = np.column_stack([travel_m * u, np.zeros_like(t), np.zeros_like(t)])
    half = np.deg2rad(rotate_deg) * u / 2
    q = np.column_stack([np.cos(half), np.zeros_like(t), np.zeros_like(t), np.sin(half)])
    return Demonstration(t=t, p=p, q=q, fn=np.full_like(t, 10.0))


def test_no_dmp_where_the_pass_does_not_turn_or_does_not_move() -> None:
    straight = build_reference(_line(0.0, 0.1))
    assert fit_geo_dmp(straight, rho=DEFAULT_RHO, window_rad=0.35, a_z=25.0, **FIT) is None
    assert fit_al_dmp(straight, window_m=0.02, a_z=25.0, **FIT) is not None
    turning = build_reference(_line(30.0, 0.0))
    assert fit_al_dmp(turning, window_m=0.02, a_z=25.0, **FIT) is None
    assert fit_geo_dmp(turning, rho=DEFAULT_RHO, window_rad=0.35, a_z=25.0, **FIT) is not None


def test_a_bad_form_is_refused_even_without_rotation() -> None:
    straight = build_reference(_line(0.0, 0.1))
    with pytest.raises(ValueError, match="geo_form must be 'error' or 's3', got 'quat'"):
        fit_geo_dmp(straight, rho=DEFAULT_RHO, window_rad=0.35, a_z=25.0, form="quat", **FIT)  # type: ignore[arg-type]
