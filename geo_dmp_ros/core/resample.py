"""Resampling a demonstration in path length: the cure for METHOD.md trap 4.

Second derivatives in arc or geodesic length explode at high sampling rates and where the
motion rests (ds -> 0). So: smooth in time, measure progress from the *smoothed* speed with
rests zeroed (noise at rest must not count as path), drop stationary samples, resample
uniformly in progress, and differentiate with Savitzky-Golay filters on that uniform grid.

Progress is the combined length d lambda^2 = ds^2 + (rho dl)^2 (METHOD.md section 7), so a
pass that turns in place still advances; ``rho`` (metres per radian) sets how much a radian of
tool rotation counts against a metre of travel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .demonstration import Demonstration

Array = NDArray[np.float64]

#: Default length scale of the combined progress, metres per radian.
DEFAULT_RHO = 0.05


def savgol(values: ArrayLike, window: int, order: int = 3, deriv: int = 0, delta: float = 1.0) -> Array:
    """Savitzky-Golay filter along axis 0 that tolerates short inputs (window shrunk, odd)."""
    v = np.asarray(values, dtype=float)
    n = v.shape[0]
    w = min(int(window) | 1, n if n % 2 == 1 else n - 1)
    if w <= order + 1:
        # Too short to filter: finite differences.
        out = v
        for _ in range(deriv):
            out = np.gradient(out, delta, axis=0)
        return out
    from scipy.signal import savgol_filter  # here: scipy.signal takes ~1 s to import, and most users never filter

    return savgol_filter(v, w, order, deriv=deriv, delta=delta, axis=0, mode="interp")


def smooth_quaternions(q: ArrayLike, window: int, order: int = 3) -> Array:
    """Savitzky-Golay on sign-continuous components, renormalized, shape (N, 4).

    Valid while a window spans a small rotation (the chord of a smooth curve on S3)."""
    qc = quat.make_continuous(np.asarray(q, dtype=float))
    sm = savgol(qc, window, order)
    return sm / np.linalg.norm(sm, axis=1, keepdims=True)


def interp_rows(u_new: ArrayLike, u: ArrayLike, rows: ArrayLike) -> Array:
    """Each column of ``rows`` (N, K) linearly interpolated at ``u_new`` (M,) (or a scalar)
    from the increasing ``u`` (N,): (M, K)."""
    u_new = np.atleast_1d(np.asarray(u_new, float))
    rows = np.asarray(rows, float)
    return np.stack([np.interp(u_new, u, rows[:, j]) for j in range(rows.shape[1])], axis=1)


def interp_quaternions(u_new: ArrayLike, u: ArrayLike, q: ArrayLike) -> Array:
    """Interpolate sign-continuous quaternions at u_new (normalized linear = nlerp), (M, 4)."""
    qc = quat.make_continuous(np.asarray(q, dtype=float))
    out = np.column_stack([np.interp(u_new, u, qc[:, i]) for i in range(4)])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def cumulative_lengths(p: Array, q: Array) -> tuple[Array, Array]:
    """Cumulative arc length s (m) and geodesic length l (rad), each shape (N,), from 0."""
    ds = np.linalg.norm(np.diff(p, axis=0), axis=1)
    dl = quat.distance(q[1:], q[:-1])
    return np.concatenate([[0.0], np.cumsum(ds)]), np.concatenate([[0.0], np.cumsum(dl)])


def smooth_lengths(p: Array, q: Array, h: float, window: int) -> tuple[Array, Array]:
    """Cumulative arc length s (m) and geodesic length l (rad) from Savitzky-Golay derivatives
    on a uniform grid of spacing h: unlike chord sums, residual noise does not inflate them."""
    ds = np.linalg.norm(savgol(p, window, 3, deriv=1, delta=h), axis=1)
    qc = quat.make_continuous(q)
    dq = savgol(qc, window, 3, deriv=1, delta=h)
    dl = 2.0 * np.linalg.norm(dq - np.sum(dq * qc, axis=1, keepdims=True) * qc, axis=1)

    def integrate(rate: Array) -> Array:
        return np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * h)])

    return integrate(ds), integrate(dl)


def uniform_in(u: Array, n: int) -> tuple[Array, Array]:
    """Indices-free helper: strictly increasing subset mask of u and a uniform grid of n points
    over [u0, u_end]. Returns (mask, grid)."""
    keep = np.concatenate([[True], np.diff(u) > 1e-12 * max(float(u[-1] - u[0]), 1e-300)])
    return keep, np.linspace(u[0], u[-1], n)


@dataclass(frozen=True)
class PhaseReference:
    """A demonstration resampled uniformly in combined progress lambda.

    Attributes
    ----------
    lam : ndarray, shape (M,)
        Progress grid, metres (combined length), uniform, from 0 to ``length``.
    p : ndarray, shape (M, 3)
        Smoothed positions, m.
    q : ndarray, shape (M, 4)
        Smoothed orientations, wxyz, sign-continuous.
    fn : ndarray, shape (M,)
        Normal force, N.
    t : ndarray, shape (M,)
        Demonstration time at each progress sample, s (non-decreasing).
    s : ndarray, shape (M,)
        Arc length at each sample, m (non-decreasing).
    l : ndarray, shape (M,)
        Geodesic length at each sample, rad (non-decreasing).
    speed : ndarray, shape (M,)
        Demonstrated progress rate d lambda / dt, m/s (floored so execution never stalls).
    rho : float
        Length scale of the combined progress, m/rad.
    """

    lam: Array
    p: Array
    q: Array
    fn: Array
    t: Array
    s: Array
    l: Array
    speed: Array
    rho: float

    @property
    def length(self) -> float:
        return float(self.lam[-1])

    @property
    def spacing(self) -> float:
        return float(self.lam[1] - self.lam[0])


def build_reference(
    demo: Demonstration,
    rho: float = DEFAULT_RHO,
    spacing: float = 0.0005,
    smooth_s: float = 0.06,
    rest_speed: float = 0.002,
    speed_floor: float = 0.2,
) -> PhaseReference:
    """Smooth, drop rests, and resample a demonstration uniformly in combined progress.

    Parameters
    ----------
    demo : Demonstration
    rho : float
        Metres per radian in d lambda^2 = ds^2 + (rho dl)^2.
    spacing : float
        Progress grid spacing, m.
    smooth_s : float
        Savitzky-Golay window in seconds for the time-domain smoothing.
    rest_speed : float
        Combined speed (m/s) below which the demonstrator is taken to be at rest.
    speed_floor : float
        Minimum of the stored progress rate, as a fraction of its mean while moving.

    Raises
    ------
    ValueError
        If the demonstration does not move (no progress beyond the rest threshold).
    """
    if rho <= 0 or spacing <= 0 or smooth_s <= 0:
        raise ValueError("rho, spacing and smooth_s must be > 0")
    t = demo.t
    dt = float(np.median(np.diff(t)))
    win = max(5, int(round(smooth_s / dt)) | 1)
    p = savgol(demo.p, win)
    q = smooth_quaternions(demo.q, win)
    fn = savgol(demo.fn, win)
    # Smoothed speeds: translation (m/s) and rotation (rad/s) from the filtered derivatives.
    v = np.linalg.norm(savgol(demo.p, win, deriv=1, delta=dt), axis=1)
    dq = savgol(quat.make_continuous(demo.q), win, deriv=1, delta=dt)
    # |omega| = 2 |dq/dt| for a unit quaternion.
    w = 2.0 * np.linalg.norm(dq - np.sum(dq * q, axis=1, keepdims=True) * q, axis=1)
    v_lam = np.sqrt(v**2 + (rho * w) ** 2)
    moving = v_lam > rest_speed
    if not np.any(moving):
        raise ValueError(
            f"the demonstration never moves faster than {rest_speed} m/s (combined speed); nothing to learn"
        )
    # Progress from the smoothed speed with rests zeroed (trapezoid rule).
    v_eff = np.where(moving, v_lam, 0.0)
    lam_t = np.concatenate([[0.0], np.cumsum(0.5 * (v_eff[1:] + v_eff[:-1]) * np.diff(t))])
    total = float(lam_t[-1])
    m = max(int(np.ceil(total / spacing)) + 1, 8)
    keep, grid = uniform_in(lam_t, m)
    lt = lam_t[keep]
    p_g = np.column_stack([np.interp(grid, lt, p[keep, i]) for i in range(3)])
    q_g = interp_quaternions(grid, lt, q[keep])
    f_g = np.interp(grid, lt, fn[keep])
    t_g = np.interp(grid, lt, t[keep])
    s_g, l_g = smooth_lengths(p_g, q_g, float(grid[1] - grid[0]), max(5, int(0.01 / spacing) | 1))
    speed = np.interp(grid, lt, v_lam[keep])
    speed = np.clip(speed, speed_floor * float(np.mean(v_lam[moving])), None)
    return PhaseReference(grid, p_g, q_g, f_g, t_g - t_g[0], s_g, l_g, speed, float(rho))


def resample_uniform_time(demo: Demonstration, rate_hz: float) -> Demonstration:
    """Resample a demonstration uniformly in time (positions, nlerp orientations, force)."""
    n = max(int(round(demo.duration * rate_hz)) + 1, 3)
    t = np.linspace(demo.t[0], demo.t[-1], n)
    p = np.column_stack([np.interp(t, demo.t, demo.p[:, i]) for i in range(3)])
    return Demonstration(t, p, interp_quaternions(t, demo.t, demo.q), np.interp(t, demo.t, demo.fn))
