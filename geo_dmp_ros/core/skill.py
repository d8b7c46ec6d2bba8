"""Grinding skills: position, orientation and force executed together, set-point by set-point.

:class:`SynchronizedSkill` is the paper's method done so that its synchronization claim holds
(METHOD.md section 7): AL-DMP for position in arc length s, Geo-DMP for orientation in
geodesic length l (both fitted in :mod:`.geo_dmp`), force regressed on the same progress, all read from **one** progress
variable lambda (combined length, d lambda^2 = ds^2 + (rho dl)^2). lambda advances at the
demonstrated (or a commanded) feed rate, and only while the robot keeps up: the measured pose
is projected onto the path at every step and the phase stops while the tracking error is large.
The DMPs are integrated in their own domains (s and l) once per start/goal, which is exact
because their phase depends on s and l alone; the 1 kHz step then only advances lambda and reads
the tabulated set-point, so it costs a few microseconds of pure Python.

:class:`TimeIndexedSkill` holds the time-based baselines (``quat``: classical position DMP +
Quat-DMP; ``riemannian``: + Koutras-Doulgeri DMP; ``classical``: a DMP on position and the four
quaternion components), with force on the time phase. Its step is fed the measured pose and
velocity as state, and its clock keeps running while the robot is held back.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quat_tuple as qt
from . import quaternion as quat
from .demonstration import Demonstration
from .dmp.euclidean import EuclideanDMP
from .dmp.fed_back import FedBackComponents, FedBackEuclidean, FedBackQuat, FedBackRiemannian
from .dmp.goal_error import GoalErrorDMP
from .dmp.orientation import OrientationDMP
from .force_profile import ForceProfile
from .geo_dmp import GeoForm, fit_al_dmp, fit_geo_dmp
from .resample import (DEFAULT_RHO, PhaseReference, build_reference, interp_quaternions, resample_uniform_time,
                       savgol, smooth_quaternions)

Array = NDArray[np.float64]

Method = Literal["geo", "quat", "riemannian", "classical"]
METHODS: tuple[str, ...] = ("geo", "quat", "riemannian", "classical")


@dataclass(frozen=True)
class SetPoint:
    """One set-point of a skill.

    Attributes
    ----------
    p : ndarray, shape (3,)
        Position, m.
    q : ndarray, shape (4,)
        Orientation, wxyz.
    fn : float
        Normal force, N.
    v : ndarray, shape (3,)
        Feed-forward velocity, m/s.
    omega : ndarray, shape (3,)
        Feed-forward angular velocity (world frame), rad/s.
    progress : float
        Fraction of the pass done, in [0, 1].
    done : bool
        True once the pass is complete.
    """

    p: Array
    q: Array
    fn: float
    v: Array
    omega: Array
    progress: float
    done: bool


class Skill(Protocol):
    """What the stepper and the rollouts need from a skill."""

    def start(self, p0: ArrayLike | None = None, q0: ArrayLike | None = None,
              goal_p: ArrayLike | None = None, goal_q: ArrayLike | None = None, speed: float = 1.0,
              dt: float = 0.001) -> SetPoint: ...

    def step(self, p_meas: ArrayLike, q_meas: ArrayLike, dt: float) -> SetPoint: ...


@dataclass
class SynchronizedSkill:
    """AL-DMP position + Geo-DMP orientation + force on one progress variable.

    Build with :meth:`fit`; call :meth:`start` (optionally with new start and goal poses and a
    speed factor), then :meth:`step` at the control rate with the measured pose.

    Attributes
    ----------
    reference : PhaseReference
        The demonstration resampled in progress.
    position : EuclideanDMP or None
        AL-DMP over arc length; None when the pass does not translate.
    orientation : GoalErrorDMP or OrientationDMP or None
        Geo-DMP over geodesic length; None when the pass does not rotate. By default in
        goal-error coordinates (a linear DMP on e = 2 log(g * conj(q)) over l), which is stable
        for any remaining rotation; ``geo_form='s3'`` gives the paper's eq. 26 on S3, whose
        spring turns repulsive across the axis beyond 180 degrees of remaining rotation (a
        2-degree goal change about a perpendicular axis then moves the chamfer pass by 16).
    force : ForceProfile
        Force over normalized progress.
    stop_error : float
        Tracking error (m, orientation counted as rho * angle) at which the phase runs at half
        speed (phase stopping).
    max_lead : float
        The set-point never leads the measured progress by more than this (m of progress).
    """

    reference: PhaseReference
    position: EuclideanDMP | None
    orientation: GoalErrorDMP | OrientationDMP | None
    force: ForceProfile
    stop_error: float = 0.002
    max_lead: float = 0.004
    _table: list[tuple[float, ...]] = field(default_factory=list, repr=False)
    _lam: float = 0.0
    _lam_meas_idx: int = 0
    _speed: float = 1.0
    _feed: float | None = None
    _last: tuple[float, ...] | None = None
    _h: float = 1.0
    _rho: float = DEFAULT_RHO
    _length: float = 0.0
    _n_last: int = 0
    rate: float = 0.0

    @classmethod
    def fit(
        cls,
        demo: Demonstration,
        n_basis: int | None = None,
        rho: float = DEFAULT_RHO,
        spacing: float = 0.0005,
        smooth_s: float = 0.1,
        window_m: float = 0.02,
        window_rad: float = 0.35,
        a_z: float = 25.0,
        geo_form: GeoForm = "error",
    ) -> "SynchronizedSkill":
        """Learn the skill from one demonstration (or a planned reference).

        Parameters
        ----------
        demo : Demonstration
        n_basis : int, optional
            Kernels per DMP; chosen by generalized cross-validation when omitted.
        rho : float
            Metres per radian of the combined progress.
        spacing : float
            Progress grid spacing, m.
        smooth_s : float
            Time-domain smoothing window, s.
        window_m, window_rad : float
            Savitzky-Golay windows for the derivatives in arc length (m) and geodesic length
            (rad): second derivatives in length amplify what noise the smoothing left.
        """
        ref = build_reference(demo, rho=rho, spacing=spacing, smooth_s=smooth_s)
        position = fit_al_dmp(ref, n_basis, spacing, window_m, a_z)
        orientation = fit_geo_dmp(ref, n_basis, rho, spacing, window_rad, a_z, geo_form)
        force = ForceProfile.fit(ref.lam / ref.length, ref.fn, n_basis=n_basis)
        return cls(ref, position, orientation, force)

    # ------------------------------------------------------------------ execution

    def start(
        self,
        p0: ArrayLike | None = None,
        q0: ArrayLike | None = None,
        goal_p: ArrayLike | None = None,
        goal_q: ArrayLike | None = None,
        speed: float = 1.0,
        feed: float | None = None,
        dt: float | None = None,
    ) -> SetPoint:
        """Integrate the DMPs for these endpoints and reset the progress to 0 (``dt`` is
        accepted for interface parity with the time-based skills; any period may be stepped).

        Parameters
        ----------
        p0, q0 : array_like, optional
            Start pose (default: the demonstrated start).
        goal_p, goal_q : array_like, optional
            Goal pose (default: the demonstrated goal).
        speed : float
            Factor on the demonstrated feed rate (> 0).
        feed : float, optional
            A constant progress rate in m/s instead of the demonstrated profile.
        """
        if not speed > 0 or not math.isfinite(speed):
            raise ValueError(f"speed must be a finite number > 0, got {speed}")
        if feed is not None and (not feed > 0 or not math.isfinite(feed)):
            raise ValueError(f"feed must be a finite number > 0 (m/s), got {feed}")
        ref = self.reference
        lam = ref.lam
        ds_dlam = np.gradient(ref.s, lam)
        if self.position is not None:
            dmp = self.position.with_endpoints(p0, goal_p)
            s_grid, y, yd = dmp.rollout(n=max(len(lam), 16))
            p_tab = np.column_stack([np.interp(ref.s, s_grid, y[:, i]) for i in range(3)])
            v_tab = np.column_stack([np.interp(ref.s, s_grid, yd[:, i]) for i in range(3)]) * ds_dlam[:, None]
        else:
            start = ref.p[0] if p0 is None else np.asarray(p0, float)
            end = ref.p[-1] if goal_p is None else np.asarray(goal_p, float)
            w = (lam / ref.length)[:, None]
            p_tab = (1 - w) * start + w * end
            v_tab = np.gradient(p_tab, lam, axis=0)
        if self.orientation is not None:
            odmp = self.orientation.with_endpoints(q0, goal_q)
            l_grid, qr, _ = odmp.rollout(n=max(len(lam), 64))
            q_tab = interp_quaternions(ref.l, l_grid, qr)
            # Angular velocity per unit progress from the tabulated orientations (world frame).
            w_tab = 2.0 * quat.log_shortest(quat.multiply(np.roll(q_tab, -1, axis=0), quat.conjugate(q_tab)))
            w_tab[-1] = w_tab[-2] if len(w_tab) > 1 else 0.0
            w_tab = w_tab / ref.spacing
        else:
            qa = ref.q[0] if q0 is None else quat.as_quaternions(q0, "start orientation")
            qb = ref.q[-1] if goal_q is None else quat.as_quaternions(goal_q, "goal orientation")
            q_tab = quat.slerp(qa, qb, lam / ref.length)
            rel = 2.0 * quat.log_shortest(quat.multiply(qb, quat.conjugate(qa)))
            w_tab = np.tile(rel / ref.length, (len(lam), 1))
        f_tab = self.force(lam / ref.length)
        speed_tab = ref.speed if feed is None else np.full(len(lam), float(feed))
        table = np.column_stack([p_tab, q_tab, f_tab, v_tab, w_tab, speed_tab])
        if not np.all(np.isfinite(table)):
            raise ValueError("the skill produced non-finite set-points for these endpoints")
        self._table = [tuple(row) for row in table.tolist()]
        self._lam = 0.0
        self._lam_meas_idx = 0
        self._speed = float(speed)
        self._feed = feed
        self._last = self._table[0]
        # Constants of the 1 kHz path, cached as plain floats.
        self._h = ref.spacing
        self._rho = ref.rho
        self._length = ref.length
        self._n_last = len(self._table) - 1
        self.rate = 0.0
        return self._setpoint(self._table[0], 0.0, 0.0)

    @property
    def length(self) -> float:
        """Total progress of the pass, m (combined length)."""
        return self.reference.length

    @property
    def progress(self) -> float:
        """The set-point's progress lambda, m."""
        return self._lam

    def measured_progress(self) -> float:
        """The measured pose's progress (projection on the path), m."""
        return self._lam_meas_idx * self.reference.spacing

    def _interp(self, lam: float) -> tuple[float, ...]:
        tab = self._table
        x = lam / self._h
        k = int(x)
        if k >= self._n_last:
            return tab[-1]
        a = x - k
        r0, r1 = tab[k], tab[k + 1]
        b = 1.0 - a
        row = [b * u + a * v for u, v in zip(r0, r1)]
        # Renormalize the interpolated quaternion (nlerp between dense neighbours).
        nq = math.sqrt(row[3] * row[3] + row[4] * row[4] + row[5] * row[5] + row[6] * row[6])
        row[3] /= nq
        row[4] /= nq
        row[5] /= nq
        row[6] /= nq
        return tuple(row)

    def _project(self, p: tuple[float, float, float], q: tuple[float, float, float, float]) -> int:
        """Hill-climb the nearest progress sample to the measured pose, from the last one."""
        tab = self._table
        rho2 = self._rho * self._rho
        last = self._n_last
        px, py, pz = p
        qw, qx, qy, qz = q

        def cost(i: int) -> float:
            r = tab[i]
            dx, dy, dz = px - r[0], py - r[1], pz - r[2]
            d = abs(qw * r[3] + qx * r[4] + qy * r[5] + qz * r[6])
            ang = 2.0 * math.acos(d if d < 1.0 else 1.0)
            return dx * dx + dy * dy + dz * dz + rho2 * ang * ang

        i = self._lam_meas_idx
        c = cost(i)
        # Forward first (the usual direction), then backward.
        while i < last:
            cn = cost(i + 1)
            if cn >= c:
                break
            i, c = i + 1, cn
        while i > 0:
            cp = cost(i - 1)
            if cp >= c:
                break
            i, c = i - 1, cp
        return i

    def step(self, p_meas: ArrayLike, q_meas: ArrayLike, dt: float) -> SetPoint:
        """Advance the progress by one control period given the measured pose.

        Parameters
        ----------
        p_meas : array_like, shape (3,)
            Measured tool position, m.
        q_meas : array_like, shape (4,)
            Measured tool orientation, wxyz.
        dt : float
            Control period, s.
        """
        if not self._table:
            raise RuntimeError("start() the skill before stepping it")
        p = (float(p_meas[0]), float(p_meas[1]), float(p_meas[2]))
        q = (float(q_meas[0]), float(q_meas[1]), float(q_meas[2]), float(q_meas[3]))
        row = self.fast_step(p, q, dt)
        return self._setpoint(row, self._lam, self.rate)

    def _setpoint(self, row: tuple[float, ...], lam: float, rate: float) -> SetPoint:
        length = self.reference.length
        return SetPoint(
            p=np.array(row[0:3]),
            q=np.array(row[3:7]),
            fn=row[7],
            v=np.array(row[8:11]) * rate,
            omega=np.array(row[11:14]) * rate,
            progress=lam / length,
            done=lam >= length,
        )

    def fast_step(self, p_meas: tuple[float, float, float], q_meas: tuple[float, float, float, float], dt: float) -> tuple[float, ...]:
        """:meth:`step` without building arrays, for the 1 kHz loop: returns the raw row
        (px, py, pz, qw, qx, qy, qz, fn, dp/dlam (3), domega/dlam (3), demonstrated rate).
        Velocities are the row's dp/dlam and domega/dlam times :attr:`rate` (m/s of progress)."""
        self._lam_meas_idx = self._project(p_meas, q_meas)
        last = self._last
        assert last is not None
        lam = self._lam
        self.rate = self._advance_rate(p_meas, q_meas, last)
        lam = lam + self.rate * dt
        if lam > self._length:
            lam = self._length
        self._lam = lam
        row = self._interp(lam)
        self._last = row
        return row

    def _advance_rate(self, p: tuple[float, ...], q: tuple[float, ...], last: tuple[float, ...]) -> float:
        """Progress rate (m/s): the demonstrated feed times the speed factor, slowed while the
        tracking error is large (phase stopping) and stopped when the set-point leads the
        measured progress by more than :attr:`max_lead`."""
        dx, dy, dz = p[0] - last[0], p[1] - last[1], p[2] - last[2]
        err = math.sqrt(dx * dx + dy * dy + dz * dz) + self._rho * qt.angle(q, last[3:7])
        if self._lam - self._lam_meas_idx * self._h > self.max_lead:
            return 0.0
        e = err / self.stop_error
        return self._speed * last[14] / (1.0 + e * e)


@dataclass
class TimeIndexedSkill:
    """Time-based baselines: position DMP + orientation DMP + force, all on the clock's phase.

    Attributes
    ----------
    method : str
        'quat' (Quat-DMP), 'riemannian' (Koutras-Doulgeri) or 'classical' (DMP on the quaternion
        components, renormalized: the naive form the paper criticises).
    position : EuclideanDMP
        Classical DMP in time.
    orientation : OrientationDMP or GoalErrorDMP or EuclideanDMP
    force : ForceProfile
    duration : float
        Demonstrated duration tau, s.
    """

    method: str
    position: EuclideanDMP
    orientation: OrientationDMP | GoalErrorDMP | EuclideanDMP
    force: ForceProfile
    duration: float
    _tau: float = 1.0
    _t: float = 0.0
    _k: int = 0
    _dt: float = 0.001
    _pos: FedBackEuclidean | None = None
    _ori: FedBackQuat | FedBackRiemannian | FedBackComponents | None = None
    _force_tab: list[float] = field(default_factory=list)
    _feedback: bool = True

    @classmethod
    def fit(cls, demo: Demonstration, method: str = "quat", n_basis: int | None = None,
            rate_hz: float = 200.0, smooth_s: float = 0.1, window_s: float = 0.4) -> "TimeIndexedSkill":
        """Learn the baseline from one demonstration: the same time-domain smoothing as the
        synchronized skill, then resampled uniformly in time at ``rate_hz`` (rests kept: a
        time-based method learns the clock)."""
        if method not in ("quat", "riemannian", "classical"):
            raise ValueError(f"unknown time-based method {method!r}; choose quat, riemannian or classical")
        dt = float(np.median(np.diff(demo.t)))
        win = max(5, int(round(smooth_s / dt)) | 1)
        smooth = Demonstration(demo.t - demo.t[0], savgol(demo.p, win), smooth_quaternions(demo.q, win),
                               savgol(demo.fn, win))
        d = resample_uniform_time(smooth, rate_hz)
        t = d.t
        smooth_n = max(5, int(round(window_s * rate_hz)) | 1)
        position = EuclideanDMP.fit(t, d.p, n_basis=n_basis, smooth=smooth_n)
        orientation: OrientationDMP | GoalErrorDMP | EuclideanDMP
        if method == "quat":
            orientation = OrientationDMP.fit(t, d.q, n_basis=n_basis, smooth=smooth_n)
        elif method == "riemannian":
            orientation = GoalErrorDMP.fit(t, d.q, n_basis=n_basis, smooth=smooth_n)
        else:
            orientation = EuclideanDMP.fit(t, d.q, n_basis=n_basis, smooth=smooth_n)
        force = ForceProfile.fit(t / t[-1], d.fn, n_basis=n_basis)
        return cls(method, position, orientation, force, float(t[-1]))

    def start(self, p0: ArrayLike | None = None, q0: ArrayLike | None = None,
              goal_p: ArrayLike | None = None, goal_q: ArrayLike | None = None, speed: float = 1.0,
              dt: float = 0.001, feedback: bool = True) -> SetPoint:
        """Reset the clock; ``speed`` K runs K times faster (tau / K); ``dt`` is the period
        :meth:`step` will be called with (the forcing and the force are tabulated for it).
        ``feedback`` False: every step ignores the measurement and continues from the DMP's own
        state (the open-loop DMP, as a time-indexed DMP runs on a robot)."""
        if not speed > 0 or not math.isfinite(speed):
            raise ValueError(f"speed must be a finite number > 0, got {speed}")
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt}")
        self._tau = self.duration / speed
        self._feedback = bool(feedback)
        self._t = 0.0
        self._k = 0
        self._dt = dt
        # Every DMP here is fitted over u = demonstration time, U = duration: du = K dt.
        du = dt * speed
        n = int(math.ceil(self._tau / dt)) + 1
        self._pos = FedBackEuclidean(self.position.with_endpoints(p0, goal_p), du, n)
        ori = self.orientation
        if isinstance(ori, EuclideanDMP):
            self._ori = FedBackComponents(ori.with_endpoints(
                None if q0 is None else quat.as_quaternions(q0, "start orientation"),
                None if goal_q is None else quat.as_quaternions(goal_q, "goal orientation")), du, n)
        elif isinstance(ori, GoalErrorDMP):
            self._ori = FedBackRiemannian(ori.with_endpoints(q0, goal_q), du, n)
        else:
            self._ori = FedBackQuat(ori.with_endpoints(q0, goal_q), du, n)
        self._force_tab = self.force(np.minimum(np.arange(n + 1) * dt / self._tau, 1.0)).tolist()
        return self._setpoint(self._current_row(), np.zeros(3), np.zeros(3))

    @property
    def progress(self) -> float:
        """Phase of the clock, t / tau in [0, 1]."""
        return min(self._t / self._tau, 1.0)

    @property
    def done(self) -> bool:
        """True once the clock has reached tau."""
        return self._t >= self._tau

    def _current_row(self) -> tuple[float, ...]:
        assert self._pos is not None and self._ori is not None
        f = self._force_tab[min(self._k, len(self._force_tab) - 1)]
        return (*self._pos.y, *qt.canonical(self._ori.q), float(f))

    def _setpoint(self, row: tuple[float, ...], v: Array, omega: Array) -> SetPoint:
        return SetPoint(np.array(row[0:3]), np.array(row[3:7]), row[7], v, omega, self.progress, self.done)

    def fast_step(self, p_meas: tuple[float, float, float], q_meas: tuple[float, float, float, float],
                  dt: float) -> tuple[float, ...]:
        """:meth:`step` without arrays, for the control loop: takes the measured position (m)
        and unit quaternion (wxyz) as float tuples (ignored when started without feedback),
        returns the row (px, py, pz, qw, qx, qy, qz, fn) of the next set-point; :attr:`progress`
        and :attr:`done` follow the clock."""
        if self._pos is None or self._ori is None:
            raise RuntimeError("start() the skill before stepping it")
        if abs(dt - self._dt) > 1e-9:
            raise ValueError(f"step dt {dt} differs from the dt given to start() ({self._dt})")
        if not self._feedback:
            p_meas, q_meas = self._pos.y, self._ori.q  # type: ignore[assignment]
        self._pos.step(p_meas, self._k)
        self._ori.step(q_meas, self._k)
        self._k += 1
        self._t += dt
        return self._current_row()

    def step(self, p_meas: ArrayLike, q_meas: ArrayLike, dt: float) -> SetPoint:
        """One control period: take the measured pose (and its finite-difference velocity) as
        the DMP state, advance the clock by dt, return the next set-point.

        Parameters
        ----------
        p_meas : array_like, shape (3,)
            Measured tool position, m.
        q_meas : array_like, shape (4,)
            Measured tool orientation, wxyz (renormalized; refused if its norm is off by > 1e-2).
        dt : float
            Control period, s: the ``dt`` given to :meth:`start`.
        """
        pm = np.asarray(p_meas, float)
        qm = quat.as_quaternions(q_meas, "measured orientation", tol=1e-2)
        row = self.fast_step((float(pm[0]), float(pm[1]), float(pm[2])),
                             (float(qm[0]), float(qm[1]), float(qm[2]), float(qm[3])), dt)
        v = (np.array(row[0:3]) - pm) / dt
        omega = 2.0 * quat.log_shortest(quat.multiply(np.array(row[3:7]), quat.conjugate(qm))) / dt
        return self._setpoint(row, v, omega)


def fit_skill(demo: Demonstration, method: str = "geo", n_basis: int | None = None) -> "SynchronizedSkill | TimeIndexedSkill":
    """Fit the skill of ``method`` ('geo', 'quat', 'riemannian' or 'classical') to a demonstration."""
    if method == "geo":
        return SynchronizedSkill.fit(demo, n_basis=n_basis)
    if method in ("quat", "riemannian", "classical"):
        return TimeIndexedSkill.fit(demo, method, n_basis=n_basis)
    raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
