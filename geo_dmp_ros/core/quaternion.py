"""Unit quaternions on S3 in (w, x, y, z) order: products, log/exp, distance, means.

Everything inside the core is **wxyz**; ROS messages are xyzw and are converted only in
``geo_dmp_ros.nodes.conversions``. All functions broadcast over leading axes: a quaternion
array has shape ``(..., 4)`` and a rotation vector ``(..., 3)``.

``log`` returns the *half-angle* vector (METHOD.md, eq. 20): for a rotation by angle theta
about unit axis n, ``log(q) = theta/2 * n``. ``exp`` is its inverse. The SO(3) distance is
``2 |log(q1 * conj(q2))|`` taken on the sign-canonical product, so it lies in [0, pi].
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])
#: Below this vector norm, log/exp use their Taylor forms.
_SMALL = 1e-8


def as_quaternions(q: ArrayLike, name: str = "quaternion", tol: float = 1e-3) -> Array:
    """Validate and normalize quaternions.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (w, x, y, z).
    name : str
        Name used in error messages.
    tol : float
        Allowed deviation of the norm from 1 before the input is refused.

    Returns
    -------
    ndarray, shape (..., 4)
        The quaternions, renormalized to unit norm.

    Raises
    ------
    ValueError
        If the shape is not (..., 4), a value is not finite, or a norm is off by more than tol.
    """
    arr = np.asarray(q, dtype=float)
    if arr.shape == (4,):  # one quaternion (the controller's every cycle): the same, in floats
        norm = math.sqrt(float(arr @ arr))
        if not math.isfinite(norm):
            raise ValueError(f"{name}: contains NaN or inf")
        if abs(norm - 1.0) > tol:
            raise ValueError(f"{name}: not a unit quaternion (norm {norm:.6g}, tolerance {tol})")
        return arr / norm
    if arr.shape[-1:] != (4,):
        raise ValueError(f"{name}: expected shape (..., 4) in (w, x, y, z) order, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains NaN or inf")
    norms = np.linalg.norm(arr, axis=-1)
    bad = np.abs(norms - 1.0) > tol
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        worst = np.atleast_1d(norms)[tuple(idx)]
        raise ValueError(
            f"{name}: not a unit quaternion (norm {worst:.6g} at index {tuple(int(i) for i in idx)}, "
            f"tolerance {tol})"
        )
    return arr / norms[..., None]


def multiply(q1: ArrayLike, q2: ArrayLike) -> Array:
    """Hamilton product q1 * q2 (eq. 6), shape (..., 4)."""
    a = np.asarray(q1, dtype=float)
    b = np.asarray(q2, dtype=float)
    w1, x1, y1, z1 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    w2, x2, y2, z2 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> Array:
    """Conjugate (w, -x, -y, -z), shape (..., 4); the inverse of a unit quaternion."""
    out = np.array(q, dtype=float, copy=True)
    out[..., 1:] *= -1.0
    return out


def canonical(q: ArrayLike) -> Array:
    """The representative with w >= 0 (same rotation), shape (..., 4)."""
    arr = np.asarray(q, dtype=float)
    return np.where(arr[..., :1] < 0.0, -arr, arr)


def log(q: ArrayLike) -> Array:
    """Half-angle log (eq. 20): atan2(|u|, w) u/|u|, 0 at the identity. Shape (..., 3).

    Not sign-canonicalized: log(-q) has norm pi - |log(q)|. Use :func:`log_shortest` for
    the rotation-shortest branch.
    """
    arr = np.asarray(q, dtype=float)
    w = arr[..., 0]
    u = arr[..., 1:]
    nu = np.linalg.norm(u, axis=-1)
    angle = np.arctan2(nu, w)
    # Near w = +1, atan2(|u|, w)/|u| -> 1/w (Taylor form, no 0/0). Near w = -1 the angle is
    # about pi and u/|u| is still exact in floating point for any |u| > 0; only u = 0 exactly
    # (a full turn, -identity) has no axis, and gets 0 here (see callers that unwrap).
    # (np.where on safe denominators, not np.errstate: this runs at 1 kHz.)
    scale = angle / np.where(nu > 0, nu, 1.0)
    near_identity = (nu <= _SMALL) & (w > 0)
    scale = np.where(near_identity, 1.0 / np.where(w > 0, w, 1.0), scale)
    return u * scale[..., None]


def log_shortest(q: ArrayLike) -> Array:
    """Half-angle log of the sign-canonical representative (|result| <= pi/2), shape (..., 3)."""
    return log(canonical(q))


def exp(r: ArrayLike) -> Array:
    """Exponential map (eq. 21) of a half-angle vector, shape (..., 3) -> (..., 4)."""
    arr = np.asarray(r, dtype=float)
    n = np.linalg.norm(arr, axis=-1)
    # sin(n)/n with its Taylor form near 0.
    sinc = np.where(n > _SMALL, np.sin(n) / np.where(n > _SMALL, n, 1.0), 1.0 - n * n / 6.0)
    return np.concatenate([np.cos(n)[..., None], arr * sinc[..., None]], axis=-1)


def distance(q1: ArrayLike, q2: ArrayLike) -> Array:
    """SO(3) rotation angle between q1 and q2 (eq. 22, sign-canonical), radians in [0, pi]."""
    rel = multiply(q1, conjugate(q2))
    return 2.0 * np.linalg.norm(log_shortest(rel), axis=-1)


def angle_error_deg(q_ref: ArrayLike, q: ArrayLike) -> Array:
    """Orientation error used in every report: angle of conj(q_ref) * q, in degrees."""
    return np.degrees(distance(q_ref, q))


def make_continuous(q: ArrayLike) -> Array:
    """Flip signs along axis 0 so that consecutive quaternions have q_k . q_{k-1} >= 0.

    Parameters
    ----------
    q : array_like, shape (N, 4)

    Returns
    -------
    ndarray, shape (N, 4)
        Same rotations, sign-continuous (METHOD.md trap 2).
    """
    arr = np.array(q, dtype=float, copy=True)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"make_continuous: expected shape (N, 4), got {arr.shape}")
    dots = np.einsum("ij,ij->i", arr[1:], arr[:-1])
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))])
    return arr * flips[:, None]


def slerp(q1: ArrayLike, q2: ArrayLike, t: ArrayLike) -> Array:
    """Shortest-path spherical interpolation q1 * exp(t log(conj(q1) q2)).

    Parameters
    ----------
    q1, q2 : array_like, shape (4,) or (..., 4)
    t : array_like, shape () or (...,)
        Interpolation parameter, 0 gives q1 and 1 gives q2 (up to sign).

    Returns
    -------
    ndarray, shape (..., 4)
    """
    rel = log_shortest(multiply(conjugate(q1), q2))
    tt = np.asarray(t, dtype=float)[..., None]
    return multiply(q1, exp(tt * rel))


def intrinsic_mean(
    q: ArrayLike,
    weights: ArrayLike | None = None,
    q_init: ArrayLike | None = None,
    tol: float = 1e-12,
    max_iter: int = 100,
) -> Array:
    """Weighted intrinsic (Karcher) mean on S3 (eqs. 5-7).

    Iterates q <- q * exp(sum_j w_j log(conj(q) q_j) / sum_j w_j), each q_j taken on the
    hemisphere of q, until the step is below ``tol`` (half-angle radians).

    Parameters
    ----------
    q : array_like, shape (N, 4)
        Samples (any signs).
    weights : array_like, shape (N,), optional
        Non-negative weights; uniform when omitted.
    q_init : array_like, shape (4,), optional
        Start of the iteration; the highest-weight sample when omitted.

    Returns
    -------
    ndarray, shape (4,)
        The mean, with w >= 0.
    """
    qs = np.asarray(q, dtype=float)
    if qs.ndim != 2 or qs.shape[1] != 4 or len(qs) == 0:
        raise ValueError(f"intrinsic_mean: expected shape (N, 4) with N >= 1, got {qs.shape}")
    w = np.ones(len(qs)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(qs),) or np.any(w < 0) or not np.all(np.isfinite(w)) or w.sum() <= 0:
        raise ValueError("intrinsic_mean: weights must be finite, non-negative, not all zero, one per sample")
    w = w / w.sum()
    mean = qs[int(np.argmax(w))] if q_init is None else np.asarray(q_init, dtype=float)
    for _ in range(max_iter):
        rel = multiply(conjugate(mean), qs)
        step = np.einsum("i,ij->j", w, log_shortest(rel))
        mean = multiply(mean, exp(step))
        mean /= np.linalg.norm(mean)
        if np.linalg.norm(step) < tol:
            break
    return canonical(mean)


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Array:
    """Quaternion of a rotation by ``angle`` (rad) about ``axis`` (normalized here)."""
    ax = np.asarray(axis, dtype=float)
    ax = ax / np.linalg.norm(ax, axis=-1, keepdims=True)
    return exp(0.5 * np.asarray(angle, dtype=float)[..., None] * ax)


def to_matrix(q: ArrayLike) -> Array:
    """Rotation matrices, shape (..., 4) -> (..., 3, 3)."""
    arr = np.asarray(q, dtype=float)
    if arr.shape == (4,):  # one quaternion (the controller's every cycle): the same, in floats
        return np.array(_matrix_rows(*arr.tolist()))
    return np.stack([np.stack(row, -1) for row in _matrix_rows(*np.moveaxis(arr, -1, 0))], axis=-2)


def _matrix_rows(w, x, y, z):  # floats or arrays alike
    """The rotation matrix of (w, x, y, z), as three rows of three entries."""
    return ((1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)))


def from_matrix(m: ArrayLike) -> Array:
    """Quaternion (w >= 0) of rotation matrices, shape (..., 3, 3) -> (..., 4).

    Uses the largest-diagonal branch (Shepperd) so it is accurate near 180 degrees.
    """
    mat = np.asarray(m, dtype=float)
    if mat.shape == (3, 3):  # one matrix (the controller's every cycle)
        q = _shepperd(mat.tolist())
        return np.array([-v for v in q] if q[0] < 0.0 else q)
    out = np.array([_shepperd(r) for r in mat.reshape(-1, 3, 3).tolist()]).reshape(-1, 4)
    return canonical(out).reshape(mat.shape[:-2] + (4,))


def _shepperd(r: list[list[float]]) -> list[float]:
    """Unit quaternion (either sign) of one rotation matrix (nested lists): the branch of the
    largest of the trace and the diagonal."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = r
    tr = r00 + r11 + r22
    k = max(range(4), key=(tr, r00, r11, r22).__getitem__)  # the first largest, as argmax
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = [0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s]
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        q = [(r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s]
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 + r11 - r00 - r22, 0.0))
        q = [(r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s]
    else:
        s = 2.0 * math.sqrt(max(1.0 + r22 - r00 - r11, 0.0))
        q = [(r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [v / norm for v in q]


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate vectors v (..., 3) by quaternions q (..., 4)."""
    return np.einsum("...ij,...j->...i", to_matrix(q), np.asarray(v, dtype=float))


def frame_from_z_and_x(z_axis: ArrayLike, x_hint: ArrayLike) -> Array:
    """Quaternion of the right-handed frame whose z axis is ``z_axis`` and whose x axis is the
    component of ``x_hint`` orthogonal to it. Shapes (..., 3) -> (..., 4)."""
    z = np.asarray(z_axis, dtype=float)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    xh = np.asarray(x_hint, dtype=float)
    x = xh - np.sum(xh * z, axis=-1, keepdims=True) * z
    nx = np.linalg.norm(x, axis=-1, keepdims=True)
    if np.any(nx < 1e-9):
        raise ValueError("frame_from_z_and_x: x_hint is parallel to z_axis")
    x = x / nx
    y = np.cross(z, x)
    return from_matrix(np.stack([x, y, z], axis=-1))
