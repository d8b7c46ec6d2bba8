"""The set-point stream's sources and gate: a skill stepped by control periods, each row checked.

A set-point stream (the dmp_stepper node's 1 kHz loop) asks a *source* for the next set-point
once per period and checks it with :func:`check_setpoint` before it is published:

- :class:`GeoSource` wraps a :class:`~geo_dmp_ros.core.skill.SynchronizedSkill` (the Geo-DMP
  skill): its progress follows the elapsed time (any number of periods per call), slowed or
  stopped by the measured pose (phase stopping).
- :class:`TimeSource` wraps a :class:`~geo_dmp_ros.core.skill.TimeIndexedSkill` (the
  time-based baselines): the skill is stepped every ``sub`` periods (its own ``dt``) and the
  rows between two steps are interpolated (one skill step of delay).

Both take the measured pose as float tuples and return plain tuples of floats, with no array
built per period: the stream calls the bound :meth:`GeoSource.advance` /
:meth:`TimeSource.advance` and :func:`check_setpoint` directly, a few microseconds each.

A row is ``(px, py, pz, qw, qx, qy, qz, fn)``: position (m, the skill's frame), orientation
(unit quaternion, wxyz) and desired normal force (N, positive = press);
:meth:`SynchronizedSkill.fast_step` rows carry further entries after these eight, which the
gate ignores. This module needs only the core (no ROS).
"""
from __future__ import annotations

import math

from .skill import SynchronizedSkill, TimeIndexedSkill

#: Allowed deviation of a set-point quaternion norm from 1.
QUAT_NORM_TOL = 1e-6

#: A set-point row: (px, py, pz, qw, qx, qy, qz, fn, ...), m, wxyz, N.
Row = tuple[float, ...]
#: A position (x, y, z), m.
P3 = tuple[float, float, float]
#: A unit quaternion (w, x, y, z).
Q4 = tuple[float, float, float, float]


class GeoSource:
    """The synchronized skill as a set-point source: any number of periods per call.

    Parameters
    ----------
    skill : SynchronizedSkill
        A fitted skill; started here (its state is reset).
    speed : float
        Factor on the demonstrated feed rate (> 0).
    p0 : tuple of 3 floats or None
        Start position, m (None: the demonstrated start).
    q0 : tuple of 4 floats or None
        Start orientation, unit quaternion wxyz (None: the demonstrated start).
    dt : float
        The stream's period, s.

    Attributes
    ----------
    first : Row
        The first set-point ``(px, py, pz, qw, qx, qy, qz, fn)``, before any period.
    length : float
        The pass's total progress (combined length), m.

    Raises
    ------
    ValueError
        From :meth:`SynchronizedSkill.start` (a bad speed, non-finite set-points).
    """

    def __init__(self, skill: SynchronizedSkill, speed: float, p0: P3 | None, q0: Q4 | None, dt: float) -> None:
        sp = skill.start(p0=p0, q0=q0, speed=speed)
        self.first: Row = (*(float(v) for v in sp.p), *(float(v) for v in sp.q), float(sp.fn))
        self.skill = skill
        self.dt = dt
        self.length = skill.length

    def advance(self, p: P3, q: Q4, periods: int) -> tuple[Row, float, bool]:
        """Advance by ``periods`` periods (> 1 after missed ones) fed the measured pose.

        Parameters
        ----------
        p : tuple of 3 floats
            Measured position, m.
        q : tuple of 4 floats
            Measured orientation, unit quaternion wxyz.
        periods : int
            Periods elapsed since the last call (>= 1).

        Returns
        -------
        row : Row
            The next set-point (the skill's raw row: 8 entries, then its path derivatives).
        progress : float
            Fraction of the pass, in [0, 1].
        done : bool
            Whether the pass's end is reached.
        """
        skill = self.skill
        row = skill.fast_step(p, q, periods * self.dt)
        lam = skill.progress
        return row, lam / self.length, lam >= self.length


class TimeSource:
    """A time-indexed baseline stepped every ``sub`` periods, interpolated in between.

    Positions and force are interpolated linearly, the orientation by normalized linear
    interpolation of the quaternions (the later one's sign flipped onto the earlier one's
    hemisphere). Each call moves ``periods / sub`` of a skill step along: the ``sub``-th period
    lands on the skill's first step, every ``sub``-th after it on the next.

    Parameters
    ----------
    skill : TimeIndexedSkill
        A fitted skill; started here with ``dt * sub`` as its step.
    speed, p0, q0, dt
        As for :class:`GeoSource` (``speed`` scales the demonstrated duration).
    sub : int
        Stream periods per skill step (>= 1).
    feedback : bool
        Whether the measured pose replaces the skill's state at each step (False: the open-loop
        DMP, the measurement ignored).

    Attributes
    ----------
    first : Row
        The first set-point ``(px, py, pz, qw, qx, qy, qz, fn)``, before any period.

    Raises
    ------
    ValueError
        From :meth:`TimeIndexedSkill.start` (a bad speed or dt).
    """

    def __init__(self, skill: TimeIndexedSkill, speed: float, p0: P3 | None, q0: Q4 | None, dt: float,
                 sub: int, feedback: bool) -> None:
        sp = skill.start(p0=p0, q0=q0, speed=speed, dt=dt * sub, feedback=feedback)
        self.skill = skill
        self.dt_sub = dt * sub
        self.sub = sub
        self.first = self.a = self.b = (*(float(v) for v in sp.p), *(float(v) for v in sp.q), float(sp.fn))
        self.pa = self.pb = float(sp.progress)
        self.done_b = bool(sp.done)
        self.j = sub

    def advance(self, p: P3, q: Q4, periods: int) -> tuple[Row, float, bool]:
        """Advance by ``periods`` periods, stepping the skill (fed ``p``, ``q``) as often as due.

        Parameters
        ----------
        p, q, periods
            As for :meth:`GeoSource.advance` (measured position, m, and orientation, wxyz;
            periods elapsed, >= 1). Without feedback the skill ignores the measurement.

        Returns
        -------
        row : Row
            The next set-point ``(px, py, pz, qw, qx, qy, qz, fn)``.
        progress : float
            The skill's clock phase at this row, in [0, 1].
        done : bool
            Whether the skill's clock has ended and this row is its last step.
        """
        self.j += periods
        sub = self.sub
        skill = self.skill
        while self.j > sub:
            if self.done_b:
                self.j = sub
                break
            b = skill.fast_step(p, q, self.dt_sub)
            self.a, self.pa = self.b, self.pb
            a = self.a
            if a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6] < 0.0:  # same rotation, other sign
                b = (b[0], b[1], b[2], -b[3], -b[4], -b[5], -b[6], b[7])
            self.b, self.pb, self.done_b = b, skill.progress, skill.done
            self.j -= sub
        f = self.j / sub
        g = 1.0 - f
        a, b = self.a, self.b
        qw, qx, qy, qz = (g * a[3] + f * b[3], g * a[4] + f * b[4], g * a[5] + f * b[5], g * a[6] + f * b[6])
        nq = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        row = (g * a[0] + f * b[0], g * a[1] + f * b[1], g * a[2] + f * b[2],
               qw / nq, qx / nq, qy / nq, qz / nq, g * a[7] + f * b[7])
        return row, g * self.pa + f * self.pb, self.done_b and self.j >= sub


def check_setpoint(row: Row, last_p: P3, max_force: float, neg_tol: float, max_jump2: float) -> tuple[float, str]:
    """The set-point gate: whether ``row`` may be published, and the force to publish.

    In order: every value finite, the quaternion's norm within :data:`QUAT_NORM_TOL` of 1, the
    force in [0, ``max_force``] (a regression ripple in [-``neg_tol``, 0) is published as 0 N),
    and the position's step from ``last_p`` shorter than ``sqrt(max_jump2)``.

    Parameters
    ----------
    row : Row
        The set-point ``(px, py, pz, qw, qx, qy, qz, fn, ...)``, m, wxyz, N (entries after the
        eighth are ignored).
    last_p : tuple of 3 floats
        The previous set-point's position, m.
    max_force : float
        Largest desired force, N.
    neg_tol : float
        Largest magnitude of a negative desired force published as 0 N, N (>= 0).
    max_jump2 : float
        Square of the largest position step, m^2 (squared by the caller once per pass).

    Returns
    -------
    fn : float
        The force to publish, N (the row's, or 0.0 for a small negative one).
    reason : str
        ``""`` if the set-point is valid, else why it is refused.
    """
    px, py, pz, qw, qx, qy, qz, fn = row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7]
    isf = math.isfinite
    if not (isf(px) and isf(py) and isf(pz) and isf(qw) and isf(qx) and isf(qy) and isf(qz) and isf(fn)):
        return fn, f"non-finite value in set-point {row[:8]}"
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if abs(n - 1.0) > QUAT_NORM_TOL:
        return fn, f"orientation is not a unit quaternion (norm {n:.9f})"
    if fn < 0.0:
        if fn < -neg_tol:
            return fn, f"desired force {fn:.3f} N is negative (below -{neg_tol:g} N)"
        fn = 0.0
    elif fn > max_force:
        return fn, f"desired force {fn:.3f} N is above max_force {max_force:g} N"
    dx, dy, dz = px - last_p[0], py - last_p[1], pz - last_p[2]
    d2 = dx * dx + dy * dy + dz * dz
    if d2 >= max_jump2:
        return fn, f"position jumps {math.sqrt(d2) * 1e3:.3f} mm from the previous set-point (max_jump {math.sqrt(max_jump2) * 1e3:g} mm)"
    return fn, ""


__all__ = ["GeoSource", "P3", "Q4", "QUAT_NORM_TOL", "Row", "TimeSource", "check_setpoint"]
