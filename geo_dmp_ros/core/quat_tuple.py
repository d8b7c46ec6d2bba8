"""Single quaternions as plain 4-tuples of floats (w, x, y, z), for the control loops.

The same maths as :mod:`.quaternion`, without arrays: at one quaternion per call, numpy's
per-call overhead is most of the cost (a Quat-DMP step took ~480 us through the array
functions, ~20 us like this). Use :mod:`.quaternion` for anything batched.
"""
from __future__ import annotations

import math

Q4 = tuple[float, float, float, float]
V3 = tuple[float, float, float]

#: Below this vector norm, log/exp use their Taylor forms (as in :mod:`.quaternion`).
_SMALL = 1e-8


def multiply(a: Q4, b: Q4) -> Q4:
    """Hamilton product a * b."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return (w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2)


def conjugate(q: Q4) -> Q4:
    """(w, -x, -y, -z): the inverse of a unit quaternion."""
    return (q[0], -q[1], -q[2], -q[3])


def negate(q: Q4) -> Q4:
    """-q: the same rotation on the other sheet of S3."""
    return (-q[0], -q[1], -q[2], -q[3])


def dot(a: Q4, b: Q4) -> float:
    """Four-dimensional inner product."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]


def normalized(q: Q4) -> Q4:
    """q / |q|."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def canonical(q: Q4) -> Q4:
    """The representative with w >= 0."""
    return negate(q) if q[0] < 0.0 else q


def log(q: Q4) -> V3:
    """Half-angle log atan2(|u|, w) u/|u| (not sign-canonical; see :func:`.quaternion.log`)."""
    w, x, y, z = q
    nu = math.sqrt(x * x + y * y + z * z)
    if nu <= _SMALL and w > 0.0:
        s = 1.0 / w
    elif nu > 0.0:
        s = math.atan2(nu, w) / nu
    else:
        s = 0.0
    return (x * s, y * s, z * s)


def log_shortest(q: Q4) -> V3:
    """Half-angle log of the sign-canonical representative (norm <= pi/2)."""
    return log(canonical(q))


def exp(v: V3) -> Q4:
    """Exponential map of a half-angle vector."""
    x, y, z = v
    n = math.sqrt(x * x + y * y + z * z)
    s = math.sin(n) / n if n > _SMALL else 1.0 - n * n / 6.0
    return (math.cos(n), x * s, y * s, z * s)


def angle(a: Q4, b: Q4) -> float:
    """Rotation angle between two unit quaternions, rad in [0, pi]."""
    d = abs(dot(a, b))
    return 2.0 * math.acos(d if d < 1.0 else 1.0)
