"""A wrench estimated from joint torques, as a torque-sensing arm's driver publishes it.

An arm without a wrist F/T sensor (the LBR iiwa under lbr_fri_ros2_stack) estimates the
external wrench from its external joint torques: low-pass filtered (the driver's
``external_torque_cutoff_frequency``, 10 Hz), mapped through the Jacobian, each axis then
passed through a dead zone (``force_x_th`` ... 2 N, ``torque_x_th`` ... 0.5 N m: below it 0,
above it reduced by it), published at the driver's rate. The joint torque sensors drift, and
the model the external torques are computed against is not exact, so the estimate carries a
slowly wandering bias. :class:`EstimatedWrench` reproduces those effects on the simulation's
exact F/T reading, so the real-arm path (the controller's force-estimate mode) runs here.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]

#: lbr_fri_ros2_stack's estimated_ft_sensor thresholds: force N (x, y, z), torque N m.
LBR_THRESHOLD = (2.0, 2.0, 2.0, 0.5, 0.5, 0.5)


def dead_zone(w: ArrayLike, threshold: ArrayLike) -> Array:
    """lbr_fri_ros2_stack's per-axis dead zone: 0 inside ``threshold``, else reduced by it."""
    w = np.asarray(w, float)
    th = np.asarray(threshold, float)
    return np.where(np.abs(w) < th, 0.0, np.sign(w) * (np.abs(w) - th))


class EstimatedWrench:
    """The simulation's exact wrench, degraded as a joint-torque estimate is.

    Parameters
    ----------
    dt : float
        Step at which :meth:`step` is called (the physics step), s.
    cutoff_hz : float
        First-order low-pass cut-off, Hz (0 = no filter).
    threshold : array_like (6,)
        Dead zone per axis: force N, torque N m.
    drift : float
        Random-walk intensity of the force bias, N / sqrt(s) (torque: a tenth of it, N m).
    noise : float
        White noise on each force reading, N (torque: a tenth of it, N m).
    seed : int
        Seed of the drift and noise (a lockstep run is then reproduced exactly).
    """

    def __init__(self, dt: float, cutoff_hz: float = 10.0, threshold: ArrayLike = LBR_THRESHOLD,
                 drift: float = 0.05, noise: float = 0.3, seed: int = 0) -> None:
        if not dt > 0.0 or cutoff_hz < 0.0 or drift < 0.0 or noise < 0.0:
            raise ValueError(f"EstimatedWrench: need dt > 0 and cutoff, drift, noise >= 0; got dt {dt}, "
                             f"cutoff {cutoff_hz}, drift {drift}, noise {noise}")
        self.threshold = np.asarray(threshold, float)
        if self.threshold.shape != (6,) or (self.threshold < 0.0).any():
            raise ValueError(f"EstimatedWrench: threshold must be 6 values >= 0, got {threshold}")
        self.dt = float(dt)
        self._alpha = 1.0 if cutoff_hz == 0.0 else 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * dt)
        self._scale = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
        self._drift_step = drift * math.sqrt(dt) * self._scale
        self._noise = noise * self._scale
        self._rng = np.random.default_rng(seed)
        self.filtered = np.zeros(6)
        self.bias = np.zeros(6)

    def reset(self) -> None:
        """Forget the filter state (the drift goes on: it is the sensors')."""
        self.filtered[:] = 0.0

    def step(self, wrench: ArrayLike) -> None:
        """Advance by one step ``dt`` with the exact wrench (6,) of that step."""
        self.filtered += self._alpha * (np.asarray(wrench, float) - self.filtered)
        self.bias += self._drift_step * self._rng.standard_normal(6)

    def reading(self) -> Array:
        """The estimate a driver would publish now (6,)."""
        raw = self.filtered + self.bias + self._noise * self._rng.standard_normal(6)
        return dead_zone(raw, self.threshold)


__all__ = ["EstimatedWrench", "LBR_THRESHOLD", "dead_zone"]
