"""The chamfer experiment (the paper's Figs. 8-9, and beyond them).

A craftsman-like demonstration of the C-shaped part's chamfer edge
(:func:`geo_dmp_ros.core.craftsman.chamfer_demonstration`: 3/4 of a circle, the tool pressing
along the chamfer normal, i.e. tilted 45 degrees toward the edge, so it turns 270 degrees about
the vertical for a 90-degree net rotation), with human-like non-uniform speed, rests at both
ends, a slow lean variation, a force profile, and sensor noise at 1 kHz. Each
method reproduces it under several scenarios; errors are measured against the *noise-free*
demonstration at equal progress (the nearest point of the noise-free path), and as distance to
that path.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ..core import quaternion as quat
from ..core.craftsman import chamfer_demonstration
from ..core.demonstration import Demonstration
from ..core.parts import CHAMFER_PART
from ..core.rollout import closed_loop
from ..core.skill import fit_skill

Array = NDArray[np.float64]

METHODS_IN_HOUSE = ("geo", "quat", "riemannian", "classical")
PEER = "movement_primitives"


@dataclass(frozen=True)
class PathErrors:
    """Errors of set-points against a noise-free path, at equal progress.

    Attributes
    ----------
    position_mm : ndarray, shape (K,)
        Distance of each set-point to the path, mm.
    orientation_deg : ndarray, shape (K,)
        Angle between each set-point's orientation and the path's at its nearest point, deg.
    force_n : ndarray, shape (K,)
        Force error at the nearest point, N.
    progress : ndarray, shape (K,)
        Nearest point's fraction of the path's arc length.
    """

    position_mm: Array
    orientation_deg: Array
    force_n: Array
    progress: Array

    def summary(self) -> dict[str, float]:
        return {
            "pos_max_mm": float(np.max(self.position_mm)),
            "pos_rms_mm": float(np.sqrt(np.mean(self.position_mm**2))),
            "ori_max_deg": float(np.max(self.orientation_deg)),
            "ori_rms_deg": float(np.sqrt(np.mean(self.orientation_deg**2))),
            "force_rms_n": float(np.sqrt(np.mean(self.force_n**2))),
            "force_max_n": float(np.max(np.abs(self.force_n))),
        }


def path_errors(clean: Demonstration, p: Array, q: Array, fn: Array) -> PathErrors:
    """Errors of (p, q, fn) samples against the noise-free demonstration (see :class:`PathErrors`)."""
    moving = np.concatenate([[True], np.linalg.norm(np.diff(clean.p, axis=0), axis=1) > 1e-9])
    cp, cq, cf = clean.p[moving], clean.q[moving], clean.fn[moving]
    # Densify so the nearest sample is the nearest point to well below 0.01 mm.
    k = 8
    u = np.linspace(0, len(cp) - 1, (len(cp) - 1) * k + 1)
    dense = np.column_stack([np.interp(u, np.arange(len(cp)), cp[:, i]) for i in range(3)])
    tree = cKDTree(dense)
    dist, idx = tree.query(p)
    src = np.clip(np.rint(idx / k).astype(int), 0, len(cp) - 1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cp, axis=0), axis=1))])
    return PathErrors(dist * 1e3, quat.angle_error_deg(cq[src], q), fn - cf[src], s[src] / s[-1])


def smooth_in_time(demo: Demonstration, window_s: float = 0.1) -> Demonstration:
    """The time-domain Savitzky-Golay smoothing every in-house method applies first; the peer
    gets the same, so that it is compared on its DMP, not on its (absent) pre-filter."""
    from ..core.resample import savgol, smooth_quaternions

    win = max(5, int(round(window_s / float(np.median(np.diff(demo.t))))) | 1)
    return Demonstration(demo.t, savgol(demo.p, win), smooth_quaternions(demo.q, win), savgol(demo.fn, win))


class _PeerSkill:
    """movement_primitives' CartesianDMP (time-based, Quat-DMP orientation) driven open loop,
    fed the measured pose as its current state like the in-house baselines."""

    def __init__(self, demo: Demonstration, n_basis: int = 50, rate_hz: float = 200.0) -> None:
        from movement_primitives.dmp import CartesianDMP

        from ..core.resample import resample_uniform_time

        d = resample_uniform_time(demo, rate_hz)
        self.t = d.t - d.t[0]
        self.dt_fit = 1.0 / rate_hz
        y = np.column_stack([d.p, d.q])
        self.dmp = CartesianDMP(execution_time=float(self.t[-1]), dt=self.dt_fit, n_weights_per_dim=n_basis)
        self.dmp.imitate(self.t, y)
        self.duration = float(self.t[-1])
        self.force = (self.t, d.fn)

    def reproduce(self, dt: float = 0.001, speed: float = 1.0, hold: tuple[float, float] | None = None,
                  goal: Array | None = None) -> tuple[Array, Array, Array, Array]:
        """Closed-loop rollout at period dt; returns t, p, q, fn of the set-points."""
        dmp = self.dmp
        dmp.execution_time_ = self.duration / speed
        dmp.dt_ = dt
        if goal is not None:
            dmp.configure(goal_y=goal)
        dmp.reset()
        y = dmp.start_y.copy()
        yd = np.zeros(6)
        n = int(round(self.duration / speed / dt))
        ts, ys = [0.0], [y.copy()]
        held_y = None
        for i in range(n):
            t = i * dt
            if hold is not None and hold[0] <= t < hold[0] + hold[1]:
                held_y = ys[-1].copy() if held_y is None else held_y
                y_meas, yd_meas = held_y, np.zeros(6)
            else:
                held_y = None
                y_meas, yd_meas = y, yd
            y, yd = dmp.step(y_meas, yd_meas)
            ts.append((i + 1) * dt)
            ys.append(y.copy())
        yy = np.array(ys)
        tt = np.array(ts)
        fn = np.interp(tt * speed, self.force[0], self.force[1])
        return tt, yy[:, :3], quat.make_continuous(yy[:, 3:] / np.linalg.norm(yy[:, 3:], axis=1, keepdims=True)), fn


def scenarios(clean: Demonstration) -> dict[str, dict[str, object]]:
    """The scenarios: nominal, speed x0.5 and x2, a hold mid-pass, a changed goal."""
    t_mid = 0.5 * clean.duration
    # The part's end sits 3 mm further out and the tool must finish 3 degrees steeper: the
    # reproduction should move by about that much, not more.
    outward = np.array([np.cos(CHAMFER_PART.phi_end()), np.sin(CHAMFER_PART.phi_end()), 0.0])
    goal_q = quat.multiply(quat.from_axis_angle(CHAMFER_PART.tangent(CHAMFER_PART.phi_end()), np.deg2rad(3.0)), clean.q[-1])
    return {
        "nominal": {},
        "speed_x0.5": {"speed": 0.5},
        "speed_x2": {"speed": 2.0},
        "hold": {"hold": (t_mid, 1.5)},
        "new_goal": {"goal_p": clean.p[-1] + 0.003 * outward, "goal_q": goal_q},
    }


def run_chamfer(out_dir: str | Path, quick: bool = False, with_peer: bool = True, plots: bool = True) -> dict[str, object]:
    """Run the whole experiment; write results.json, results.md and PNG plots into ``out_dir``.

    Parameters
    ----------
    quick : bool
        Fewer scenarios (nominal and hold) for tests.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    noisy, clean = chamfer_demonstration()
    sc = scenarios(clean)
    if quick:
        sc = {k: sc[k] for k in ("nominal", "hold")}
    results: dict[str, dict[str, dict[str, float]]] = {}
    traces: dict[tuple[str, str], tuple[Array, PathErrors]] = {}
    methods = list(METHODS_IN_HOUSE) + ([PEER] if with_peer else [])
    for method in methods:
        t0 = time.perf_counter()
        skill = _PeerSkill(smooth_in_time(noisy)) if method == PEER else fit_skill(noisy, method)
        fit_s = time.perf_counter() - t0
        for name, kw in sc.items():
            if method == PEER:
                goal = None
                if "goal_p" in kw:
                    goal = np.concatenate([np.asarray(kw["goal_p"]), np.asarray(kw["goal_q"])])
                t, p, q, fn = skill.reproduce(speed=float(kw.get("speed", 1.0)), hold=kw.get("hold"), goal=goal)  # type: ignore[arg-type]
            else:
                ro = closed_loop(skill, speed=float(kw.get("speed", 1.0)), hold=kw.get("hold"),  # type: ignore[arg-type]
                                 goal_p=kw.get("goal_p"), goal_q=kw.get("goal_q"))
                t, p, q, fn = ro.setpoints.t, ro.setpoints.p, ro.setpoints.q, ro.setpoints.fn
            err = path_errors(clean, p, q, fn)
            summ = err.summary()
            goal_p = np.asarray(kw.get("goal_p", clean.p[-1]))
            goal_q = np.asarray(kw.get("goal_q", clean.q[-1]))
            summ["goal_err_mm"] = float(np.linalg.norm(p[-1] - goal_p) * 1e3)
            summ["goal_err_deg"] = float(quat.angle_error_deg(goal_q, q[-1]))
            summ["fit_s"] = fit_s
            summ["duration_s"] = float(t[-1])
            results.setdefault(method, {})[name] = summ
            traces[(method, name)] = (t, err)
    ratios = {
        "geo_over_quat_ori_max": results["geo"]["nominal"]["ori_max_deg"] / results["quat"]["nominal"]["ori_max_deg"],
        "geo_over_riemannian_ori_max": results["geo"]["nominal"]["ori_max_deg"] / results["riemannian"]["nominal"]["ori_max_deg"],
    }
    payload = {"results": results, "ratios": ratios, "demo": {
        "samples": len(noisy), "duration_s": noisy.duration, "arc_m": clean.path_length(),
        "geodesic_deg": float(np.degrees(clean.geodesic_length())),
        "net_rotation_deg": float(quat.angle_error_deg(clean.q[0], clean.q[-1]))}}
    (out / "results.json").write_text(json.dumps(payload, indent=2))
    (out / "results.md").write_text(results_markdown(payload))
    if plots:
        _plots(out, traces, list(sc), methods)
    return payload


def results_markdown(payload: dict[str, object]) -> str:
    """The results as a markdown table, one row per method and scenario."""
    res = payload["results"]  # type: ignore[index]
    lines = [
        "| method | scenario | ori max (deg) | ori RMS (deg) | pos max (mm) | pos RMS (mm) | force RMS (N) | goal (mm / deg) | duration (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for method, by in res.items():  # type: ignore[union-attr]
        for name, s in by.items():
            lines.append(
                f"| {method} | {name} | {s['ori_max_deg']:.2f} | {s['ori_rms_deg']:.2f} | {s['pos_max_mm']:.2f} | "
                f"{s['pos_rms_mm']:.2f} | {s['force_rms_n']:.2f} | {s['goal_err_mm']:.2f} / {s['goal_err_deg']:.2f} | "
                f"{s['duration_s']:.1f} |"
            )
    r = payload["ratios"]  # type: ignore[index]
    lines.append("")
    lines.append(
        f"Nominal max orientation error, geo / quat = {r['geo_over_quat_ori_max']:.2f}; "  # type: ignore[index]
        f"geo / riemannian = {r['geo_over_riemannian_ori_max']:.2f}."  # type: ignore[index]
    )
    return "\n".join(lines) + "\n"


def _plots(out: Path, traces: dict[tuple[str, str], tuple[Array, PathErrors]], names: list[str], methods: list[str]) -> None:
    from .plotting import pyplot

    plt = pyplot()

    for name in names:
        fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
        for method in methods:
            if (method, name) not in traces:
                continue
            _, err = traces[(method, name)]
            axes[0].plot(err.progress, err.orientation_deg, label=method, lw=1)
            axes[1].plot(err.progress, err.position_mm, label=method, lw=1)
            axes[2].plot(err.progress, err.force_n, label=method, lw=1)
        axes[0].set_ylabel("orientation error (deg)")
        axes[1].set_ylabel("distance to path (mm)")
        axes[2].set_ylabel("force error (N)")
        axes[2].set_xlabel("progress along the noise-free path")
        axes[0].set_yscale("symlog", linthresh=0.1)
        axes[1].set_yscale("symlog", linthresh=0.1)
        axes[0].legend(fontsize=8)
        axes[0].set_title(f"chamfer, {name}: errors at equal progress")
        fig.tight_layout()
        fig.savefig(out / f"errors_{name}.png", dpi=110)
        plt.close(fig)
    if any(n == "hold" for n in names):
        fig, ax = plt.subplots(figsize=(8, 4))
        for method in methods:
            if (method, "hold") in traces:
                t, err = traces[(method, "hold")]
                ax.plot(t, err.position_mm, label=method, lw=1)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("set-point distance to path (mm)")
        ax.set_title("set-points around the hold")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "hold_setpoints.png", dpi=110)
        plt.close(fig)
