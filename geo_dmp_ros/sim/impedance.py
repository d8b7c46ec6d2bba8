"""Joint impedance emulation, as the real arm's joint impedance mode:
tau = K (q_set - q) - D qdot + g(q), clipped to the joint torque limits."""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def damping_from_ratio(stiffness: ArrayLike, inertia_diag: ArrayLike, ratio: float) -> Array:
    """Joint damping D_i = 2 zeta sqrt(K_i M_ii), N m s/rad.

    Parameters
    ----------
    stiffness : array_like, shape (7,)
        K, N m/rad.
    inertia_diag : array_like, shape (7,)
        Diagonal of the joint-space inertia (with armature), kg m^2.
    ratio : float
        Damping ratio zeta (0.7 is KUKA's default).
    """
    if ratio < 0:
        raise ValueError(f"damping ratio must be >= 0, got {ratio}")
    return 2.0 * ratio * np.sqrt(np.asarray(stiffness, float) * np.maximum(np.asarray(inertia_diag, float), 0.0))


def impedance_torque(
    q_set: Array, q: Array, qd: Array, gravity: Array, stiffness: Array, damping: Array, tau_max: Array
) -> tuple[Array, bool]:
    """Joint torque of the impedance law, clipped to +-tau_max.

    Parameters
    ----------
    q_set, q : ndarray, shape (7,)
        Set-point and measured joints, rad.
    qd : ndarray, shape (7,)
        Joint velocities, rad/s.
    gravity : ndarray, shape (7,)
        Gravity-compensation torque, N m.
    stiffness, damping : ndarray, shape (7,)
        K (N m/rad) and D (N m s/rad).
    tau_max : ndarray, shape (7,)
        Torque limits, N m (> 0).

    Returns
    -------
    tau : ndarray, shape (7,)
        Commanded torque after clipping, N m.
    saturated : bool
        Whether any joint hit its torque limit.
    """
    tau = stiffness * (q_set - q) - damping * qd + gravity
    # minimum/maximum instead of np.clip: this runs at 1 kHz and np.clip's overhead is large.
    clipped = np.maximum(np.minimum(tau, tau_max), -tau_max)
    return clipped, bool((clipped != tau).any())
