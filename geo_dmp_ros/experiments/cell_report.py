"""Measure executed grinds from their bags: the path against the design model and against the
set-points, the force against the command, the set-point stream's rate and the simulation's
real-time factor over the pass.

An execution bag holds ``sim/tool_pose`` (ground truth from the simulator), ``ft_sensor/wrench``
(or, when a driver profile publishes another wrench, the simulation's exact ``sim/wrench``),
``grind/desired_pose`` and ``grind/desired_wrench`` (and optionally ``joint_commands`` and
``clock``). Contact (grinding) is where a force is commanded and the measured normal force
exceeds ``contact_n``; the pass is the span from the first to the last set-point received while
grinding. A grind whose simulation ran slower than real time over the pass (real-time factor
below 0.98) is flagged as not representative.

Against the design model, a reproduction's error also holds the craftsman's own deviations (his
lean wobbles by degrees on the chamfer), which every method reproduces alike. Given the
demonstration the skill learned from, :func:`demonstration_errors` measures what the paper does
(its Fig. 9): the executed pose against the demonstrated one at equal progress.
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core import quaternion as quat
from ..core.parts import CHAMFER_PART, ChamferPart, FreeFormPart, get_freeform_part
from ..io.bag_reader import open_bag, read_columns
from . import pass_metrics as pm

Array = NDArray[np.float64]

TOPICS = ("sim/tool_pose", "ft_sensor/wrench", "grind/desired_pose", "grind/desired_wrench")
#: The simulation's exact F/T reading, which sim_bridge publishes when its driver's wrench is
#: another (a driver profile's frame, an estimate): the measured force then comes from it.
TRUE_WRENCH = "sim/wrench"


@dataclass(frozen=True)
class Streams:
    """Arrays from one execution bag (times in s from the bag's first message)."""

    t_pose: Array
    p: Array
    q: Array
    t_wrench: Array
    fn: Array
    t_des: Array
    p_des: Array
    t_des_wrench: Array
    fn_des: Array
    t_cmd: Array
    #: Recorded ``clock`` (the simulation's time): bag times (s) and the simulated times (s) at
    #: them; empty when the bag has no clock.
    t_clock: Array = field(default_factory=lambda: np.zeros(0))
    sim_clock: Array = field(default_factory=lambda: np.zeros(0))
    #: Header stamps of ``grind/desired_pose`` (s from the bag's first receive time), in the
    #: order of ``t_des``; empty when not read.
    t_des_stamp: Array = field(default_factory=lambda: np.zeros(0))
    #: Set-point orientations (wxyz), in the order of ``t_des``; empty when not read.
    q_des: Array = field(default_factory=lambda: np.zeros((0, 4)))
    #: A lockstep run (every header stamp is simulated time): all times above are then header
    #: stamps (s from the first), ``t_clock`` equals ``sim_clock``, and ``t_clock_log`` holds
    #: the clock's receive times (s), for the real-time factor.
    lockstep: bool = False
    t_clock_log: Array = field(default_factory=lambda: np.zeros(0))

    def sim_time(self, t: Array) -> Array:
        """Bag times (s) -> the simulation's times (s); the bag's own times without a clock."""
        t = np.asarray(t, float)
        if len(self.t_clock) < 2:
            return t
        # Linear beyond the ends at the clock's mean rate (a message may precede the first tick).
        rate = (self.sim_clock[-1] - self.sim_clock[0]) / max(self.t_clock[-1] - self.t_clock[0], 1e-9)
        inside = np.interp(t, self.t_clock, self.sim_clock)
        before = self.sim_clock[0] + (t - self.t_clock[0]) * rate
        after = self.sim_clock[-1] + (t - self.t_clock[-1]) * rate
        return np.where(t < self.t_clock[0], before, np.where(t > self.t_clock[-1], after, inside))

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per bag second over the recording (nan without a clock)."""
        t = self.t_clock_log if self.lockstep else self.t_clock
        if len(t) < 2 or t[-1] <= t[0]:
            return float("nan")
        return float((self.sim_clock[-1] - self.sim_clock[0]) / (t[-1] - t[0]))


#: What :func:`read_streams` decodes of each topic (``bag_reader.read_columns``).
_COLUMNS = {"sim/tool_pose": ("stamp", "position", "orientation"), "grind/desired_pose": ("stamp", "position", "orientation"),
            "ft_sensor/wrench": ("stamp", "force"), TRUE_WRENCH: ("stamp", "force"),
            "grind/desired_wrench": ("stamp", "force"), "joint_commands": ("stamp",), "clock": ("clock",)}


def read_streams(bag: str | Path) -> Streams:
    """Read the execution topics of ``bag`` into arrays (ValueError if one is missing)."""
    info = open_bag(bag)
    have = {t.strip("/") for t in info.topics}
    optional = [name for name in ("joint_commands", "clock") if name in have]
    core = [TRUE_WRENCH if name == "ft_sensor/wrench" and TRUE_WRENCH in have else name for name in TOPICS]
    data = read_columns(info, {name: _COLUMNS[name] for name in core + optional})
    if TRUE_WRENCH in data:
        data["ft_sensor/wrench"] = data.pop(TRUE_WRENCH)
    t0 = min(int(c.log_time_ns[0]) for c in data.values() if len(c))
    # Lockstep: the stamps are the simulated time (from 0 at the bridge's start, far below any
    # wall-clock epoch); times then come from the stamps, not from when the recorder got them.
    wrench = data["ft_sensor/wrench"]
    lockstep = bool(len(wrench) and len(data.get("clock", ())) and int(wrench["stamp"][0]) // 1_000_000_000 < 1e8)
    log_t0 = t0
    if lockstep:
        t0 = min(int(data[name]["stamp"][0]) for name in TOPICS if len(data[name]))

    def when(name: str) -> Array:
        """The messages' times (s from t0): received, or their stamps in lockstep."""
        c = data[name]
        ns = c["clock" if name == "clock" else "stamp"] if lockstep else c.log_time_ns
        return (ns - t0) * 1e-9

    t_pose, p, q = when("sim/tool_pose"), data["sim/tool_pose"]["position"], data["sim/tool_pose"]["orientation"]
    t_des, p_des, q_des = (when("grind/desired_pose"), data["grind/desired_pose"]["position"],
                           data["grind/desired_pose"]["orientation"])
    t_des_stamp = (data["grind/desired_pose"]["stamp"] - t0) * 1e-9
    t_w, fn = when("ft_sensor/wrench"), -data["ft_sensor/wrench"]["force"][:, 2]  # environment on tool: fn = -force.z
    t_dw, fn_des = when("grind/desired_wrench"), data["grind/desired_wrench"]["force"][:, 2]
    t_cmd = when("joint_commands") if "joint_commands" in data else np.zeros(0)
    if "clock" in data:
        clock_ns = data["clock"]["clock"]
        t_clock, t_clock_log = when("clock"), (data["clock"].log_time_ns - log_t0) * 1e-9
        sim_clock = clock_ns // 1_000_000_000 + 1e-9 * (clock_ns % 1_000_000_000)
    else:
        t_clock, sim_clock, t_clock_log = np.zeros(0), np.zeros(0), np.zeros(0)
    return Streams(t_pose, p, q, t_w, fn, t_des, p_des, t_dw, fn_des, t_cmd, t_clock, sim_clock, t_des_stamp, q_des,
                   lockstep, t_clock_log)


def _rate_stats(t: Array, nominal_hz: float) -> dict[str, float]:
    if len(t) < 3:
        return {"mean_hz": 0.0, "p50_dev_us": float("nan"), "p99_dev_us": float("nan"), "max_gap_ms": float("nan")}
    dt = np.diff(t)
    dev = np.abs(dt - 1.0 / nominal_hz) * 1e6
    return {"mean_hz": float((len(t) - 1) / (t[-1] - t[0])), "p50_dev_us": float(np.percentile(dev, 50)),
            "p99_dev_us": float(np.percentile(dev, 99)), "max_gap_ms": float(dt.max() * 1e3)}


def _freeform_errors(part: FreeFormPart, p: Array, q: Array) -> tuple[Array, Array]:
    """Normal distance (mm) of tool points to the design surface and tool-axis tilt error (deg)."""
    gx, gy = part.gradient(p[:, 0], p[:, 1])
    dist = (p[:, 2] - part.height(p[:, 0], p[:, 1])) / np.sqrt(1.0 + gx**2 + gy**2)
    axis = quat.rotate(q, np.array([0.0, 0.0, 1.0]))
    tilt = np.degrees(np.arccos(np.clip(np.sum(axis * -part.normal(p[:, 0], p[:, 1]), axis=1), -1, 1)))
    return dist * 1e3, tilt


def _chamfer_errors(part: ChamferPart, p: Array, q: Array) -> tuple[Array, Array]:
    """Distance (mm) of tool points to the chamfer's centre line and the tool-axis error (deg)
    against the design orientation at the same angle."""
    phi = np.arctan2(p[:, 1] - part.center[1], p[:, 0] - part.center[0])
    phi = np.unwrap(phi)
    phi = phi + 2 * np.pi * np.round((part.phi_start - phi[0]) / (2 * np.pi)) if len(phi) else phi
    dist = np.linalg.norm(p - part.edge_point(phi), axis=1)
    axis = quat.rotate(q, np.array([0.0, 0.0, 1.0]))
    # The cell's pen leans CHAMFER_TILT_DEG about the feed from the chamfer normal (for reach).
    from ..core.parts import CHAMFER_TILT_DEG

    design_axis = quat.rotate(part.design_orientation(phi, tilt_deg=CHAMFER_TILT_DEG), np.array([0.0, 0.0, 1.0]))
    err = np.degrees(np.arccos(np.clip(np.sum(axis * design_axis, axis=1), -1, 1)))
    return dist * 1e3, err


def commanded_force(s: Streams, t: Array) -> Array:
    """The normal force commanded at times ``t`` (s, the streams' clock), N: the newest
    ``grind/desired_wrench`` at or before each time, as the controller acts on it (a step stays
    a step instead of a ramp between two set-points), 0 before the first."""
    t = np.asarray(t, float)
    if not len(s.t_des_wrench):
        return np.zeros_like(t)
    order = np.argsort(s.t_des_wrench, kind="stable")
    i = np.searchsorted(s.t_des_wrench[order], t, side="right") - 1
    return np.where(i >= 0, s.fn_des[order][np.maximum(i, 0)], 0.0)


def contact_lost_s(s: Streams, contact_n: float = 3.0, settle_s: float = 0.5, lost_n: float = 1.0) -> float:
    """How long the tool lost contact while pressing: simulated seconds with the measured normal
    force below ``lost_n`` N in each pressing phase (a force commanded, > 1 N), from ``settle_s``
    after its touch-down (the first reading above ``contact_n``) to its last reading above
    ``contact_n`` (so the approach, the touch-down and the lift-off are not counted)."""
    t = s.t_wrench
    if len(t) < 2 or not len(s.t_des_wrench):
        return 0.0
    cmd = commanded_force(s, t)
    t_sim = s.sim_time(t)
    dt = np.diff(t_sim, append=t_sim[-1])
    edges = np.diff(np.concatenate([[0], (cmd > 1.0).astype(int), [0]]))
    lost = 0.0
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):  # each pressing phase [a, b)
        ts, fn = t_sim[a:b], s.fn[a:b]
        touched = np.flatnonzero(fn > contact_n)
        if not len(touched):
            continue
        span = (ts >= ts[touched[0]] + settle_s) & (ts <= ts[touched[-1]])
        lost += float(np.sum(dt[a:b][span & (fn < lost_n)]))
    return lost


def demonstration_errors(p: Array, q: Array, demo_p: Array, demo_q: Array) -> tuple[Array, Array]:
    """Executed tool poses against a demonstration at equal progress (the paper's Fig. 9 measure).

    Equal progress is the nearest demonstrated tool point: the orientation is compared with the
    one the craftsman held where the tool now is, whatever the timing.

    Parameters
    ----------
    p, q : ndarray, shapes (n, 3), (n, 4)
        Executed tool points (m) and orientations (wxyz).
    demo_p, demo_q : ndarray, shapes (m, 3), (m, 4)
        The demonstration's tool points (m) and orientations (wxyz), where it ground.

    Returns
    -------
    position_mm, orientation_deg : ndarray, shape (n,)
        Distance to the nearest demonstrated point, mm, and the rotation angle between the
        orientations there, degrees (:func:`~geo_dmp_ros.core.quaternion.angle_error_deg`).
    """
    from scipy.spatial import cKDTree

    if len(demo_p) == 0:
        raise ValueError("demonstration_errors: the demonstration has no samples where it ground")
    if len(p) == 0:
        return np.zeros(0), np.zeros(0)
    dist, idx = cKDTree(demo_p).query(p)
    return dist * 1e3, quat.angle_error_deg(demo_q[idx], q)


def read_demonstration(bag: str | Path, contact_n: float = 3.0) -> tuple[Array, Array]:
    """The tool points (m, (m, 3)) and orientations (wxyz, (m, 4)) of a demonstration bag where
    the craftsman pressed with more than ``contact_n`` N: ground truth (``sim/tool_pose``) when
    the bag has it, else the measured ``tool_pose``."""
    from ..io.bag_demo import read_demo_bag

    info = open_bag(bag)
    have = {t.strip("/") for t in info.topics}
    demo = read_demo_bag(info, pose_topic="sim/tool_pose" if "sim/tool_pose" in have else "tool_pose")
    pressing = demo.fn > contact_n
    if not pressing.any():
        raise ValueError(f"{bag}: the demonstration never pressed with more than {contact_n:g} N")
    return demo.p[pressing], demo.q[pressing]


def grinding_mask(t: Array, s: Streams, contact_n: float, settle_s: float = 0.0) -> Array:
    """Where the tool grinds: force commanded (> 1 N) and measured (> ``contact_n``), optionally
    without the first ``settle_s`` seconds after the command rises (the force step's transient),
    counted in the simulation's time when the bag has its clock (the cell's dynamics run on it:
    on a loaded machine the same transient lasts longer in wall time)."""
    cmd = commanded_force(s, t)
    mask = (cmd > 1.0) & (np.interp(t, s.t_wrench, s.fn) > contact_n)
    if settle_s > 0 and len(s.t_des_wrench):
        rising = s.sim_time(s.t_des_wrench[1:][(s.fn_des[1:] > 1.0) & (s.fn_des[:-1] <= 1.0)])
        t_sim = s.sim_time(t)
        for t_on in rising:
            mask &= ~((t_sim >= t_on) & (t_sim < t_on + settle_s))
    return mask


#: The report's force plot smooths the 1 kHz measured force with a centred moving average over
#: this long, s (zero phase: a step stays where it is; -3 dB at about 18 Hz).
FORCE_FILTER_S = 0.025


def moving_average(t: Array, x: Array, window: float = FORCE_FILTER_S) -> Array:
    """Centred (zero-phase) moving average of a sampled signal over a time window.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times, s (irregular spacing is fine: the window is in time; out of order too).
    x : ndarray, shape (N,)
        Values (e.g. a normal force, N).
    window : float
        Width of the window, s: each output is the mean of the samples within +-window/2 of
        its time.

    Returns
    -------
    ndarray, shape (N,)
        Same unit as ``x``.
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    if t.shape != x.shape or t.ndim != 1:
        raise ValueError(f"moving_average: t and x must be 1-D of one length, got {t.shape} and {x.shape}")
    if not (np.isfinite(window) and window >= 0):
        raise ValueError(f"moving_average: window must be >= 0 s, got {window}")
    if len(t) == 0 or window == 0:
        return x.copy()
    if np.any(np.diff(t) < 0):
        order = np.argsort(t, kind="stable")
        out = np.empty_like(x)
        out[order] = moving_average(t[order], x[order], window)
        return out
    csum = np.concatenate([[0.0], np.cumsum(x)])
    lo = np.searchsorted(t, t - 0.5 * window, side="left")
    hi = np.searchsorted(t, t + 0.5 * window, side="right")
    return (csum[hi] - csum[lo]) / (hi - lo)


def contact_intervals(t: Array, mask: Array, min_gap: float = 0.05) -> Array:
    """The spans where ``mask`` holds, as (start, end) times, s, shape (K, 2); spans less than
    ``min_gap`` s apart are merged (a bounce does not split a pass)."""
    t = np.asarray(t, float)
    m = np.asarray(mask, bool)
    if len(t) == 0 or not m.any():
        return np.zeros((0, 2))
    edges = np.diff(np.concatenate([[0], m.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    spans = [[t[starts[0]], t[ends[0]]]]
    for a, b in zip(starts[1:], ends[1:]):
        if t[a] - spans[-1][1] < min_gap:
            spans[-1][1] = t[b]
        else:
            spans.append([t[a], t[b]])
    return np.array(spans, float)


def pass_window(s: Streams, contact_n: float = 3.0) -> tuple[float, float] | None:
    """Bag times (s) of the first and the last set-point received while grinding (the pass),
    or of the ground-truth poses without set-points; None if the tool never ground."""
    t = s.t_des if len(s.t_des) else s.t_pose
    if len(t) == 0:
        return None
    grinding = t[grinding_mask(t, s, contact_n)]
    if len(grinding) == 0:
        return None
    return float(grinding.min()), float(grinding.max())


def setpoint_path(s: Streams) -> tuple[Array, Array]:
    """The path the stepper streamed: positions (M, 3) and tool axes (M, 3) of the set-points
    that command a force (> 1 N: the pass, not the zero-force hover before it or the final 0 N
    set-points), in header-stamp order (receive order when the stamps were not read)."""
    if len(s.t_des) == 0 or len(s.q_des) != len(s.t_des) or len(s.t_des_wrench) == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    cmd = commanded_force(s, s.t_des)
    idx = np.flatnonzero(cmd > 1.0)
    key = s.t_des_stamp if len(s.t_des_stamp) == len(s.t_des) else s.t_des
    idx = idx[np.argsort(key[idx], kind="stable")]
    return s.p_des[idx], quat.rotate(s.q_des[idx], np.array([0.0, 0.0, 1.0])).reshape(-1, 3)


def pass_measures(s: Streams, contact_n: float = 3.0) -> dict[str, Any]:
    """Over the pass (:func:`pass_window`): the simulation's real-time factor from the recorded
    ``clock`` against its receive times, and the set-point stream's gaps by header stamp (what
    the stepper published, less what the recorder dropped) and by receive time."""
    window = pass_window(s, contact_n)
    if window is None:
        none = pm.stream_gaps(np.zeros(0))
        return {"window_s": None, "duration_s": 0.0, "real_time_factor": float("nan"),
                "setpoints_stamped": none, "setpoints_received": none}
    in_pass = (s.t_des >= window[0]) & (s.t_des <= window[1])
    stamped = s.t_des_stamp[in_pass] if len(s.t_des_stamp) == len(s.t_des) else np.zeros(0)
    if s.lockstep:  # the window in simulated time -> the clock's receive times
        log_window = np.interp(window, s.t_clock, s.t_clock_log)
        rtf = pm.window_real_time_factor(s.t_clock_log, s.sim_clock, *log_window)
    else:
        rtf = pm.window_real_time_factor(s.t_clock, s.sim_clock, *window)
    return {"window_s": list(window), "duration_s": window[1] - window[0],
            "real_time_factor": rtf,
            "setpoints_stamped": pm.stream_gaps(stamped), "setpoints_received": pm.stream_gaps(s.t_des[in_pass])}


def deviation_from_setpoints(s: Streams, contact: Array) -> dict[str, Array]:
    """:func:`pass_metrics.path_deviation` of the ground-truth tool points where ``contact``
    from the set-points' path (:func:`setpoint_path`), metres."""
    path, axes = setpoint_path(s)
    return pm.path_deviation(s.p[contact], path, axes)


def grind_metrics(bag: str | Path, part: str, contact_n: float = 3.0, settle_s: float = 0.5,
                  demonstration: tuple[Array, Array] | None = None) -> tuple[dict[str, Any], Streams]:
    """Metrics of one executed grind (see the module doc). Force tracking is reported after the
    first ``settle_s`` seconds of each pressing phase (``force_error_n``) and over all of it
    (``force_error_all_n``). With ``demonstration`` (:func:`read_demonstration`) the path in
    contact is also measured against it (``against_demonstration``)."""
    s = read_streams(bag)
    contact = grinding_mask(s.t_pose, s, contact_n)
    if part == "chamfer":
        pos_err, ori_err = _chamfer_errors(CHAMFER_PART, s.p[contact], s.q[contact])
    else:
        pos_err, ori_err = _freeform_errors(get_freeform_part(part), s.p[contact], s.q[contact])
    cmd = commanded_force(s, s.t_wrench)
    ferr = (s.fn - cmd)[grinding_mask(s.t_wrench, s, contact_n, settle_s)]
    ferr_all = (s.fn - cmd)[grinding_mask(s.t_wrench, s, contact_n)]

    stats = pm.stats
    passing = pass_measures(s, contact_n)
    dev = deviation_from_setpoints(s, contact)
    lateral = stats(dev["lateral"] * 1e3)
    ok, why = pm.representative(passing["real_time_factor"], lockstep=s.lockstep)
    against_demo = None
    if demonstration is not None:
        d_pos, d_ori = demonstration_errors(s.p[contact], s.q[contact], *demonstration)
        against_demo = {"position_error_mm": stats(d_pos), "orientation_error_deg": stats(d_ori)}
    out = {
        "bag": str(bag),
        "part": part,
        "contact_fraction": float(np.mean(contact)) if len(contact) else 0.0,
        "contact_s": float(np.sum(np.diff(s.t_pose)[contact[1:]])) if len(s.t_pose) > 1 else 0.0,
        #: simulated s below 1 N while pressing (after the touch-down's settle_s; issue 10: none)
        "contact_lost_s": contact_lost_s(s, contact_n, settle_s),
        "position_error_mm": stats(pos_err),
        "orientation_error_deg": stats(ori_err),
        "force_error_n": stats(ferr),
        "force_error_all_n": stats(ferr_all),
        "stepper": _rate_stats(s.t_des, 1000.0),
        "controller": _rate_stats(s.t_cmd, 125.0) if len(s.t_cmd) else None,
        "settle_clock": "simulation" if len(s.t_clock) >= 2 else "bag",
        "lockstep": s.lockstep,
        #: over the whole bag (hover and lift included); the pass's is real_time_factor_pass
        "real_time_factor": s.real_time_factor,
        "real_time_factor_pass": passing["real_time_factor"],
        "pass": passing,
        "representative": ok,
        "representative_reason": why,
        "path_deviation_mm": {
            "samples": int(len(dev["lateral"])),
            "distance": stats(dev["distance"] * 1e3),
            "lateral": lateral,
            "normal": stats(dev["normal"] * 1e3),
            "lateral_rms_target": pm.LATERAL_RMS_TARGET_MM,
            "lateral_rms_within_target": (bool(lateral["rms"] <= pm.LATERAL_RMS_TARGET_MM)
                                          if np.isfinite(lateral["rms"]) else None),
        },
        "against_demonstration": against_demo,
    }
    return out, s


def _cell(text: str) -> str:
    """Text safe inside a markdown table cell."""
    return " ".join(str(text).split()).replace("|", "\\|")


def _yes_no(ok: bool | None) -> str:
    return {True: "yes", False: "no", None: "unknown"}[ok]


def summary_table(results: list[tuple[str, dict[str, Any], Streams]], failed: dict[str, str] | None = None) -> list[str]:
    """The report's per-grind summary (markdown lines), failed grinds last with their reason."""
    target = pm.LATERAL_RMS_TARGET_MM
    lines = [f"| grind | RTF over the pass | missed periods (set-point gaps > {pm.GAP_LIMIT_S * 1e3:g} ms) | contact (s) | "
             "contact lost (s, fn < 1 N) | "
             f"force err RMS / max (N) | lateral dev RMS / max (mm), target RMS <= {target:g} | ori err max (deg) | "
             "representative |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, m, _ in results:
        fe, oe, lat = m["force_error_n"], m["orientation_error_deg"], m["path_deviation_mm"]["lateral"]
        within = m["path_deviation_mm"]["lateral_rms_within_target"]
        verdict = {True: "met", False: "NOT met", None: "n/a"}[within]
        missed = m["pass"]["setpoints_stamped"]
        lines.append(f"| {_cell(name)} | {m['real_time_factor_pass']:.3f} | "
                     f"{missed['gaps_over_limit'] if missed['n'] >= 2 else 'n/a'} | {m['contact_s']:.1f} | "
                     f"{m['contact_lost_s']:.3f} | "
                     f"{fe['rms']:.2f} / {fe['max']:.2f} | {lat['rms']:.3f} / {lat['max']:.3f} ({verdict}) | "
                     f"{oe['max']:.2f} | {_yes_no(m['representative'])} |")
    for name, reason in (failed or {}).items():
        lines.append(f"| {_cell(name)} | - | - | - | - | - | - | - | failed: {_cell(reason)} |")
    return lines


def removal_table(removal: dict[str, dict[str, Any]], out_dir: Path) -> list[str]:
    """Markdown lines: what each removal result (``geo-dmp removal``'s JSON by name) left, over
    the demonstrated area where it has one (``region``), else over the whole part; maps linked
    relative to ``out_dir``."""
    import os

    lines = ["| grind | source | over | paint removed | by paint thickness | putty worn through | deepest into the putty (mm) | map |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in removal.items():
        reg = r.get("region")
        if reg is not None:
            over, paint, worn, deep = (f"demonstrated area, {reg['area_cm2']:.0f} cm^2", reg["paint_removed_fraction"],
                                       reg["putty_worn_through_fraction"], reg["max_putty_depth_mm"])
            by = ", ".join(f"{mm} mm: {100 * v:.1f} %" for mm, v in reg["paint_removed_fraction_by_paint_mm"].items())
        else:
            over, paint, worn, deep = ("whole part", r["paint_removed_fraction"], r["layers"]["part"]["exposed_fraction"],
                                       r["max_putty_depth_mm"])
            by = ", ".join(f"{mm} mm: {100 * v['paint_removed_fraction_of_touched']:.1f} % of touched"
                           for mm, v in r["by_paint_mm"].items())
        after = os.path.relpath(Path(r.get("dir", ".")) / r.get("maps", {}).get("paint_after", "paint_after.png"), out_dir)
        lines.append(f"| {name} | {', '.join(r.get('sources', []))} | {over} | {100 * paint:.1f} % | {by} | "
                     f"{100 * worn:.2f} % | {deep:.2f} | [paint left]({after}) |")
    return lines


def grind_figure(path: Path, name: str, m: dict[str, Any], s: Streams) -> None:
    """One grind's figure (tool path, force, errors in contact, set-point periods) to ``path`` (PNG)."""
    from .plotting import pyplot

    plt = pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    ax.plot(s.p_des[:, 0], s.p_des[:, 1], lw=1, label="commanded")
    ax.plot(s.p[:, 0], s.p[:, 1], lw=1, label="executed (ground truth)")
    ax.set_aspect("equal")
    ax.set_title("tool path, top view (m)")
    ax.legend(fontsize=8)
    ax = axes[0, 1]
    for k, (a, b) in enumerate(contact_intervals(s.t_wrench, grinding_mask(s.t_wrench, s, 3.0))):
        ax.axvspan(a, b, color="tab:green", alpha=0.12, lw=0, label="grinding (fn > 3 N, commanded)" if k == 0 else None)
    smooth = moving_average(s.t_wrench, s.fn)
    ax.plot(s.t_wrench, s.fn, lw=0.3, color="tab:blue", alpha=0.3, label="measured, raw (1 kHz)")
    ax.plot(s.t_wrench, smooth, lw=1.0, color="tab:blue",
            label=f"measured, {FORCE_FILTER_S * 1e3:g} ms centred mean")
    ax.plot(s.t_des_wrench, s.fn_des, lw=1.2, color="tab:orange", label="commanded")
    top = max([1.0] + [float(np.max(v)) for v in (smooth, s.fn_des) if len(v)])
    ax.set_ylim(top=1.45 * top)  # room for the legend above the curves
    ax.set_xlabel("t (s)")
    ax.set_ylabel("N")
    ax.legend(fontsize=7, loc="upper left", ncol=2)
    ax.set_title("normal force")
    ax = axes[1, 0]
    contact = grinding_mask(s.t_pose, s, 3.0)
    if m["part"] == "chamfer":
        pe, oe = _chamfer_errors(CHAMFER_PART, s.p, s.q)
    else:
        pe, oe = _freeform_errors(get_freeform_part(m["part"]), s.p, s.q)
    ax.plot(s.t_pose[contact], pe[contact], ".", ms=1, label="position error (mm)")
    ax.plot(s.t_pose[contact], oe[contact], ".", ms=1, label="orientation error (deg)")
    lateral = deviation_from_setpoints(s, contact)["lateral"]
    if len(lateral):
        ax.plot(s.t_pose[contact], lateral * 1e3, ".", ms=1, label="lateral deviation from the set-points (mm)")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    ax.set_title("errors in contact: against the design model;\nlateral: against the set-points")
    ax = axes[1, 1]
    if len(s.t_des) > 2:
        ax.hist(np.diff(s.t_des) * 1e3, bins=80, log=True)
    ax.set_xlabel("set-point period (ms)")
    ax.set_title("stepper period histogram")
    fig.suptitle(name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


#: Processes that draw the report's figures at once (the main job writes its report with the cells
#: down: ~1.2 s a figure, most of it matplotlib's layout).
FIGURE_WORKERS = 2
_FIGURE_JOBS: list[tuple[Path, str, dict[str, Any], Streams]] = []


def _draw_job(index: int) -> None:
    grind_figure(*_FIGURE_JOBS[index])


def draw_figures(jobs: list[tuple[Path, str, dict[str, Any], Streams]]) -> None:
    """:func:`grind_figure` for each (path, name, metrics, streams), on up to
    :data:`FIGURE_WORKERS` forked processes (each inherits the streams: nothing is pickled but
    the index); in this process when one figure or one CPU, or when other threads run here (a
    lock one of them holds would stay locked in the forked children: a report written inside a
    test process that also spins ROS)."""
    import threading

    workers = min(len(jobs), FIGURE_WORKERS, os.cpu_count() or 1)
    if workers <= 1 or threading.active_count() > 1:
        for job in jobs:
            grind_figure(*job)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    _FIGURE_JOBS[:] = jobs
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("fork")) as pool:
            list(pool.map(_draw_job, range(len(jobs))))
    finally:
        _FIGURE_JOBS.clear()


def write_report(out_dir: str | Path, results: list[tuple[str, dict[str, Any], Streams]], extra: dict[str, Any] | None = None,
                 failed: dict[str, str] | None = None, removal: dict[str, dict[str, Any]] | None = None,
                 chamfer_quality: str | None = None, videos: dict[str, Path] | None = None) -> Path:
    """Markdown + JSON + PNGs for a list of (name, metrics, streams); ``failed`` maps the grinds
    that did not complete (no bag to measure) to the reason, listed in the markdown and JSON;
    ``removal`` maps names to ``geo-dmp removal`` results (paint removed, putty worn);
    ``chamfer_quality`` is the markdown of ``geo-dmp chamfer-quality``, included as it is;
    ``videos`` maps names to MP4 files (``geo-dmp video``), linked relative to the report."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    failed = dict(failed or {})
    md = "# Executed grinds in the simulated cell\n\n## Summary\n\n" + "\n".join(summary_table(results, failed)) + "\n\n"
    md += (f"RTF: simulated seconds per wall second over the pass (the recorded `clock` against the times the "
           f"recorder received it, from the first to the last set-point received while grinding); a grind "
           f"below {pm.MIN_REPRESENTATIVE_RTF:.2f} is not representative. Missed periods: gaps longer than "
           f"{pm.GAP_LIMIT_S * 1e3:g} ms between the header stamps of `grind/desired_pose` over the pass (what the "
           "stepper published, less what the recorder dropped). Lateral deviation: the ground-truth tool point "
           "(`sim/tool_pose`) in contact against the polyline of the set-points, across the path "
           "(perpendicular to the path tangent and to the tool axis).\n")
    flagged = [(n, m["representative_reason"]) for n, m, _ in results if m["representative"] is not True]
    if flagged:
        md += "\n" + "\n".join(f"- **{n}**: {why}" for n, why in flagged) + "\n"
    if failed:
        md += "\n## Failed grinds (no execution bag measured)\n\n" + "\n".join(
            f"- **{n}**: {' '.join(str(r).split())}" for n, r in failed.items()) + "\n"
    if results:
        lines = ["| grind | contact (s) | pos err max / RMS (mm) | ori err max / RMS (deg) | force err RMS / max (N) | set-points in the bag (Hz, p99 dev us, max gap ms) | sim real-time factor (whole bag) |",
                 "|---|---|---|---|---|---|---|"]
        for name, m, _ in results:
            pe, oe, fe, st = m["position_error_mm"], m["orientation_error_deg"], m["force_error_n"], m["stepper"]
            lines.append(f"| {name} | {m['contact_s']:.1f} | {pe['max']:.2f} / {pe['rms']:.2f} | {oe['max']:.2f} / {oe['rms']:.2f} | "
                         f"{fe['rms']:.2f} / {fe['max']:.2f} | {st['mean_hz']:.1f}, {st['p99_dev_us']:.0f}, {st['max_gap_ms']:.1f} | "
                         f"{m.get('real_time_factor', float('nan')):.2f} |")
        md += ("\n## Against the design model\n\n" + "\n".join(lines) + "\n\n"
               "Set-point rates are as the recorder received them over the whole bag (best effort: a loaded machine "
               "drops some); the stepper's own rate is on its ~/status and in `geo-dmp bench nodes`. Force errors leave "
               "out the first 0.5 s of each pressing phase, counted in simulated time (the recorded `clock`); the "
               "real-time factor here is simulated seconds per wall second over the whole bag.\n")
        lines = ["| grind | pass (s) | RTF pass / whole bag | set-points by stamp: n, gaps > 1.5 ms, missing periods, max gap (ms), mean (Hz) | as received: gaps > 1.5 ms, max gap (ms), mean (Hz) |",
                 "|---|---|---|---|---|"]
        for name, m, _ in results:
            ps, st, rc = m["pass"], m["pass"]["setpoints_stamped"], m["pass"]["setpoints_received"]
            lines.append(f"| {name} | {ps['duration_s']:.2f} | {ps['real_time_factor']:.3f} / {m['real_time_factor']:.3f} | "
                         f"{st['n']}, {st['gaps_over_limit']}, {st['missing_periods']}, {st['max_gap_ms']:.1f}, {st['mean_hz']:.1f} | "
                         f"{rc['gaps_over_limit']}, {rc['max_gap_ms']:.1f}, {rc['mean_hz']:.1f} |")
        md += "\n## Over the pass: real-time factor and set-point stream\n\n" + "\n".join(lines) + "\n"
        lines = ["| grind | samples in contact | distance RMS / max (mm) | lateral RMS / max / mean (mm) | along the tool axis RMS / max / mean (mm) |",
                 "|---|---|---|---|---|"]
        for name, m, _ in results:
            d = m["path_deviation_mm"]
            di, la, no = d["distance"], d["lateral"], d["normal"]
            lines.append(f"| {name} | {d['samples']} | {di['rms']:.3f} / {di['max']:.3f} | "
                         f"{la['rms']:.3f} / {la['max']:.3f} / {la['mean']:+.3f} | {no['rms']:.3f} / {no['max']:.3f} / {no['mean']:+.3f} |")
        md += ("\n## Executed tool point against the set-points' path, in contact\n\n" + "\n".join(lines) + "\n\n"
               "The set-points' path is the polyline of the `grind/desired_pose` set-points that command a force, "
               "in stamp order (the stepper's DMP reproduces the planned reference to within ~0.05 mm). Lateral is "
               "positive to the right of the feed seen from behind the tool; along the tool axis, positive is into "
               f"the part. Target (issue 10): lateral RMS <= {pm.LATERAL_RMS_TARGET_MM:g} mm.\n")
        against = [(n, m["against_demonstration"]) for n, m, _ in results if m.get("against_demonstration")]
        if against:
            lines = ["| grind | ori err max / RMS (deg) | pos err max / RMS (mm) |", "|---|---|---|"]
            for name, d in against:
                oe, pe = d["orientation_error_deg"], d["position_error_mm"]
                lines.append(f"| {name} | {oe['max']:.2f} / {oe['rms']:.2f} | {pe['max']:.2f} / {pe['rms']:.2f} |")
            md += ("\n## Against the demonstration, in contact (the paper's measure, its Fig. 9)\n\n" + "\n".join(lines)
                   + "\n\nEach executed tool pose (ground truth) against the demonstrated one at equal progress: the "
                   "nearest point of the demonstration the skill learned from (its ground truth, where the craftsman "
                   "pressed). Against the design model (above) the craftsman's own lean, which every method "
                   "reproduces, is in the error too.\n")
    if removal:
        md += ("\n## What the grinds removed (Preston's law over the coating: docs/removal.md)\n\n"
               + "\n".join(removal_table(removal, out)) + "\n")
    if chamfer_quality:
        # Its own headings one level down.
        md += "\n" + "\n".join("#" + line if line.startswith("#") else line for line in chamfer_quality.splitlines()) + "\n"
    if videos:
        md += ("\n## Videos of the grinds (`geo-dmp video`, from each bag's ground truth)\n\n"
               + "\n".join(f"- [{n}]({os.path.relpath(v, out)})" for n, v in videos.items()) + "\n")
    if extra:
        md += "\n" + "\n".join(f"- {k}: {v}" for k, v in extra.items()) + "\n"
    (out / "report.md").write_text(md)
    (out / "report.json").write_text(json.dumps({"grinds": {n: m for n, m, _ in results}, "failed": failed,
                                                 "removal": {n: {k: v for k, v in r.items() if k != "inputs"}
                                                             for n, r in (removal or {}).items()},
                                                 **(extra or {})}, indent=2, default=float))
    draw_figures([(out / f"{name}.png", name, m, st) for name, m, st in results])
    return out / "report.md"
