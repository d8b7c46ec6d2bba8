"""``geo-dmp removal``: what grinds take off a coated part, by Preston's law (docs/removal.md).

Executed grinds, from their bags' ground truth (``sim/tool_pose``, ``ft_sensor/wrench``)::

    geo-dmp removal grinds/*/ --part coated --out removal_exec

The same grinds as planned, tracked perfectly: their set-points, or planned reference CSVs::

    geo-dmp removal grinds/*/ --setpoints --part coated --out removal_setpoints
    geo-dmp removal --planned ref_000.csv ref_001.csv --part coated --out removal_plan
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    from ..core.removal import DEFAULT_CELL, DEFAULT_CONTACT_N, FOOTPRINTS, KP_DEFAULT

    p.add_argument("bags", nargs="*", metavar="BAG", help="execution bags (folders or .mcap), ground in the order given")
    p.add_argument("--planned", nargs="+", default=[], metavar="CSV",
                   help="planned reference CSVs (t,x,y,z,qw,qx,qy,qz,fn, as `geo-dmp plan` writes), tracked perfectly")
    p.add_argument("--setpoints", action="store_true",
                   help="grind the bags' set-points (grind/desired_pose, grind/desired_wrench) as if tracked perfectly, "
                        "instead of their ground truth")
    p.add_argument("--part", default="coated", help="built-in part with layers (default coated)")
    p.add_argument("--model", default=None,
                   help="an encoded model of the part: also report what is left in the demonstrated area (its "
                        "support, within the tool's patch radius of a demonstration point), under 'region'")
    p.add_argument("--box", type=float, nargs=4, default=None, metavar=("X0", "Y0", "X1", "Y1"),
                   help="with --model: only the part of the demonstrated area inside this world rectangle, m "
                        "(the area a partial coverage was asked to grind)")
    p.add_argument("--out", required=True, help="output folder (removal.json, paint_before/paint_after/putty_depth PNGs)")
    p.add_argument("--kp", type=float, default=KP_DEFAULT,
                   help=f"Preston coefficient, 1/Pa (default {KP_DEFAULT:.3g}: calibrated on the craftsman, docs/removal.md)")
    p.add_argument("--tool", choices=sorted(FOOTPRINTS), default="disc", help="tool footprint (default disc)")
    p.add_argument("--cell", type=float, default=DEFAULT_CELL * 1e3, help=f"map cell size, mm (default {DEFAULT_CELL * 1e3:g})")
    p.add_argument("--contact-n", type=float, default=DEFAULT_CONTACT_N,
                   help=f"samples pressing with less are in the air, N (default {DEFAULT_CONTACT_N:g})")


def _run(args: argparse.Namespace) -> int:
    from ..experiments import removal as rx
    from ..io.csv_io import read_demo_csv

    if not args.bags and not args.planned:
        raise CliError("nothing to grind: give execution bags and/or --planned CSV files")
    if args.bags and args.planned:
        raise CliError("give execution bags or --planned references, not both: one map per source, so "
                       "planning and execution can be told apart (run twice)")
    if args.setpoints and not args.bags:
        raise CliError("--setpoints reads the set-points of execution bags: give the bags")
    if not (np.isfinite(args.kp) and args.kp > 0):
        raise CliError(f"--kp must be > 0 1/Pa, got {args.kp}")
    if not (np.isfinite(args.contact_n) and args.contact_n > 0):
        raise CliError(f"--contact-n must be > 0 N, got {args.contact_n}")
    if args.box is not None and not args.model:
        raise CliError("--box needs --model (it narrows the demonstrated area)")
    t_start = time.perf_counter()
    hmap = rx.removal_map(args.part, args.cell * 1e-3)  # an unknown part or one without layers fails here
    if args.planned:
        samples = [rx.planned_samples(read_demo_csv(path), path) for path in args.planned]
    else:
        read = rx.read_setpoints if args.setpoints else rx.read_ground_truth
        samples = [read(bag) for bag in args.bags]
    region = None
    if args.model:
        from ..core.removal import get_footprint
        from ..io.surface_model_file import load_surface_model

        box = rx.box_region(hmap, *args.box) if args.box is not None else None
        region = rx.support_region(hmap, load_surface_model(args.model), get_footprint(args.tool).patch_radius, box)
    result = rx.removal_report(samples, hmap, args.out, kp=args.kp, tool=args.tool, contact_n=args.contact_n,
                               region=region)
    elapsed = time.perf_counter() - t_start
    m = result["model"]
    source = ", ".join(result["sources"])
    print(f"{len(samples)} input(s) ({source}) on {result['part']} ({result['coating']}): k_p {m['kp_per_pa']:.3g} 1/Pa, "
          f"{m['tool']} (v_rel {m['v_rel_m_s']:.2f} m/s, {m['distribution']} patch {m['patch_radius_mm']:.1f} mm at "
          f"{m['patch_ref_force_n']:g} N), cells {m['cell_mm']:g} mm")
    for item in result["inputs"]:
        gaps = f", {item['skipped_gaps']} gaps skipped" if item["skipped_gaps"] else ""
        print(f"  {Path(item['name']).name or item['name']}: {item['contact_s']:.2f} s in contact, "
              f"{item['impulse_ns']:.1f} N s, {item['removed_mm3']:.0f} mm^3 removed{gaps}")
    paint, putty = result["layers"]["paint"], result["layers"]["putty"]
    print(f"touched {100 * result['touched_fraction']:.1f} % of the part; paint removed from "
          f"{100 * result['paint_removed_fraction']:.1f} % of it ({100 * result['paint_removed_fraction_of_touched']:.1f} % "
          f"of the touched area), max depth into the paint {paint['max_depth_mm']:.2f} mm")
    print(f"putty exposed on {100 * result['putty_exposed_fraction']:.1f} %, cut on {100 * putty['cut_fraction']:.1f} %; "
          f"max depth into the putty {result['max_putty_depth_mm']:.2f} mm (of {putty['initial_max_mm']:.1f}), "
          f"into the part {result['max_part_depth_mm']:.2f} mm")
    for mm, cls in result["by_paint_mm"].items():
        print(f"  over {mm} mm of paint: touched {100 * cls['touched_fraction']:.1f} %, paint removed from "
              f"{100 * cls['paint_removed_fraction_of_touched']:.1f} % of that, putty cut up to "
              f"{cls['max_putty_depth_mm']:.2f} mm (mean {cls['mean_putty_depth_mm']:.2f} mm where cut)")
    if "region" in result:
        r = result["region"]
        by = ", ".join(f"{mm} mm {100 * v:.1f} %" for mm, v in r["paint_removed_fraction_by_paint_mm"].items())
        print(f"in the demonstrated area ({r['area_cm2']:.0f} cm^2): paint removed from {100 * r['paint_removed_fraction']:.1f} % "
              f"({by}); putty worn through on {100 * r['putty_worn_through_fraction']:.2f} %, "
              f"max depth into it {r['max_putty_depth_mm']:.2f} mm")
    print(f"-> {Path(args.out) / 'removal.json'}, {', '.join(result['maps'].values())} ({elapsed:.1f} s)")
    return 0


COMMANDS = {"removal": Command("material removal by Preston's law on a coated part: executed grinds from their bags' "
                               "ground truth, or planned references tracked perfectly; removal.json and PNG maps", _add, _run)}
