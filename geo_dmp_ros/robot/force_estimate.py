"""The controller's side of a wrench estimated from joint torques (``force_estimate`` mode).

An estimated wrench (see :mod:`geo_dmp_ros.sim.wrench_estimate` for what a driver does to it)
differs from a wrist F/T sensor's in three ways the force loop must not ignore:

- **a bias** that drifts: captured while no force is asked (the tool in the air) and
  subtracted; frozen as soon as a force is asked, so the pass presses against the bias of
  just before its contact;
- **a dead zone** (2 N per force axis for lbr_fri_ros2_stack): readings above it come reduced
  by it, so it is added back (a force inside it reads 0, which is why the contact thresholds
  must be wider than it);
- **the filter's lag** (a 10 Hz low-pass: about 16 ms): a first-order lead of ``lag`` s
  undoes it for the force loop.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


@dataclass
class EstimateParams:
    """``threshold`` (6,): the driver's dead zone (force N, torque N m); ``bias_time``: time
    constant of the bias capture, s; ``settle``: seconds with no force asked before the bias
    is captured again (the tool has left the part); ``lag``: lead time constant, s (0 = off)."""

    threshold: tuple[float, ...] = (2.0, 2.0, 2.0, 0.5, 0.5, 0.5)
    bias_time: float = 0.2
    settle: float = 0.5
    lag: float = 0.0

    def __post_init__(self) -> None:
        if len(self.threshold) != 6 or min(self.threshold) < 0.0:
            raise ValueError(f"force estimate: threshold must be 6 values >= 0, got {self.threshold}")
        if not self.bias_time > 0.0 or self.settle < 0.0 or not 0.0 <= self.lag <= 0.1:
            raise ValueError(f"force estimate: need bias_time > 0, settle >= 0, 0 <= lag <= 0.1 s; got "
                             f"{self.bias_time}, {self.settle}, {self.lag}")


class EstimateCorrection:
    """Turns each estimated reading into the best guess of the wrench on the tool."""

    def __init__(self, params: EstimateParams) -> None:
        self.params = params
        self.bias = np.zeros(6)
        self._th = np.asarray(params.threshold, float)
        self._asked_since = -np.inf  # last time a force was asked, s
        self._last: tuple[float, Array] | None = None  # (t, corrected before the lead)

    def correct(self, wrench: ArrayLike, t: float, force_asked: bool) -> Array:
        """The corrected wrench (6,) of the reading ``wrench`` (6,) taken at ``t`` s; while no
        force has been asked for ``settle`` s the reading also updates the bias."""
        w = np.asarray(wrench, float)
        full = np.where(w == 0.0, 0.0, w + np.sign(w) * self._th)  # undo the dead zone
        if force_asked:
            self._asked_since = t
        elif t - self._asked_since >= self.params.settle:
            last_t = self._last[0] if self._last is not None else t
            a = min(1.0, max(0.0, t - last_t) / self.params.bias_time)
            self.bias += a * (full - self.bias)
        out = full - self.bias
        lead = out
        if self.params.lag > 0.0 and self._last is not None and t > self._last[0]:
            lead = out + self.params.lag * (out - self._last[1]) / (t - self._last[0])
        self._last = (t, out)
        return lead


__all__ = ["EstimateCorrection", "EstimateParams"]
