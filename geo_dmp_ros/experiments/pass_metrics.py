"""Per-pass measures of an executed grind, from arrays (ROS-free: numpy and scipy only).

- :func:`window_real_time_factor`: simulated seconds per bag (receive) second between the
  first and the last recorded ``clock`` tick inside a window of the bag.
- :func:`stream_gaps`: gaps of a message stream (header stamps or receive times) against a
  nominal period: how many are longer than a limit, the largest, the mean rate.
- :func:`path_deviation`: the executed tool point against the polyline of the set-points: the
  distance to it and its components across the path (lateral: perpendicular to the local path
  tangent and to the tool axis) and along the tool axis (normal).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: A grind whose simulation ran slower than this over the pass is not representative.
MIN_REPRESENTATIVE_RTF = 0.98
#: A set-point gap longer than this (s) is a missed period of the 1 kHz stepper.
GAP_LIMIT_S = 1.5e-3
#: Target of issue 10: lateral deviation RMS of the executed tool point from the planned path, mm.
LATERAL_RMS_TARGET_MM = 0.5


def window_real_time_factor(t_log: Array, t_sim: Array, t0: float, t1: float) -> float:
    """(sim[last] - sim[first]) / (log[last] - log[first]) over the clock ticks whose receive
    times lie in [t0, t1]; nan with fewer than two ticks there (or no receive time between them)."""
    t_log, t_sim = np.asarray(t_log, float), np.asarray(t_sim, float)
    inside = (t_log >= t0) & (t_log <= t1)
    if np.count_nonzero(inside) < 2:
        return float("nan")
    tl, ts = t_log[inside], t_sim[inside]
    order = np.argsort(tl, kind="stable")
    tl, ts = tl[order], ts[order]
    if tl[-1] <= tl[0]:
        return float("nan")
    return float((ts[-1] - ts[0]) / (tl[-1] - tl[0]))


def stream_gaps(t: Array, limit_s: float = GAP_LIMIT_S, period_s: float = 1e-3) -> dict[str, float | int]:
    """Gaps between consecutive times of a stream (sorted first): ``n`` messages,
    ``gaps_over_limit`` (how many are longer than ``limit_s``), ``missing_periods`` (the
    ``period_s`` periods those gaps hold beyond one each, rounded), ``max_gap_ms``, ``mean_hz``."""
    t = np.sort(np.asarray(t, float))
    if len(t) < 2 or t[-1] <= t[0]:
        return {"n": int(len(t)), "gaps_over_limit": 0, "missing_periods": 0, "max_gap_ms": float("nan"),
                "mean_hz": float("nan")}
    dt = np.diff(t)
    long = dt[dt > limit_s]
    return {"n": int(len(t)), "gaps_over_limit": int(len(long)),
            "missing_periods": int(np.sum(np.maximum(np.round(long / period_s) - 1, 0))),
            "max_gap_ms": float(dt.max() * 1e3), "mean_hz": float((len(t) - 1) / (t[-1] - t[0]))}


def _unit(v: Array) -> Array:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def path_deviation(x: Array, path: Array, axes: Array, tangent_half_window: float = 1e-3,
                   k_nearest: int = 16) -> dict[str, Array]:
    """The executed points ``x`` (N, 3) against the polyline through ``path`` (M, 3, in order)
    whose tool axes (unit, z of the tool frame) at its vertices are ``axes`` (M, 3).

    For each point: the nearest point c of the polyline, the path tangent t there (the chord
    between the polyline's points ``tangent_half_window`` m of arc length before and after c,
    so a short segment's rounding does not turn it), the tool axis a there (interpolated in arc
    length, made perpendicular to t), and d = x - c split into ``lateral`` = d . (a x t) (across
    the path, in the surface's tangent plane; positive to the right of the feed seen from behind
    the tool) and ``normal`` = d . a (along the tool axis, into the part). Returns metres:
    ``distance`` = |d|, ``lateral``, ``normal``, and ``arc`` (the arc length of c). Empty arrays
    when the polyline has fewer than two distinct vertices."""
    from scipy.spatial import cKDTree

    x = np.asarray(x, float).reshape(-1, 3)
    path = np.asarray(path, float).reshape(-1, 3)
    axes = np.asarray(axes, float).reshape(-1, 3)
    empty = {k: np.zeros(0) for k in ("distance", "lateral", "normal", "arc")}
    if len(path) == 0 or len(x) == 0:
        return empty
    # Drop repeated vertices (a held set-point waits on the path): zero-length segments.
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
    path, axes = path[keep], axes[keep]
    if len(path) < 2:
        return empty
    seg = np.diff(path, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    s_vert = np.concatenate([[0.0], np.cumsum(seg_len)])
    k = min(k_nearest, len(path))
    _, near = cKDTree(path).query(x, k=k)
    near = np.asarray(near).reshape(len(x), k)
    # Candidate segments: both sides of each of the k nearest vertices.
    cand = np.clip(np.concatenate([near - 1, near], axis=1), 0, len(seg) - 1)
    a0, d = path[cand], seg[cand]
    u = np.clip(np.einsum("nkj,nkj->nk", x[:, None, :] - a0, d) / np.einsum("nkj,nkj->nk", d, d), 0.0, 1.0)
    foot = a0 + u[..., None] * d
    dist2 = np.sum((x[:, None, :] - foot) ** 2, axis=2)
    best = np.argmin(dist2, axis=1)
    rows = np.arange(len(x))
    c = foot[rows, best]
    i_seg = cand[rows, best]
    arc = s_vert[i_seg] + u[rows, best] * seg_len[i_seg]

    def at(s: Array) -> Array:
        s = np.clip(s, 0.0, s_vert[-1])
        return np.stack([np.interp(s, s_vert, path[:, j]) for j in range(3)], axis=1)

    tangent = _unit(at(arc + tangent_half_window) - at(arc - tangent_half_window))
    axis = _unit(np.stack([np.interp(arc, s_vert, axes[:, j]) for j in range(3)], axis=1))
    axis = _unit(axis - np.sum(axis * tangent, axis=1, keepdims=True) * tangent)
    across = np.cross(axis, tangent)
    dev = x - c
    return {"distance": np.linalg.norm(dev, axis=1), "lateral": np.sum(dev * across, axis=1),
            "normal": np.sum(dev * axis, axis=1), "arc": arc}


def stats(x: Array) -> dict[str, float]:
    """max |x|, RMS and mean (nan for none)."""
    x = np.asarray(x, float)
    if len(x) == 0:
        return {"max": float("nan"), "rms": float("nan"), "mean": float("nan")}
    return {"max": float(np.max(np.abs(x))), "rms": float(np.sqrt(np.mean(x**2))), "mean": float(np.mean(x))}


def representative(rtf_pass: float, limit: float = MIN_REPRESENTATIVE_RTF,
                   lockstep: bool = False) -> tuple[bool | None, str]:
    """(representative?, why not): a pass over which the simulation ran slower than ``limit``
    times real time is not (the wall-clock stepper and controller met a slowed plant); None
    when the factor is unknown. A lockstep pass always is: its nodes ran on simulated time."""
    if lockstep:
        return True, ""
    if not np.isfinite(rtf_pass):
        return None, "unknown: no clock ticks recorded over the pass, the real-time factor is not known"
    if rtf_pass < limit:
        return False, (f"not representative: the simulation ran slower than real time (real-time factor "
                       f"{rtf_pass:.3f} over the pass, below {limit:.2f}): the stepper and the controller, "
                       f"paced by the wall clock, met a slowed plant")
    return True, ""


__all__ = ["GAP_LIMIT_S", "LATERAL_RMS_TARGET_MM", "MIN_REPRESENTATIVE_RTF", "path_deviation",
                      "representative", "stats", "stream_gaps", "window_real_time_factor"]
