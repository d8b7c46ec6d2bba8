"""The chamfer's quality (issue 11, item 4): the chamfer angle and width that executed pen grinds
cut into the C-shaped plate's sharp edge, from their bags' ground truth, for the Geo-DMP and
the Quat-DMP grinds; ``chamfer_quality.json``, ``chamfer_quality.md`` and ``chamfer_box.png``
(like the paper's Fig. 12(b)).

The section model is :mod:`geo_dmp_ros.core.chamfer_section` (docs/chamfer_quality.md); the
tool samples are an execution bag's ``sim/tool_pose`` and ``ft_sensor/wrench``, read by
:func:`geo_dmp_ros.experiments.removal.read_ground_truth`.

Target (the cell's): the Geo grind's chamfer angle within :data:`ANGLE_TOL_DEG` of the design
at every station, and the interquartile range of its width at most :data:`IQR_RATIO` of the
Quat grind's.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..core.chamfer_section import (DEFAULT_END_MARGIN_DEG, DEFAULT_STATIONS, DEFAULT_WINDOW, PEN_BURR, BurrCutter,
                                    ChamferFit, cut_sections, design_width, fit_chamfer, station_angles)
from ..core.parts import CHAMFER_PART, ChamferPart
from ..core.removal import DEFAULT_CONTACT_N
from .removal import ToolSamples, read_ground_truth

Array = NDArray[np.float64]

#: The design chamfer angle, degrees.
DESIGN_ANGLE_DEG = 45.0
#: Target: the Geo grind's angle within this of the design at every station, degrees.
ANGLE_TOL_DEG = 2.0
#: Target: the Geo grind's width IQR at most this times the Quat grind's.
IQR_RATIO = 0.5
#: Fewest stations a grind must cut (the paper scanned ten).
MIN_STATIONS = 10
#: Files written.
JSON_FILE, MD_FILE, PNG_FILE = "chamfer_quality.json", "chamfer_quality.md", "chamfer_box.png"
#: A grind's contact samples must lie this close to the chamfer's centre line, m.
MAX_EDGE_DISTANCE = 0.01


def _stats(x: Array) -> dict[str, float]:
    q25, med, q75 = np.percentile(x, [25, 50, 75])
    return {"median": float(med), "q25": float(q25), "q75": float(q75), "iqr": float(q75 - q25),
            "min": float(np.min(x)), "max": float(np.max(x)), "mean": float(np.mean(x)), "std": float(np.std(x))}


def _check_on_chamfer(samples: ToolSamples, part: ChamferPart, contact_n: float) -> None:
    contact = samples.fn >= contact_n
    if not np.any(contact):
        peak = float(np.max(samples.fn)) if len(samples.fn) else float("nan")
        raise ValueError(f"{samples.name}: no contact: the tool never pressed with {contact_n:g} N or more "
                         f"(largest normal force {peak:.2f} N)")
    p = samples.p[contact]
    rho = np.hypot(p[:, 0] - part.center[0], p[:, 1] - part.center[1])
    dist = np.hypot(rho - part.radius, p[:, 2] - part.z_edge)
    if np.median(dist) > MAX_EDGE_DISTANCE:
        raise ValueError(f"{samples.name}: not a chamfer grind: the tool pressed {1e3 * float(np.median(dist)):.0f} mm "
                         f"(median) from the C's chamfer edge")


def measure_grind(samples: ToolSamples, part: ChamferPart = CHAMFER_PART, n_stations: int = DEFAULT_STATIONS,
                  cutter: BurrCutter = PEN_BURR, contact_n: float = DEFAULT_CONTACT_N,
                  window: float = DEFAULT_WINDOW, end_margin_deg: float = DEFAULT_END_MARGIN_DEG
                  ) -> tuple[list[ChamferFit | None], Array]:
    """The chamfer fitted at every station of one grind.

    Returns
    -------
    fits : list of ChamferFit or None
        One per station (None where the grind did not cut a chamfer there).
    phis : ndarray, shape (n_stations,)
        Station angles, rad.

    Raises
    ------
    ValueError
        If the grind never presses or not on the chamfer edge.
    """
    _check_on_chamfer(samples, part, contact_n)
    phis = station_angles(part, n_stations, end_margin_deg)
    sections = cut_sections(samples.p, samples.axis, samples.fn, phis, part, cutter, contact_n, window)
    return [fit_chamfer(s) for s in sections], phis


def method_summary(name: str, source: str, fits: Sequence[ChamferFit | None], phis: Array) -> dict[str, Any]:
    """The JSON block of one grind: per-station angle and width, and their statistics.

    Raises
    ------
    ValueError
        If fewer than :data:`MIN_STATIONS` stations were cut.
    """
    stations = []
    for phi, f in zip(phis, fits):
        row: dict[str, Any] = {"phi_deg": float(np.rad2deg(phi)), "cut": f is not None}
        if f is not None:
            row.update(angle_deg=f.angle_deg, width_mm=1e3 * f.width, depth_mm=1e3 * f.depth,
                       fit_rms_um=1e6 * f.rms, cutter_samples=f.cutters, force_n=f.force)
        stations.append(row)
    good = [f for f in fits if f is not None]
    if len(good) < min(MIN_STATIONS, len(phis)):
        missing = ", ".join(f"{np.rad2deg(p):.0f}" for p, f in zip(phis, fits) if f is None)
        raise ValueError(f"{source}: only {len(good)} of {len(phis)} stations were cut (none at phi {missing} deg); "
                         f"need {min(MIN_STATIONS, len(phis))}")
    angle = np.array([f.angle_deg for f in good])
    width = 1e3 * np.array([f.width for f in good])
    return {"name": name, "source": source, "stations_cut": len(good), "stations": stations,
            "angle_deg": _stats(angle), "width_mm": _stats(width),
            "angle_error_max_deg": float(np.max(np.abs(angle - DESIGN_ANGLE_DEG)))}


def evaluate_target(methods: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The cell's target on the ``geo`` and ``quat`` blocks."""
    geo, qu = methods["geo"], methods["quat"]
    err = geo["angle_error_max_deg"]
    med_err = abs(geo["angle_deg"]["median"] - DESIGN_ANGLE_DEG)
    ratio = geo["width_mm"]["iqr"] / qu["width_mm"]["iqr"] if qu["width_mm"]["iqr"] > 0 else float("inf")
    angle_ok, iqr_ok = bool(err <= ANGLE_TOL_DEG), bool(ratio <= IQR_RATIO)
    return {"angle_tol_deg": ANGLE_TOL_DEG, "geo_angle_error_max_deg": err, "geo_angle_median_error_deg": med_err,
            "geo_angle_within_tol": angle_ok, "geo_angle_median_within_tol": bool(med_err <= ANGLE_TOL_DEG),
            "iqr_ratio_max": IQR_RATIO, "width_iqr_ratio_geo_over_quat": float(ratio), "width_iqr_ok": iqr_ok,
            "met": angle_ok and iqr_ok}


def write_box_plot(path: Path, methods: dict[str, dict[str, Any]], design_w_mm: float) -> None:
    """Box plots of the chamfer width and angle per method (the paper's Fig. 12(b)), stations as dots."""
    from .plotting import pyplot

    plt = pyplot()

    names = list(methods)
    colors = {"quat": "tab:blue", "geo": "tab:red"}
    fig, axes = plt.subplots(1, 2, figsize=(8.0, 4.0))
    for ax, key, label, design in ((axes[0], "width_mm", "chamfer width (mm)", design_w_mm),
                                   (axes[1], "angle_deg", "chamfer angle (deg)", DESIGN_ANGLE_DEG)):
        data = [[s[key] for s in methods[n]["stations"] if s["cut"]] for n in names]
        bp = ax.boxplot(data, patch_artist=True, widths=0.5, showfliers=False)  # stations are dots
        ax.set_xticks(range(1, len(names) + 1), [f"{n.capitalize()}-DMP" for n in names])
        for patch, n in zip(bp["boxes"], names):
            patch.set_facecolor(colors.get(n, "tab:gray"))
            patch.set_alpha(0.35)
        rng = np.random.default_rng(0)
        for i, (vals, n) in enumerate(zip(data, names)):
            ax.plot(i + 1 + rng.uniform(-0.12, 0.12, len(vals)), vals, "o", ms=3.5, color=colors.get(n, "k"))
        ax.axhline(design, color="k", ls="--", lw=0.8, label="design")
        ax.set_ylabel(label)
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    fig.suptitle("Chamfer cut into the sharp edge (pen removal model), per station")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _md(result: dict[str, Any]) -> str:
    m = result["model"]
    lines = ["# The chamfer's quality", "",
             f"Pen removal model ({m['cutter']}); {m['stations']} stations over phi "
             f"{m['phi_first_deg']:.0f}-{m['phi_last_deg']:.0f} deg; design {DESIGN_ANGLE_DEG:g} deg, "
             f"{m['design_width_mm']:.2f} mm.", "",
             "| method | stations cut | angle median (deg) | angle IQR | angle min-max | max angle error | "
             "width median (mm) | width IQR (mm) | width min-max (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, b in result["methods"].items():
        a, w = b["angle_deg"], b["width_mm"]
        lines.append(f"| {name} | {b['stations_cut']} | {a['median']:.2f} | {a['iqr']:.2f} | {a['min']:.2f}-{a['max']:.2f} | "
                     f"{b['angle_error_max_deg']:.2f} | {w['median']:.3f} | {w['iqr']:.3f} | {w['min']:.3f}-{w['max']:.3f} |")
    t = result.get("target")
    if t is not None:
        lines += ["", f"Target: Geo's angle within +-{t['angle_tol_deg']:g} deg of {DESIGN_ANGLE_DEG:g} at every station: "
              f"{'met' if t['geo_angle_within_tol'] else 'NOT met'} (max error {t['geo_angle_error_max_deg']:.2f} deg); "
              f"Geo's width IQR <= {t['iqr_ratio_max']:g} x Quat's: {'met' if t['width_iqr_ok'] else 'NOT met'} "
              f"(ratio {t['width_iqr_ratio_geo_over_quat']:.2f})."]
    lines += ["", "| phi (deg) | " + " | ".join(f"{n} angle (deg) | {n} width (mm)" for n in result["methods"]) + " |",
              "|---|" + "---|---|" * len(result["methods"])]
    per = [b["stations"] for b in result["methods"].values()]
    for k in range(len(per[0])):
        cells = []
        for st in per:
            s = st[k]
            cells += [f"{s['angle_deg']:.2f}", f"{s['width_mm']:.3f}"] if s["cut"] else ["-", "-"]
        lines.append(f"| {per[0][k]['phi_deg']:.1f} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def chamfer_quality_report(samples: dict[str, ToolSamples], out_dir: str | Path, part: ChamferPart = CHAMFER_PART,
                           n_stations: int = DEFAULT_STATIONS, cutter: BurrCutter = PEN_BURR,
                           contact_n: float = DEFAULT_CONTACT_N, window: float = DEFAULT_WINDOW) -> dict[str, Any]:
    """Measure every grind (``{"geo": samples, "quat": samples}``), write the JSON, the table and
    the box plot to ``out_dir``; returns the JSON's content.

    Raises
    ------
    ValueError
        If a grind never presses, is not on the chamfer, or cuts fewer than the needed stations.
    """
    methods: dict[str, dict[str, Any]] = {}
    if not samples:
        raise ValueError("no grinds to measure")
    for name, s in samples.items():
        fits, phis = measure_grind(s, part, n_stations, cutter, contact_n, window)
        methods[name] = method_summary(name, s.name, fits, phis)
    result: dict[str, Any] = {
        "model": {"cutter": f"ball-nosed cone, nose radius {cutter.nose_radius * 1e3:g} mm, half-angle "
                            f"{cutter.half_angle_deg:g} deg, flank +-{cutter.flank_half_length * 1e3:g} mm",
                  "nose_radius_mm": cutter.nose_radius * 1e3, "half_angle_deg": cutter.half_angle_deg,
                  "flank_half_length_mm": cutter.flank_half_length * 1e3, "stock": "sharp edge",
                  "depth": "executed TCP (geometric envelope)", "contact_n": contact_n, "window_mm": window * 1e3,
                  "stations": int(len(phis)), "phi_first_deg": float(np.rad2deg(phis[0])),
                  "phi_last_deg": float(np.rad2deg(phis[-1])), "design_angle_deg": DESIGN_ANGLE_DEG,
                  "design_width_mm": design_width(part) * 1e3},
        "methods": methods,
    }
    if "geo" in methods and "quat" in methods:
        result["target"] = evaluate_target(methods)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / MD_FILE).write_text(_md(result))
    write_box_plot(out / PNG_FILE, methods, design_width(part) * 1e3)
    result["files"] = {"json": JSON_FILE, "md": MD_FILE, "png": PNG_FILE}
    (out / JSON_FILE).write_text(json.dumps(result, indent=2))
    return result


def read_grinds(bags: dict[str, str | Path]) -> dict[str, ToolSamples]:
    """The ground truth of every bag (:func:`~geo_dmp_ros.experiments.removal.read_ground_truth`)."""
    return {name: read_ground_truth(bag) for name, bag in bags.items()}


__all__ = ["ANGLE_TOL_DEG", "DESIGN_ANGLE_DEG", "IQR_RATIO", "JSON_FILE", "MD_FILE", "MIN_STATIONS", "PNG_FILE",
           "chamfer_quality_report", "evaluate_target", "measure_grind", "method_summary", "read_grinds",
           "write_box_plot"]
