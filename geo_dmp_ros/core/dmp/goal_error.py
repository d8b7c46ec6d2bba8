"""Orientation DMPs in goal-error coordinates (Koutras & Doulgeri, CoRL 2019).

A Euclidean DMP on the goal error e = 2 log(g * conj(q)) in R^3 with goal e = 0; the
orientation is recovered as q = conj(exp(e / 2)) * g. Over time it is the paper's
"Riemannian-DMP" baseline; over geodesic length it is the form this project uses for the
Geo-DMP (see :mod:`geo_dmp_ros.core.skill`). The error is unwrapped on the branch continuous
back from the goal (METHOD.md trap 3), as in :mod:`.orientation`. Because the dynamics are
linear in e, they stay stable when the remaining rotation exceeds 180 degrees, where the S3
form's spring turns repulsive across the axis (its log Jacobian (theta/2) cot(theta/2) < 0).
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from .euclidean import EuclideanDMP
from .orientation import start_branch, unwrapped_goal_errors

Array = NDArray[np.float64]


@dataclass(frozen=True)
class GoalErrorDMP:
    """A fitted Riemannian orientation DMP.

    Attributes
    ----------
    error_dmp : EuclideanDMP
        DMP on e(u) with goal 0.
    goal : ndarray, shape (4,)
    """

    error_dmp: EuclideanDMP
    goal: Array

    @classmethod
    def fit(cls, u: ArrayLike, q: ArrayLike, n_basis: int | None = None, a_z: float = 25.0, a_x: float = 3.0,
            smooth: int = 15, start_at_rest: bool = True) -> "GoalErrorDMP":
        """Fit to q(u) on a uniform grid u (time in s; or geodesic length in rad for the
        Geo-DMP, with ``start_at_rest=False``)."""
        qq = quat.make_continuous(quat.as_quaternions(q, "orientations", tol=1e-2))
        g = qq[-1]
        e = unwrapped_goal_errors(g, qq)
        dmp = EuclideanDMP.fit(u, e, n_basis=n_basis, a_z=a_z, a_x=a_x, smooth=smooth, start_at_rest=start_at_rest)
        return cls(dmp.with_endpoints(goal=np.zeros(3)), g.copy())

    def error_of(self, q: Array, r_prev: Array | None) -> tuple[Array, Array]:
        """Goal error of q on the tracked branch; returns (e, r)."""
        if r_prev is None:
            r = start_branch(self.goal, q, self.error_dmp.y0)
        else:
            r = quat.multiply(self.goal, quat.conjugate(q))
            if float(np.dot(r, r_prev)) < 0.0:
                r = -r
        return 2.0 * quat.log(r), r

    def rollout(self, n: int = 1000, substeps: int = 4) -> tuple[Array, Array, Array]:
        """Integrate over u in [0, U]: returns u (K,), q (K, 4) and de/du (K, 3)."""
        u, e, ed = self.error_dmp.rollout(n=n, substeps=substeps)
        return u, quat.make_continuous(self.orientation_of(e)), ed

    def orientation_of(self, e: ArrayLike) -> Array:
        """q = conj(exp(e/2)) * g, shape (..., 4)."""
        return quat.multiply(quat.conjugate(quat.exp(0.5 * np.asarray(e, float))), self.goal)

    def with_endpoints(self, q0: ArrayLike | None = None, goal: ArrayLike | None = None) -> "GoalErrorDMP":
        """The same skill from a new start and/or to a new goal orientation."""
        g = self.goal if goal is None else quat.as_quaternions(goal, "goal orientation")
        new = replace(self, goal=g)
        if q0 is None:
            q0 = self.orientation_of(self.error_dmp.y0) if goal is not None else None
        if q0 is not None:
            e0, _ = new.error_of(quat.as_quaternions(q0, "start orientation"), None)
            new = replace(new, error_dmp=new.error_dmp.with_endpoints(y0=e0))
        return new
