"""Canonical phase and Gaussian basis shared by every DMP (and the force regression).

The phase x(u) = exp(-a_x u / U) runs over a generic monotone variable u in [0, U]: time for
the classical DMPs, arc length for AL-DMP, geodesic length for Geo-DMP (METHOD.md 4-5). The
forcing term is F(x) = x * sum_i w_i psi_i(x) / sum_i psi_i(x); its weights are found by
ridge-regularized least squares on that normalized basis, which is well conditioned where
per-basis LWR (divide by x, then by each kernel's mass) is not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: Candidate basis counts for the automatic choice (generalized cross-validation).
BASIS_CANDIDATES = (10, 15, 20, 30, 40, 50, 60, 80, 100, 120)


@dataclass(frozen=True)
class GaussianBasis:
    """Gaussian kernels equally spaced in u (so in log-phase), with widths from their spacing.

    Attributes
    ----------
    a_x : float
        Phase decay: x(U) = exp(-a_x).
    centers : ndarray, shape (N,)
        Kernel centres in phase x.
    widths : ndarray, shape (N,)
        Kernel precisions h_i (1 / phase units squared).
    scale_by_phase : bool
        Multiply the normalized basis by x (DMP forcing terms, so they vanish at the goal);
        False for the force profile, which need not decay.
    """

    a_x: float
    centers: Array
    widths: Array
    scale_by_phase: bool = True

    @classmethod
    def create(cls, n_basis: int, a_x: float = 3.0, overlap: float = 0.6, scale_by_phase: bool = True) -> "GaussianBasis":
        """N kernels whose centres are equally spaced in u in [0, U] (phase exp(-a_x u/U))."""
        if n_basis < 2:
            raise ValueError(f"n_basis must be >= 2, got {n_basis}")
        if a_x <= 0:
            raise ValueError(f"a_x must be > 0, got {a_x}")
        c = np.exp(-a_x * np.linspace(0.0, 1.0, n_basis))
        d = np.abs(np.diff(c))
        d = np.append(d, d[-1])
        h = overlap / d**2
        return cls(float(a_x), c, h, scale_by_phase)

    @property
    def n_basis(self) -> int:
        return len(self.centers)

    def phase(self, u_normalized: Array | float) -> Array:
        """x for u/U in [0, 1] (values past 1 keep decaying)."""
        return np.exp(-self.a_x * np.asarray(u_normalized, dtype=float))

    def design(self, x: Array) -> Array:
        """Regression matrix, shape (len(x), N): (x *) psi_i(x) / sum_j psi_j(x)."""
        xx = np.asarray(x, dtype=float).reshape(-1, 1)
        psi = np.exp(-self.widths * (xx - self.centers) ** 2)
        a = psi / np.maximum(psi.sum(axis=1, keepdims=True), 1e-300)
        return a * xx if self.scale_by_phase else a


def uniform_grid(u: Array, n_samples: int, what: str = "samples") -> tuple[float, float]:
    """Check that u is a 1-D uniform increasing grid matching ``n_samples`` (>= 8).

    Returns
    -------
    h : float
        Grid spacing.
    length : float
        u[-1] - u[0].
    """
    if u.ndim != 1 or len(u) != n_samples or len(u) < 8:
        raise ValueError(f"fit: need a 1-D grid and matching {what} (>= 8), got u {u.shape} and {n_samples} {what}")
    du = np.diff(u)
    if np.any(du <= 0) or np.ptp(du) > 1e-6 * np.mean(du) + 1e-12:
        raise ValueError("fit: the grid u must be uniform and increasing")
    return float(du[0]), float(u[-1] - u[0])


def ridge_fit(a: Array, targets: Array, reg: float = 1e-8) -> tuple[Array, float]:
    """Ridge least squares of targets (M, D) on a (M, N); returns weights (N, D) and the
    GCV score. ``reg`` is relative to the mean diagonal of a^T a."""
    ata = a.T @ a
    lam = reg * max(float(np.trace(ata)) / ata.shape[0], 1e-300)
    lhs = ata + lam * np.eye(ata.shape[0])
    w = np.linalg.solve(lhs, a.T @ targets)
    resid = targets - a @ w
    # Effective degrees of freedom = trace of the hat matrix.
    dof = float(np.trace(np.linalg.solve(lhs, ata)))
    m = a.shape[0]
    gcv = float(np.sum(resid**2)) * m / max(m - dof, 1.0) ** 2
    return w, gcv


def fit_forcing(
    u_normalized: Array,
    targets: Array,
    n_basis: int | None,
    a_x: float,
    scale_by_phase: bool = True,
    reg: float = 1e-8,
) -> tuple[GaussianBasis, Array]:
    """Fit forcing weights; with ``n_basis=None`` choose the count by generalized cross-validation.

    Parameters
    ----------
    u_normalized : ndarray, shape (M,)
        u/U of each target sample, in [0, 1].
    targets : ndarray, shape (M, D)
    n_basis : int or None
    a_x : float

    Returns
    -------
    basis : GaussianBasis
    weights : ndarray, shape (N, D)
    """
    x = np.exp(-a_x * np.asarray(u_normalized, float))
    tg = np.asarray(targets, float).reshape(len(x), -1)
    if n_basis is not None:
        basis = GaussianBasis.create(int(n_basis), a_x, scale_by_phase=scale_by_phase)
        return basis, ridge_fit(basis.design(x), tg, reg)[0]
    best: tuple[float, GaussianBasis, Array] | None = None
    for n in BASIS_CANDIDATES:
        if n > len(x) // 4:
            break
        basis = GaussianBasis.create(n, a_x, scale_by_phase=scale_by_phase)
        w, gcv = ridge_fit(basis.design(x), tg, reg)
        if best is None or gcv < best[0]:
            best = (gcv, basis, w)
    if best is None:
        basis = GaussianBasis.create(max(2, len(x) // 4), a_x, scale_by_phase=scale_by_phase)
        return basis, ridge_fit(basis.design(x), tg, reg)[0]
    return best[1], best[2]
