"""Orientation DMPs on S3 over a generic monotone variable: Quat-DMP and Geo-DMP.

    U eta' = a_z (b_z 2 log(g * conj(q)) - eta) + f_q(x),   U q' = 1/2 eta * q,   x = exp(-a_x u/U)

With u = time and U = tau this is the Quat-DMP of Ude et al. (ICRA 2014); with u = geodesic
length l and U = L it is the paper's Geo-DMP (eqs. 24-37), where |eta| = 1 by construction and
the forcing only has to encode how the rotation axis evolves along the motion. The forcing term
is unscaled (METHOD.md trap 1).

The goal error e = 2 log(g * conj(q)) is tracked on a *continuous branch* (METHOD.md trap 3): in
the demonstration it is unwrapped backwards from the goal (where it is 0), so a pass that turns
270 degrees to a 90-degree net rotation has an error that falls smoothly from 270 degrees to 0,
and during integration each step keeps the sign of g * conj(q) continuous with the previous one.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import quaternion as quat
from ..resample import savgol
from .basis import GaussianBasis, fit_forcing, uniform_grid

Array = NDArray[np.float64]


def unwrapped_goal_errors(goal: Array, q: Array) -> Array:
    """e_k = 2 log(g * conj(q_k)) on the branch continuous backwards from e = 0 at the end.

    Parameters
    ----------
    goal : ndarray, shape (4,)
    q : ndarray, shape (N, 4)

    Returns
    -------
    ndarray, shape (N, 3)
        Rotation vectors (rad); norms may exceed pi where the path turns the long way.
    """
    r = quat.multiply(goal, quat.conjugate(q))
    r = quat.make_continuous(np.concatenate([quat.canonical(r[-1:]), r[::-1][1:]]))[::-1]
    e = 2.0 * quat.log(r)
    # A full turn (r = -1) has no axis of its own: take its neighbour's, keep the 2 pi norm.
    singular = (np.linalg.norm(r[:, 1:], axis=1) == 0) & (r[:, 0] < 0)
    regular = np.flatnonzero(~singular)
    for k in np.flatnonzero(singular):
        if len(regular):
            j = regular[np.argmin(np.abs(regular - k))]
            e[k] = 2.0 * np.pi * e[j] / max(float(np.linalg.norm(e[j])), 1e-300)
    return e


def start_branch(goal: Array, q0: Array, e0_demo: Array) -> Array:
    """The representative of g * conj(q0) whose error 2 log(.) is nearest the demonstrated e0."""
    r = quat.multiply(goal, quat.conjugate(q0))
    e_pos, e_neg = 2.0 * quat.log(r), 2.0 * quat.log(-r)
    return r if np.linalg.norm(e_pos - e0_demo) <= np.linalg.norm(e_neg - e0_demo) else -r


def angular_rate(q: Array, h: float, smooth: int) -> tuple[Array, Array]:
    """Spatial rotation rate omega = 2 vec(q' * conj(q)) and its derivative on a uniform grid.

    Returns omega (N, 3) and omega' (N, 3), per unit of the grid variable."""
    qc = quat.make_continuous(q)
    dq = savgol(qc, smooth, 3, deriv=1, delta=h)
    omega = 2.0 * quat.multiply(dq, quat.conjugate(qc))[:, 1:]
    return omega, savgol(omega, smooth, 3, deriv=1, delta=h)


@dataclass(frozen=True)
class OrientationDMP:
    """A fitted orientation DMP (Quat-DMP for u = time, Geo-DMP for u = geodesic length).

    Attributes
    ----------
    basis : GaussianBasis
    weights : ndarray, shape (N, 3)
    q0, goal : ndarray, shape (4,)
    e0_demo : ndarray, shape (3,)
        The demonstrated goal error at the start (selects the branch at execution).
    length : float
        U: duration (s) or geodesic length (rad).
    a_z, b_z : float
    eta0 : ndarray, shape (3,), optional
        Initial eta at u = 0 (zero when omitted); in geodesic length a unit axis times L.
    """

    basis: GaussianBasis
    weights: Array
    q0: Array
    goal: Array
    e0_demo: Array
    length: float
    a_z: float = 25.0
    b_z: float = 6.25
    eta0: Array | None = None

    @classmethod
    def fit(
        cls,
        u: ArrayLike,
        q: ArrayLike,
        n_basis: int | None = None,
        a_z: float = 25.0,
        a_x: float = 3.0,
        smooth: int = 15,
        start_at_rest: bool = True,
    ) -> "OrientationDMP":
        """Fit to orientations q(u) on a uniform grid u (paper eq. 36 for the target).

        Parameters
        ----------
        u : array_like, shape (M,)
            Uniform increasing grid (time in s, or geodesic length in rad).
        q : array_like, shape (M, 4)
            Unit quaternions (wxyz), any signs.
        start_at_rest : bool
            True for time-based DMPs (eta0 = 0); False for geodesic length, where eta0 is the
            demonstrated initial eta (about a unit axis times L).
        """
        uu = np.asarray(u, dtype=float)
        qq = quat.make_continuous(quat.as_quaternions(q, "orientations", tol=1e-2))
        h, length = uniform_grid(uu, len(qq), "quaternions")
        omega, omega_d = angular_rate(qq, h, smooth)
        eta = length * omega
        eta_d = length * omega_d
        g = qq[-1]
        e = unwrapped_goal_errors(g, qq)
        b_z = a_z / 4.0
        target = length * eta_d - a_z * (b_z * e - eta)
        basis, w = fit_forcing((uu - uu[0]) / length, target, n_basis, a_x)
        eta0 = np.zeros(3) if start_at_rest else eta[0].copy()
        return cls(basis, w, qq[0].copy(), g.copy(), e[0].copy(), length, a_z, b_z, eta0=eta0)

    def with_endpoints(self, q0: ArrayLike | None = None, goal: ArrayLike | None = None) -> "OrientationDMP":
        """The same skill from a new start and/or to a new goal orientation."""
        new_q0 = self.q0 if q0 is None else quat.as_quaternions(q0, "start orientation")
        new_g = self.goal if goal is None else quat.as_quaternions(goal, "goal orientation")
        return replace(self, q0=new_q0, goal=new_g)

    def forcing(self, u: ArrayLike) -> Array:
        """f_q at u (domain units), shape (K, 3)."""
        x = self.basis.phase(np.asarray(u, float) / self.length)
        return self.basis.design(np.atleast_1d(x)) @ self.weights

    def initial_branch(self, q: Array) -> Array:
        """g * conj(q) on the branch matching the demonstration's start (for a new start)."""
        return start_branch(self.goal, q, self.e0_demo)

    def step(self, q: Array, eta: Array, r_prev: Array, u: float, du: float,
             f: Array | None = None) -> tuple[Array, Array, Array]:
        """Advance (q, eta) from u by du; r_prev keeps the goal-error branch continuous.

        ``f`` is the forcing at u if the caller has it tabulated. Returns (q, eta, r) with
        r = g * conj(q_before_step) on the tracked branch."""
        r = quat.multiply(self.goal, quat.conjugate(q))
        if float(np.dot(r, r_prev)) < 0.0:
            r = -r
        e = 2.0 * quat.log(r)
        if f is None:
            f = self.forcing(u)[0]
        eta = eta + du * (self.a_z * (self.b_z * e - eta) + f) / self.length
        q = quat.multiply(quat.exp(0.5 * du / self.length * eta), q)
        return q / np.linalg.norm(q), eta, r

    def rollout(self, n: int = 1000, substeps: int = 4, u_end: float | None = None) -> tuple[Array, Array, Array]:
        """Integrate from (q0, eta=0) over u in [0, u_end] (default U).

        Returns
        -------
        u : ndarray, shape (K,)
        q : ndarray, shape (K, 4)
        omega : ndarray, shape (K, 3)
            Rotation rate per unit u (eta / U), rad per domain unit.
        """
        u_end = self.length if u_end is None else float(u_end)
        u = np.linspace(0.0, u_end, n)
        fine = np.linspace(0.0, u_end, (n - 1) * substeps + 1)
        du = float(fine[1] - fine[0])
        forcing = self.forcing(fine)
        q = self.q0.copy()
        eta = np.zeros(3) if self.eta0 is None else self.eta0.copy()
        r_prev = self.initial_branch(q)
        qs = np.empty((n, 4))
        etas = np.empty((n, 3))
        qs[0], etas[0] = q, eta
        a_z, b_z, length, g = self.a_z, self.b_z, self.length, self.goal
        for i in range(1, len(fine)):
            r = quat.multiply(g, quat.conjugate(q))
            if r @ r_prev < 0.0:
                r = -r
            r_prev = r
            eta = eta + du * (a_z * (b_z * 2.0 * quat.log(r) - eta) + forcing[i - 1]) / length
            q = quat.multiply(quat.exp(0.5 * du / length * eta), q)
            q /= np.sqrt(q @ q)
            if i % substeps == 0:
                qs[i // substeps], etas[i // substeps] = q, eta
        return u, quat.make_continuous(qs), etas / length
