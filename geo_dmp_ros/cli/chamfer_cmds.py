"""``geo-dmp chamfer-quality``: the chamfer angle and width executed pen grinds cut into the C's
sharp edge, Geo-DMP against Quat-DMP, from their bags' ground truth (docs/chamfer_quality.md)::

    geo-dmp chamfer-quality --geo grinds/geo --quat grinds/quat --out chamfer_quality
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    from ..core.chamfer_section import DEFAULT_STATIONS, DEFAULT_WINDOW
    from ..core.removal import DEFAULT_CONTACT_N

    p.add_argument("--geo", required=True, metavar="BAG", help="execution bag (folder or .mcap) of the Geo-DMP chamfer grind")
    p.add_argument("--quat", required=True, metavar="BAG", help="execution bag of the Quat-DMP chamfer grind")
    p.add_argument("--out", required=True, help="output folder (chamfer_quality.json, chamfer_quality.md, chamfer_box.png)")
    p.add_argument("--stations", type=int, default=DEFAULT_STATIONS,
                   help=f"stations along the C, evenly over the pass (default {DEFAULT_STATIONS}, at least 10)")
    p.add_argument("--window", type=float, default=DEFAULT_WINDOW * 1e3,
                   help=f"tool samples within this arc distance of a station cut it, mm (default {DEFAULT_WINDOW * 1e3:g})")
    p.add_argument("--contact-n", type=float, default=DEFAULT_CONTACT_N,
                   help=f"samples pressing with less do not cut, N (default {DEFAULT_CONTACT_N:g})")


def _run(args: argparse.Namespace) -> int:
    from ..experiments import chamfer_quality as cq

    if args.stations < cq.MIN_STATIONS:
        raise CliError(f"--stations must be >= {cq.MIN_STATIONS}, got {args.stations}")
    if not (np.isfinite(args.contact_n) and args.contact_n > 0):
        raise CliError(f"--contact-n must be > 0 N, got {args.contact_n}")
    if not (np.isfinite(args.window) and 0 < args.window <= 3.0):
        raise CliError(f"--window must be in (0, 3] mm, got {args.window}")
    t_start = time.perf_counter()
    samples = cq.read_grinds({"geo": args.geo, "quat": args.quat})
    result = cq.chamfer_quality_report(samples, args.out, n_stations=args.stations, contact_n=args.contact_n,
                                       window=args.window * 1e-3)
    elapsed = time.perf_counter() - t_start
    m = result["model"]
    print(f"{m['cutter']}; {m['stations']} stations, phi {m['phi_first_deg']:.0f}-{m['phi_last_deg']:.0f} deg; "
          f"design {m['design_angle_deg']:g} deg, {m['design_width_mm']:.2f} mm")
    print(f"{'method':<6} {'cut':>4} {'angle med':>9} {'IQR':>5} {'min':>6} {'max':>6} | {'width med':>9} {'IQR':>6} "
          f"{'min':>6} {'max':>6} (deg | mm)")
    for name, b in result["methods"].items():
        a, w = b["angle_deg"], b["width_mm"]
        print(f"{name:<6} {b['stations_cut']:>4} {a['median']:9.2f} {a['iqr']:5.2f} {a['min']:6.2f} {a['max']:6.2f} | "
              f"{w['median']:9.3f} {w['iqr']:6.3f} {w['min']:6.3f} {w['max']:6.3f}")
    t = result["target"]
    print(f"target: geo angle within +-{t['angle_tol_deg']:g} deg at every station: "
          f"{'met' if t['geo_angle_within_tol'] else 'NOT met'} (max error {t['geo_angle_error_max_deg']:.2f} deg); "
          f"geo width IQR <= {t['iqr_ratio_max']:g} x quat's: {'met' if t['width_iqr_ok'] else 'NOT met'} "
          f"(ratio {t['width_iqr_ratio_geo_over_quat']:.2f})")
    out = Path(args.out)
    print(f"-> {out / cq.JSON_FILE}, {out / cq.MD_FILE}, {out / cq.PNG_FILE} ({elapsed:.1f} s)")
    return 0


COMMANDS = {"chamfer-quality": Command("the chamfer's angle and width at stations along the C, Geo-DMP against Quat-DMP "
                                       "grind, from a pen removal model on their bags' ground truth; JSON, table, box plot",
                                       _add, _run)}
