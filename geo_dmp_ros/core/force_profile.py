"""Force as plain regression over the phase (paper eq. 38): no spring-damper, no goal.

f(x) = sum_i w_i psi_i(x) / sum_i psi_i(x). Evaluated at the progress the robot has actually
made, so the force stays attached to the place on the part, not to the clock.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .dmp.basis import GaussianBasis, fit_forcing

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ForceProfile:
    """Normal force (N) as a function of normalized progress u/U in [0, 1].

    Attributes
    ----------
    basis : GaussianBasis
        Not phase-scaled (force need not vanish at the end).
    weights : ndarray, shape (N, 1)
    """

    basis: GaussianBasis
    weights: Array

    @classmethod
    def fit(cls, u_normalized: ArrayLike, fn: ArrayLike, n_basis: int | None = None) -> "ForceProfile":
        """Fit f(u) from samples on [0, 1]; kernel count by GCV when ``n_basis`` is None."""
        u = np.asarray(u_normalized, float)
        f = np.asarray(fn, float).reshape(-1, 1)
        if len(u) != len(f) or len(u) < 8:
            raise ValueError(f"force fit: need >= 8 matching samples, got {len(u)} and {len(f)}")
        # a_x only places the kernels (uniformly in u); the profile is not scaled by x.
        basis, w = fit_forcing(u, f, n_basis, a_x=1.0, scale_by_phase=False, reg=1e-6)
        return cls(basis, w)

    def __call__(self, u_normalized: ArrayLike) -> Array:
        """Force at u/U, shape (K,), never negative: a pressing force is >= 0, and the
        regression's ripple where the demonstration lifts off must not command a pull."""
        x = self.basis.phase(np.clip(np.atleast_1d(np.asarray(u_normalized, float)), 0.0, 1.0))
        return np.maximum((self.basis.design(x) @ self.weights)[:, 0], 0.0)
