"""The control-loop (tuple) steppers of the time-based baselines compute what the DMPs' own
numpy ``step`` methods compute, and the tuple quaternion maths matches the array maths."""
import numpy as np
import pytest

from geo_dmp_ros.core import quat_tuple as qt
from geo_dmp_ros.core import quaternion as quat
from geo_dmp_ros.core.dmp.euclidean import EuclideanDMP
from geo_dmp_ros.core.dmp.fed_back import FedBackEuclidean, FedBackQuat, FedBackRiemannian
from geo_dmp_ros.core.dmp.orientation import OrientationDMP
from geo_dmp_ros.core.dmp.goal_error import GoalErrorDMP

DU = 0.004


@pytest.fixture(scope="module")
def motion():
    """A 2 s motion: a bent line and a 200-degree turn about a tilting axis, at 250 Hz."""
    t = np.arange(0.0, 2.0 + 1e-9, DU)
    p = np.column_stack([0.1 * t, 0.02 * np.sin(2 * t), 0.01 * t * t])
    axis = np.column_stack([0.3 * np.sin(t), 0.2 * np.ones_like(t), np.ones_like(t)])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    q = quat.make_continuous(quat.from_axis_angle(axis, np.deg2rad(200.0) * t / t[-1]))
    return t, p, q


def _measured(q: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The reference orientations perturbed by ~0.1 degree (a measurement, not the DMP's own state)."""
    noisy = q + rng.normal(0.0, 1e-3, q.shape)
    return noisy / np.linalg.norm(noisy, axis=1, keepdims=True)


def test_tuple_log_exp_and_products_match_the_array_forms():
    rng = np.random.default_rng(1)
    qs = rng.normal(size=(200, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    qs[0] = [1.0, 0.0, 0.0, 0.0]
    qs[1] = [-1.0, 0.0, 0.0, 0.0]
    qs[2] = [np.cos(1e-9), np.sin(1e-9), 0.0, 0.0]
    for a, b in zip(qs, np.roll(qs, 1, axis=0)):
        ta, tb = tuple(a), tuple(b)
        assert qt.multiply(ta, tb) == pytest.approx(tuple(quat.multiply(a, b)), abs=1e-15)
        assert qt.log(ta) == pytest.approx(tuple(quat.log(a)), abs=1e-14)
        assert qt.log_shortest(ta) == pytest.approx(tuple(quat.log_shortest(a)), abs=1e-14)
        v = tuple(quat.log(a))
        assert qt.exp(v) == pytest.approx(tuple(quat.exp(np.array(v))), abs=1e-15)
        assert qt.angle(ta, tb) == pytest.approx(float(quat.distance(a, b)), abs=1e-7)


def test_fed_back_euclidean_matches_the_dmp_step(motion):
    t, p, _q = motion
    dmp = EuclideanDMP.fit(t, p, smooth=25)
    fed = FedBackEuclidean(dmp, DU, len(t))
    rng = np.random.default_rng(2)
    meas = p + rng.normal(0.0, 1e-4, p.shape)
    z = np.zeros(3)
    for k in range(len(t) - 1):
        if k:
            z = (meas[k] - meas[k - 1]) / DU * dmp.length
        y_ref, z = dmp.step(meas[k], z, k * DU, DU)
        y = fed.step(tuple(meas[k]), k)
        np.testing.assert_allclose(y, y_ref, rtol=0, atol=1e-12)


def test_fed_back_quat_matches_the_dmp_step(motion):
    t, _p, q = motion
    dmp = OrientationDMP.fit(t, q, smooth=25)
    fed = FedBackQuat(dmp, DU, len(t))
    meas = _measured(q, np.random.default_rng(3))
    eta, r = np.zeros(3), dmp.initial_branch(dmp.q0)
    for k in range(len(t) - 1):
        if k:
            eta = 2.0 * quat.log_shortest(quat.multiply(meas[k], quat.conjugate(meas[k - 1]))) / DU * dmp.length
        q_ref, eta, r = dmp.step(meas[k], eta, r, k * DU, DU)
        q_next = fed.step(tuple(meas[k]), k)
        np.testing.assert_allclose(q_next, q_ref, rtol=0, atol=1e-12)


def test_fed_back_riemannian_matches_the_error_dmp_step(motion):
    t, _p, q = motion
    dmp = GoalErrorDMP.fit(t, q, smooth=25)
    fed = FedBackRiemannian(dmp, DU, len(t))
    meas = _measured(q, np.random.default_rng(4))
    r, e_prev, z = None, None, np.zeros(3)
    for k in range(len(t) - 1):
        e, r = dmp.error_of(meas[k], r)
        if e_prev is not None:
            z = (e - e_prev) / DU * dmp.error_dmp.length
        e_prev = e
        e_next, z = dmp.error_dmp.step(e, z, k * DU, DU)
        q_ref = quat.canonical(dmp.orientation_of(e_next))
        np.testing.assert_allclose(fed.step(tuple(meas[k]), k), q_ref, rtol=0, atol=1e-12)
