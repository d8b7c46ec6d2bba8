"""Quaternion and S3 tools: exact at and near the identity and near pi."""
import numpy as np
import pytest

from geo_dmp_ros.core import quaternion as quat


def random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_product_is_associative_and_conjugate_inverts():
    a, b, c = random_quats(3)
    np.testing.assert_allclose(quat.multiply(quat.multiply(a, b), c), quat.multiply(a, quat.multiply(b, c)), atol=1e-12)
    np.testing.assert_allclose(quat.multiply(a, quat.conjugate(a)), quat.IDENTITY, atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-7, 1e-3, 1.0, np.pi - 1e-6, np.pi])
def test_log_exp_roundtrip_and_distance(angle):
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q = quat.from_axis_angle(axis, angle)
    r = quat.log(q)
    np.testing.assert_allclose(np.linalg.norm(r), angle / 2, atol=1e-12)
    np.testing.assert_allclose(quat.exp(r), q, atol=1e-12)
    assert quat.distance(q, quat.IDENTITY) == pytest.approx(angle, abs=1e-9)


def test_distance_is_sign_invariant_and_bounded():
    q = random_quats(200, seed=1)
    p = random_quats(200, seed=2)
    d = quat.distance(q, p)
    assert np.all(d >= 0) and np.all(d <= np.pi + 1e-12)
    np.testing.assert_allclose(quat.distance(q, -p), d, atol=1e-12)
    np.testing.assert_allclose(quat.distance(q, -q), 0.0, atol=1e-7)


def test_make_continuous_removes_sign_flips():
    q = quat.from_axis_angle([0, 0, 1], np.linspace(0, 5, 50))
    flipped = q * np.where(np.arange(50) % 3 == 0, -1, 1)[:, None]
    cont = quat.make_continuous(flipped)
    assert np.all(np.einsum("ij,ij->i", cont[1:], cont[:-1]) > 0)
    np.testing.assert_allclose(quat.distance(cont, q), 0.0, atol=1e-7)


def test_intrinsic_mean_of_mixed_signs_and_weights():
    centre = quat.from_axis_angle([1, 1, 0], 0.7)
    offsets = quat.from_axis_angle([[0, 0, 1], [0, 0, 1], [1, 0, 0], [1, 0, 0]], [0.2, -0.2, 0.1, -0.1])
    samples = quat.multiply(centre, offsets) * np.array([1, -1, -1, 1])[:, None]
    m = quat.intrinsic_mean(samples)
    assert quat.distance(m, centre) < 1e-9
    # Euclidean averaging of these signs collapses; the intrinsic mean does not.
    assert np.linalg.norm(samples.mean(axis=0)) < 0.6
    w = quat.intrinsic_mean(quat.from_axis_angle([[0, 0, 1]] * 2, [0.0, 0.4]), weights=[3.0, 1.0])
    assert quat.distance(w, quat.from_axis_angle([0, 0, 1], 0.1)) < 1e-9


def test_slerp_and_matrix_conversions_near_pi():
    a = quat.IDENTITY
    b = quat.from_axis_angle([0, 1, 0], np.pi - 1e-9)
    np.testing.assert_allclose(quat.distance(quat.slerp(a, b, 0.5), quat.from_axis_angle([0, 1, 0], (np.pi - 1e-9) / 2)), 0, atol=1e-7)
    for q in np.vstack([random_quats(20, 3), b[None]]):
        assert quat.distance(quat.from_matrix(quat.to_matrix(q)), q) < 1e-7


def test_validation_errors_name_the_problem():
    with pytest.raises(ValueError, match="shape"):
        quat.as_quaternions([1, 0, 0])
    with pytest.raises(ValueError, match="NaN"):
        quat.as_quaternions([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match="not a unit quaternion"):
        quat.as_quaternions([2.0, 0, 0, 0])


def test_one_quaternion_and_one_matrix_take_the_same_values_as_a_batch() -> None:
    # to_matrix, from_matrix and as_quaternions have float fast paths for a single input (the
    # controller's every cycle): they must agree with the broadcasting code to rounding.
    rng = np.random.default_rng(7)
    qs = rng.normal(size=(200, 4))
    qs /= np.linalg.norm(qs, axis=1, keepdims=True)
    qs[:4] = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, -1]]  # each Shepperd branch, 180 deg
    mats = quat.to_matrix(qs)
    batch = quat.from_matrix(mats)
    for q, m, b in zip(qs, mats, batch):
        assert np.allclose(quat.to_matrix(q), m, rtol=0, atol=1e-15)
        assert np.allclose(quat.from_matrix(m), b, rtol=0, atol=1e-15) and quat.from_matrix(m)[0] >= 0
        assert np.allclose(quat.as_quaternions(q * 1.0005), quat.as_quaternions(q[None] * 1.0005)[0],
                           rtol=0, atol=1e-15)
    assert np.allclose(np.abs(np.sum(batch * qs, axis=1)), 1.0)  # the same rotations
    with pytest.raises(ValueError, match="NaN"):
        quat.as_quaternions([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match="not a unit quaternion"):
        quat.as_quaternions([1.1, 0, 0, 0])
