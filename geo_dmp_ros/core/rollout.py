"""Closed-loop rollouts of a skill against an idealized robot (no ROS, no simulator).

The robot follows every set-point exactly, except that it can be *held*: from ``hold_start``
for ``hold_duration`` seconds it stays where it was. Every method is fed the measured (held)
pose at each step, as the stepper node feeds it ``tool_pose``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .demonstration import Demonstration
from .skill import SetPoint, Skill

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Rollout:
    """Set-points and the idealized robot's measured poses, both sampled at every step.

    Attributes
    ----------
    setpoints : Demonstration
        Commanded t, p, q, fn.
    measured_p : ndarray, shape (K, 3)
    measured_q : ndarray, shape (K, 4)
    progress : ndarray, shape (K,)
        The skill's own progress fraction at each step.
    """

    setpoints: Demonstration
    measured_p: Array
    measured_q: Array
    progress: Array


def closed_loop(
    skill: Skill,
    dt: float = 0.001,
    speed: float = 1.0,
    hold: tuple[float, float] | None = None,
    goal_p: ArrayLike | None = None,
    goal_q: ArrayLike | None = None,
    max_time: float = 600.0,
    tail: float = 0.0,
) -> Rollout:
    """Run ``skill`` from its start until it reports done (plus ``tail`` seconds).

    Parameters
    ----------
    skill : Skill
    dt : float
        Control period, s (0.001 for 1 kHz).
    speed : float
        Feed-rate factor (geo) or tau factor (time-based).
    hold : (float, float), optional
        (T0, DURATION): the robot is held in place from T0 for DURATION seconds.
    goal_p, goal_q : array_like, optional
        A new goal pose.
    max_time : float
        Safety stop, s.
    """
    if not dt > 0:
        raise ValueError(f"dt must be > 0, got {dt}")
    if hold is not None and (hold[0] < 0 or hold[1] < 0):
        raise ValueError(f"hold needs T0 >= 0 and DURATION >= 0, got {hold}")
    sp: SetPoint = skill.start(goal_p=goal_p, goal_q=goal_q, speed=speed, dt=dt)
    ts, ps, qs, fs, mp, mq, prog = [0.0], [sp.p], [sp.q], [sp.fn], [sp.p], [sp.q], [sp.progress]
    meas_p, meas_q = sp.p, sp.q
    t = 0.0
    done_at: float | None = None
    while t < max_time:
        held = hold is not None and hold[0] <= t < hold[0] + hold[1]
        if not held:
            meas_p, meas_q = sp.p, sp.q
        sp = skill.step(meas_p, meas_q, dt)
        t += dt
        ts.append(t)
        ps.append(sp.p)
        qs.append(sp.q)
        fs.append(sp.fn)
        mp.append(meas_p)
        mq.append(meas_q)
        prog.append(sp.progress)
        if sp.done and done_at is None:
            done_at = t
        if done_at is not None and t >= done_at + tail and not (hold is not None and t < hold[0] + hold[1]):
            break
    setpoints = Demonstration.from_arrays(np.array(ts), np.array(ps), np.array(qs), np.array(fs))
    return Rollout(setpoints, np.array(mp), np.array(mq), np.array(prog))
