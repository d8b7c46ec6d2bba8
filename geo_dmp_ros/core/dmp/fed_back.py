"""Time-based DMPs stepped from the measured state, in plain floats for the control loop.

Each class here advances one fitted DMP by one clock step ``du`` from the *measured* value and
the velocity finite-differenced from the previous measurement (the baselines'
:class:`~geo_dmp_ros.core.skill.TimeIndexedSkill` feedback). The clock does not depend on the
feedback, so the forcing is tabulated at every step's u when the stepper is built. The maths
is that of the DMPs' own ``step`` methods (semi-implicit Euler), written on tuples: a step
through the numpy forms cost ~480 us, most of it per-call overhead, too much for a 1 kHz
thread sharing its interpreter with an executor.
"""
from __future__ import annotations

import numpy as np

from .. import quat_tuple as qt
from ..quat_tuple import Q4
from .euclidean import EuclideanDMP
from .orientation import OrientationDMP
from .goal_error import GoalErrorDMP

Vec = tuple[float, ...]


def _forcing_table(dmp: EuclideanDMP | OrientationDMP, du: float, n_steps: int) -> list[Vec]:
    """F at u = k du for k = 0..n_steps, as tuples."""
    return [tuple(r) for r in dmp.forcing(np.arange(n_steps + 1) * du).tolist()]


def _goal_error(goal: Q4, q: Q4, r_prev: Q4) -> tuple[Q4, tuple[float, float, float]]:
    """r = g * conj(q) on the branch continuous with ``r_prev`` (METHOD.md trap 3), and its
    half-angle log."""
    r = qt.multiply(goal, qt.conjugate(q))
    if qt.dot(r, r_prev) < 0.0:
        r = qt.negate(r)
    return r, qt.log(r)


class FedBackEuclidean:
    """A Euclidean DMP (any dimension) stepped from the measured value and velocity.

    Parameters
    ----------
    dmp : EuclideanDMP
        The fitted DMP with the pass's endpoints.
    du : float
        Clock step in the DMP's domain units (s of demonstration time).
    n_steps : int
        Steps to tabulate the forcing for; later steps reuse the last value.
    """

    def __init__(self, dmp: EuclideanDMP, du: float, n_steps: int) -> None:
        self.y: Vec = tuple(float(v) for v in dmp.y0)
        self.z: Vec = (0.0,) * len(self.y)
        self.du = float(du)
        self._goal: Vec = tuple(float(v) for v in dmp.goal)
        self._a_z, self._b_z, self._length = float(dmp.a_z), float(dmp.b_z), float(dmp.length)
        self._forcing = _forcing_table(dmp, du, n_steps)
        self._prev: Vec | None = None

    def step(self, y_meas: Vec, k: int) -> Vec:
        """Advance from the measured value at step k; returns the next value y (shape (D,))."""
        du, length, a_z, b_z = self.du, self._length, self._a_z, self._b_z
        prev = self._prev
        if prev is not None:
            # Measured velocity in DMP units: z = U dy/du.
            self.z = tuple((m - p) / du * length for m, p in zip(y_meas, prev))
        self._prev = y_meas
        f = self._forcing[min(k, len(self._forcing) - 1)]
        z = tuple(zi + du * (a_z * (b_z * (g - yi) - zi) + fi) / length
                  for yi, zi, g, fi in zip(y_meas, self.z, self._goal, f))
        self.z = z
        self.y = tuple(yi + du * zi / length for yi, zi in zip(y_meas, z))
        return self.y


class FedBackQuat:
    """A Quat-DMP stepped from the measured orientation and rotation rate (wxyz tuples)."""

    def __init__(self, dmp: OrientationDMP, du: float, n_steps: int) -> None:
        self.q: Q4 = tuple(float(v) for v in dmp.q0)  # type: ignore[assignment]
        self.du = float(du)
        self._goal: Q4 = tuple(float(v) for v in dmp.goal)  # type: ignore[assignment]
        self._r: Q4 = tuple(float(v) for v in dmp.initial_branch(dmp.q0))  # type: ignore[assignment]
        self._a_z, self._b_z, self._length = float(dmp.a_z), float(dmp.b_z), float(dmp.length)
        self._eta: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self._forcing = _forcing_table(dmp, du, n_steps)
        self._prev: Q4 | None = None

    def step(self, q_meas: Q4, k: int) -> Q4:
        """Advance from the measured unit quaternion at step k; returns the next orientation."""
        du, length, a_z, b_z = self.du, self._length, self._a_z, self._b_z
        if self._prev is not None:
            w = qt.log_shortest(qt.multiply(q_meas, qt.conjugate(self._prev)))
            self._eta = (2.0 * w[0] / du * length, 2.0 * w[1] / du * length, 2.0 * w[2] / du * length)
        self._prev = q_meas
        f = self._forcing[min(k, len(self._forcing) - 1)]
        self._r, lr = _goal_error(self._goal, q_meas, self._r)
        eta = tuple(ei + du * (a_z * (b_z * 2.0 * li - ei) + fi) / length
                    for ei, li, fi in zip(self._eta, lr, f))
        self._eta = eta  # type: ignore[assignment]
        h = 0.5 * du / length
        self.q = qt.normalized(qt.multiply(qt.exp((h * eta[0], h * eta[1], h * eta[2])), q_meas))
        return self.q


class FedBackRiemannian:
    """A goal-error (Koutras-Doulgeri) DMP stepped from the measured orientation."""

    def __init__(self, dmp: GoalErrorDMP, du: float, n_steps: int) -> None:
        self._dmp = dmp
        self._goal: Q4 = tuple(float(v) for v in dmp.goal)  # type: ignore[assignment]
        self._r: Q4 | None = None
        self._inner = FedBackEuclidean(dmp.error_dmp, du, n_steps)

    @property
    def q(self) -> Q4:
        """Orientation of the current error state: conj(exp(e/2)) * g, canonical."""
        e = self._inner.y
        return qt.canonical(qt.multiply(qt.conjugate(qt.exp((0.5 * e[0], 0.5 * e[1], 0.5 * e[2]))), self._goal))

    def step(self, q_meas: Q4, k: int) -> Q4:
        """Advance from the measured unit quaternion at step k; returns the next orientation."""
        if self._r is None:
            e, r = self._dmp.error_of(np.asarray(q_meas), None)
            self._r = tuple(float(v) for v in r)  # type: ignore[assignment]
            e_meas: Vec = tuple(float(v) for v in e)
        else:
            self._r, lr = _goal_error(self._goal, q_meas, self._r)
            e_meas = (2.0 * lr[0], 2.0 * lr[1], 2.0 * lr[2])
        self._inner.step(e_meas, k)
        return self.q


class FedBackComponents:
    """The naive 'classical' orientation: a Euclidean DMP on the four quaternion components."""

    def __init__(self, dmp: EuclideanDMP, du: float, n_steps: int) -> None:
        self._inner = FedBackEuclidean(dmp, du, n_steps)

    @property
    def q(self) -> Q4:
        """The DMP's four components renormalized."""
        return qt.normalized(self._inner.y)  # type: ignore[arg-type]

    def step(self, q_meas: Q4, k: int) -> Q4:
        """Advance from the measured unit quaternion (on the DMP's sheet) at step k."""
        y = self._inner.y
        qm = qt.negate(q_meas) if qt.dot(q_meas, y) < 0.0 else q_meas  # type: ignore[arg-type]
        self._inner.step(qm, k)
        return self.q

