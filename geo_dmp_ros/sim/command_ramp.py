"""First-order hold of a joint set-point stream, as a robot's drive interpolates its controller.

The impedance controller commands a new joint set-point every control cycle (8 ms at 125 Hz);
the simulated drive steps the physics at 1 kHz. Held as a staircase (zero-order hold), every
cycle's step of the set-point drives a step of joint torque through the stiff tool-part contact:
measured here in the disc grinds, 85-90 % of the normal force's error was at 125 Hz and its
harmonics (a 20 N pass rippled +-5 N at 1 kHz, 8 N at worst). A real arm's drive interpolates
between its controller's set-points (the KUKA's joint-position interpolator under FRI; ros2_control
hardware interfaces at their own rate), so the bridge does the same: each new command is reached
by a linear ramp over one control period from where the set-point is. This delays the set-point
by half a period on average and removes the staircase.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


class CommandRamp:
    """Linear ramps between consecutive joint set-points, one physics step at a time.

    Parameters
    ----------
    q : array_like, shape (n,)
        The set-point to start from (rad).
    steps : int
        Physics steps a ramp takes (the controller's period in physics steps; 1: no ramp, each
        command is applied whole at the next step, a zero-order hold).
    """

    def __init__(self, q: ArrayLike, steps: int) -> None:
        if int(steps) != steps or steps < 1:
            raise ValueError(f"CommandRamp: steps must be an integer >= 1, got {steps}")
        self.steps = int(steps)
        self.hold(q)

    def hold(self, q: ArrayLike) -> None:
        """Jump to ``q`` (n,) rad and stay there: a start, a reset, a drive holding the measured
        joints. Not a command: nothing is ramped."""
        self._from = np.array(q, dtype=float)
        self._to = self._from.copy()
        self._value = self._from.copy()
        self._k = self.steps

    def command(self, q: ArrayLike) -> None:
        """A new set-point ``q`` (n,) rad: ramp to it from the current value over ``steps``."""
        self._from = self._value.copy()
        self._to = np.array(q, dtype=float)
        self._k = 0

    def step(self) -> Array:
        """Advance one physics step; the set-point to apply at it (n,) rad (a new array)."""
        if self._k < self.steps:
            self._k += 1
            a = self._k / self.steps
            self._value = self._from + a * (self._to - self._from) if self._k < self.steps else self._to.copy()
        return self._value.copy()

    @property
    def value(self) -> Array:
        """The set-point applied at the last step (n,) rad."""
        return self._value.copy()

    @property
    def target(self) -> Array:
        """The newest command, the end of the current ramp (n,) rad."""
        return self._to.copy()
