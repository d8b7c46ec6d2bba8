"""A Euclidean DMP over a generic monotone variable: the classical DMP and the AL-DMP.

    U z' = a_z (b_z (g - y) - z) + F(x),   U y' = z,   x(u) = exp(-a_x u / U)

With u = time and U = tau this is the classical DMP (Ijspeert et al. 2013, eq. 8); with u = arc
length s and U = L it is the arc-length DMP (Gaspar et al. 2018; paper eqs. 9-15), whose shape
does not depend on speed. The forcing term is unscaled (no diag(g - y0), METHOD.md trap 1), so
moving the goal moves the result smoothly and start == goal needs no special case.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter, lfiltic, ss2tf

from ..resample import savgol
from .basis import GaussianBasis, fit_forcing, uniform_grid

Array = NDArray[np.float64]


def integrate_linear(y0: Array, z0: Array, goal: Array, forcing: Array, du: float, length: float,
                     a_z: float, b_z: float) -> tuple[Array, Array]:
    """Semi-implicit Euler of U z' = a_z (b_z (g - y) - z) + F, U y' = z with F known at every step.

    The forcing does not depend on the state, so the recursion is a linear filter: it runs in
    scipy's C loop (``lfilter``) instead of a Python loop, with the same result to rounding.

    Parameters
    ----------
    y0, z0, goal : ndarray, shape (D,)
    forcing : ndarray, shape (K, D)
        F at each of the K steps' u (the last value is unused).
    du : float
        Step, domain units.

    Returns
    -------
    y, z : ndarray, shape (K, D)
    """
    c = du / length
    # x_{i} = A x_{i-1} + B u_{i-1}, x = (y, z), u = a_z b_z g + F (the recursion below).
    a = np.array([[1.0 - c * c * a_z * b_z, c * (1.0 - c * a_z)], [-c * a_z * b_z, 1.0 - c * a_z]])
    b = np.array([c * c, c])
    num, den = ss2tf(a, b[:, None], np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    num = num[0]
    inp = a_z * b_z * np.asarray(goal, float) + np.asarray(forcing, float)
    k = len(inp)
    y = np.empty((k, len(y0)))
    y[0] = y0
    if k > 1:
        x1 = a @ np.vstack([y0, z0]) + np.outer(b, inp[0])
        y[1] = x1[0]
    if k > 2:
        for d in range(len(y0)):
            zi = lfiltic(num, den, [y[1, d], y[0, d]], [inp[1, d], inp[0, d]])
            y[2:, d] = lfilter(num, den, inp[2:, d], zi=zi)[0]
    z = np.empty_like(y)
    z[0] = z0
    z[1:] = np.diff(y, axis=0) / c
    return y, z


@dataclass(frozen=True)
class EuclideanDMP:
    """A fitted DMP in R^D.

    Attributes
    ----------
    basis : GaussianBasis
    weights : ndarray, shape (N, D)
    y0, goal : ndarray, shape (D,)
        Start and goal (demonstrated, or set by :meth:`with_endpoints`).
    length : float
        U: the duration (s) or path length (m) of the domain.
    a_z, b_z : float
        Spring-damper gains (critically damped for b_z = a_z / 4).
    z0 : ndarray, shape (D,), optional
        Initial velocity state U dy/du at u = 0 (zero when omitted). In arc length it is the unit
        tangent times L, never zero: an AL-DMP started from z = 0 leaves the path at its start.
    """

    basis: GaussianBasis
    weights: Array
    y0: Array
    goal: Array
    length: float
    a_z: float = 25.0
    b_z: float = 6.25
    z0: Array | None = None

    @classmethod
    def fit(
        cls,
        u: ArrayLike,
        y: ArrayLike,
        n_basis: int | None = None,
        a_z: float = 25.0,
        a_x: float = 3.0,
        smooth: int = 15,
        start_at_rest: bool = True,
    ) -> "EuclideanDMP":
        """Fit to samples y(u) on a uniform grid u (paper eq. 15 for the target).

        Parameters
        ----------
        u : array_like, shape (M,)
            Uniform, increasing grid from u[0] (time in s or arc length in m).
        y : array_like, shape (M, D)
        n_basis : int, optional
            Kernel count; chosen by generalized cross-validation when omitted.
        smooth : int
            Savitzky-Golay window (samples) for the derivatives.
        start_at_rest : bool
            True for time-based DMPs (z0 = 0). False for arc length, where the initial state is
            the demonstrated tangent times L (|dy/ds| = 1 on the path), never zero.
        """
        uu = np.asarray(u, dtype=float)
        yy = np.asarray(y, dtype=float)
        if yy.ndim == 1:
            yy = yy[:, None]
        h, length = uniform_grid(uu, len(yy))
        yd = savgol(yy, smooth, 3, deriv=1, delta=h)
        ydd = savgol(yy, smooth, 3, deriv=2, delta=h)
        g = yy[-1]
        b_z = a_z / 4.0
        target = length**2 * ydd - a_z * (b_z * (g - yy) - length * yd)
        basis, w = fit_forcing((uu - uu[0]) / length, target, n_basis, a_x)
        if start_at_rest:
            z0 = np.zeros(yy.shape[1])
        else:
            z0 = length * yd[0]
        return cls(basis, w, yy[0].copy(), g.copy(), length, a_z, b_z, z0=z0)

    def with_endpoints(self, y0: ArrayLike | None = None, goal: ArrayLike | None = None) -> "EuclideanDMP":
        """The same skill from a new start and/or to a new goal."""
        return replace(
            self,
            y0=self.y0 if y0 is None else np.asarray(y0, float).copy(),
            goal=self.goal if goal is None else np.asarray(goal, float).copy(),
        )

    def forcing(self, u: ArrayLike) -> Array:
        """F at u (domain units), shape (K, D)."""
        x = self.basis.phase(np.asarray(u, float) / self.length)
        return self.basis.design(np.atleast_1d(x)) @ self.weights

    def step(self, y: Array, z: Array, u: float, du: float, f: Array | None = None) -> tuple[Array, Array]:
        """Advance the state (y, z) from u by du (semi-implicit Euler). Returns (y, z).

        ``f`` is the forcing at u when the caller has it tabulated (the clock of a time-based
        DMP is known in advance), else it is evaluated here."""
        if f is None:
            f = self.forcing(u)[0]
        zd = (self.a_z * (self.b_z * (self.goal - y) - z) + f) / self.length
        z = z + du * zd
        y = y + du * z / self.length
        return y, z

    def rollout(self, n: int | None = None, substeps: int = 4, u_end: float | None = None) -> tuple[Array, Array, Array]:
        """Integrate from (y0, z=0) over u in [0, u_end] (default U).

        Returns
        -------
        u : ndarray, shape (K,)
        y : ndarray, shape (K, D)
        yd : ndarray, shape (K, D)
            dy/du.
        """
        u_end = self.length if u_end is None else float(u_end)
        k = int(n) if n is not None else 1000
        u = np.linspace(0.0, u_end, k)
        fine = np.linspace(0.0, u_end, (k - 1) * substeps + 1)
        y0 = self.y0.astype(float)
        z0 = np.zeros(len(y0)) if self.z0 is None else self.z0.astype(float)
        y, z = integrate_linear(y0, z0, self.goal, self.forcing(fine), float(fine[1] - fine[0]),
                                self.length, self.a_z, self.b_z)
        return u, y[::substeps], z[::substeps] / self.length
