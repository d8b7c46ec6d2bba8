"""The quaternion functions (core/quaternion.py, wxyz) against an independent implementation,
scipy.spatial.transform.Rotation (xyzw): products, inverses, log/exp as rotation vectors, the
SO(3) distance, slerp, matrices, rotating vectors and the intrinsic mean, on random rotations
and on rotations at the identity and near pi."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from geo_dmp_ros.core import quaternion as quat


def _xyzw(q: np.ndarray) -> np.ndarray:
    return np.roll(q, -1, axis=-1)


def _wxyz(q: np.ndarray) -> np.ndarray:
    return np.roll(q, 1, axis=-1)


def _same_rotation(q_wxyz: np.ndarray, r: Rotation, atol: float = 1e-10) -> None:
    """Equal up to the sign of the quaternion (q and -q are one rotation)."""
    theirs = _wxyz(r.as_quat())
    dots = np.abs(np.sum(np.asarray(q_wxyz) * theirs, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=atol)


@pytest.fixture(scope="module")
def rotations() -> np.ndarray:
    """200 random rotations, the identity, and rotations by pi and pi - 1e-9 (wxyz, both signs)."""
    rng = np.random.default_rng(7)
    q = _wxyz(Rotation.random(200, random_state=rng).as_quat())
    q[::2] *= -1.0  # both hemispheres
    special = quat.from_axis_angle(np.array([[0, 0, 1.0], [1, 0, 0], [0.3, -0.2, 0.9], [0, 1, 0]]),
                                   np.array([0.0, np.pi, np.pi - 1e-9, 1e-9]))
    return np.concatenate([q, special])


def test_product_and_inverse(rotations) -> None:
    a, b = rotations, np.roll(rotations, 1, axis=0)
    ra, rb = Rotation.from_quat(_xyzw(a)), Rotation.from_quat(_xyzw(b))
    _same_rotation(quat.multiply(a, b), ra * rb)
    _same_rotation(quat.conjugate(a), ra.inv())


def test_log_and_exp_are_half_rotation_vectors(rotations) -> None:
    r = Rotation.from_quat(_xyzw(rotations))
    rotvec = r.as_rotvec()  # angle in [0, pi]
    half = quat.log(quat.canonical(rotations))
    # Exactly at pi the axis sign is a convention: compare as rotations there.
    np.testing.assert_allclose(np.linalg.norm(2 * half, axis=1), np.linalg.norm(rotvec, axis=1), atol=1e-9)
    away = np.linalg.norm(rotvec, axis=1) < np.pi - 1e-6
    np.testing.assert_allclose(2 * half[away], rotvec[away], atol=1e-9)
    _same_rotation(quat.exp(0.5 * rotvec), r)


def test_distance_is_the_angle_of_the_relative_rotation(rotations) -> None:
    a, b = rotations, np.roll(rotations, 3, axis=0)
    rel = Rotation.from_quat(_xyzw(a)).inv() * Rotation.from_quat(_xyzw(b))
    np.testing.assert_allclose(quat.distance(a, b), rel.magnitude(), atol=1e-9)
    np.testing.assert_allclose(np.rad2deg(quat.distance(a, b)), quat.angle_error_deg(a, b), atol=1e-9)


def test_slerp_matches_scipy(rotations) -> None:
    t = np.linspace(0.0, 1.0, 11)
    for k in range(0, 200, 40):
        q1, q2 = rotations[k], rotations[k + 1]
        theirs = Slerp([0.0, 1.0], Rotation.from_quat(_xyzw(np.stack([q1, q2]))))(t)
        _same_rotation(quat.slerp(q1, q2, t), theirs, atol=1e-9)


def test_matrices_and_rotating_vectors(rotations) -> None:
    r = Rotation.from_quat(_xyzw(rotations))
    np.testing.assert_allclose(quat.to_matrix(rotations), r.as_matrix(), atol=1e-12)
    _same_rotation(quat.from_matrix(r.as_matrix()), r, atol=1e-9)
    v = np.random.default_rng(3).normal(size=(len(rotations), 3))
    np.testing.assert_allclose(quat.rotate(rotations, v), r.apply(v), atol=1e-12)


def test_intrinsic_mean_against_scipy() -> None:
    rng = np.random.default_rng(11)
    centre = Rotation.from_rotvec([0.4, -1.2, 2.0])
    # Two rotations: both means are the geodesic midpoint.
    pair = Rotation.from_rotvec([[0.1, 0.2, 0.3], [1.0, -0.4, 0.2]])
    _same_rotation(quat.intrinsic_mean(_wxyz(pair.as_quat())), pair.mean(), atol=1e-9)
    # A tight cluster (5 deg spread), any signs, with weights: the Karcher mean and scipy's
    # chordal mean differ only at third order in the spread.
    cluster = centre * Rotation.from_rotvec(rng.normal(scale=np.deg2rad(5), size=(50, 3)))
    q = _wxyz(cluster.as_quat())
    q[::3] *= -1.0
    w = rng.uniform(0.1, 1.0, size=50)
    mean = quat.intrinsic_mean(q, w)
    ours = Rotation.from_quat(_xyzw(mean))
    assert (ours.inv() * cluster.mean(weights=w)).magnitude() < np.deg2rad(0.01)
    # The Karcher mean is where the weighted log map sums to zero (scipy's own rotation vectors).
    residual = (ours.inv() * cluster).as_rotvec()
    np.testing.assert_allclose(np.einsum("i,ij->j", w, residual), 0.0, atol=1e-9)
