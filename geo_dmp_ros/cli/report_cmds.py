"""``geo-dmp report``: measure executed grinds from their bags (see experiments/cell_report.py)."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="report folder (report.md, report.json, PNGs)")
    p.add_argument("--grinds", nargs="*", default=[], help="execution bags on a free-form part")
    p.add_argument("--part", default="curved", help="the free-form part of --grinds")
    p.add_argument("--chamfer", nargs="*", default=[], help="execution bags on the chamfer part")
    p.add_argument("--chamfer-demo", default=None, metavar="BAG",
                   help="the demonstration the --chamfer grinds reproduce: they are also measured against it")
    p.add_argument("--chamfer-experiment", help="results.json of geo-dmp experiment chamfer, summarized too")
    p.add_argument("--removal", action="append", default=[], metavar="NAME=DIR",
                   help="a `geo-dmp removal` output folder to summarize (repeatable): paint removed, putty worn, maps")
    p.add_argument("--chamfer-quality", default=None, metavar="DIR",
                   help="a `geo-dmp chamfer-quality` output folder: its table goes into the report")
    p.add_argument("--demo-cuts", default=None, metavar="DIR",
                   help="a `geo-dmp experiment demo-cuts` output folder (of the --chamfer-demo): each method's "
                        "spread over the cuts goes into the report")
    p.add_argument("--video", action="append", default=[], metavar="NAME=MP4",
                   help="a `geo-dmp video` of a grind (repeatable): linked in the report")
    p.add_argument("--failed", action="append", default=[], metavar="NAME=REASON",
                   help="a grind that did not complete and why (repeatable): listed in the report instead of left out")


def parse_failed(items: list[str]) -> dict[str, str]:
    """``NAME=REASON`` strings -> {name: reason} (the reason may hold '='; empty: 'did not complete')."""
    out: dict[str, str] = {}
    for item in items:
        name, sep, reason = item.partition("=")
        if not sep or not name.strip():
            raise CliError(f"--failed {item!r}: expected NAME=REASON")
        out[name.strip()] = " ".join(reason.split()) or "did not complete"
    return out


def parse_removal(items: list[str]) -> dict[str, dict]:
    """``NAME=DIR`` strings -> {name: removal.json's content, with ``dir``}; a folder without
    removal.json is a CliError."""
    out: dict[str, dict] = {}
    for item in items:
        name, sep, folder = item.partition("=")
        path = Path(folder) / "removal.json"
        if not sep or not name.strip():
            raise CliError(f"--removal {item!r}: expected NAME=DIR")
        if not path.is_file():
            raise CliError(f"--removal {item!r}: {path} not found (write it with geo-dmp removal)")
        out[name.strip()] = {**json.loads(path.read_text()), "dir": str(Path(folder).resolve())}
    return out


def demo_cuts_lines(folder: Path) -> dict[str, str]:
    """The report's lines for a ``geo-dmp experiment demo-cuts`` folder: per method, its nominal
    maximum orientation error's range over the cuts; a missing file is a CliError."""
    path = folder / "demo_cuts.json"
    if not path.is_file():
        raise CliError(f"--demo-cuts {folder}: {path} not found (write it with geo-dmp experiment demo-cuts)")
    payload = json.loads(path.read_text())
    starts = sorted({c["start_s"] for c in payload["cuts"]})
    ends = sorted({c["end_s"] for c in payload["cuts"]})
    where = f"cut {starts[0]:g}-{starts[-1]:g} s later" + (f" and {ends[0]:g}-{ends[-1]:g} s earlier" if ends[-1] > 0 else "")
    return {f"chamfer demonstration {where} ({s['cuts']} cuts), nominal max orientation error {m} (deg)":
            f"{s['min']:.2f}-{s['max']:.2f}, median {s['median']:.2f}" for m, s in payload["ori_max_deg"].items()}


def _run(args: argparse.Namespace) -> int:
    from ..experiments.cell_report import grind_metrics, read_demonstration, write_report

    failed = parse_failed(args.failed)
    removal = parse_removal(args.removal)
    if not args.grinds and not args.chamfer and not failed and not removal:
        raise CliError("no bags given (--grinds and/or --chamfer), no --removal results and no --failed grinds")
    demo = None
    if args.chamfer_demo:
        try:
            demo = read_demonstration(args.chamfer_demo)
        except (OSError, ValueError) as exc:
            raise CliError(f"--chamfer-demo {args.chamfer_demo}: {exc}") from exc
    results = []
    for bag, part in [(b, args.part) for b in args.grinds] + [(b, "chamfer") for b in args.chamfer]:
        m, streams = grind_metrics(bag, part, demonstration=demo if part == "chamfer" else None)
        name = f"{'chamfer_' if part == 'chamfer' else ''}{Path(bag).name}"
        results.append((name, m, streams))
    extra = {}
    if args.chamfer_experiment and Path(args.chamfer_experiment).is_file():
        exp = json.loads(Path(args.chamfer_experiment).read_text())
        extra["chamfer experiment (offline), nominal max orientation error geo/quat"] = round(exp["ratios"]["geo_over_quat_ori_max"], 3)
        extra["chamfer experiment (offline), nominal max orientation error geo/riemannian"] = round(exp["ratios"]["geo_over_riemannian_ori_max"], 3)
    # The paper's comparison as it came out in the cell: geo against each baseline that ground.
    cell = {n[len("chamfer_"):]: m for n, m, _ in results if n.startswith("chamfer_") and m["contact_s"] > 0}
    if "geo" in cell:
        for other, m in cell.items():
            if other != "geo" and m["orientation_error_deg"]["max"] > 0:
                extra[f"chamfer in the cell, max orientation error geo/{other}"] = round(
                    cell["geo"]["orientation_error_deg"]["max"] / m["orientation_error_deg"]["max"], 3)
            against, geo_against = m.get("against_demonstration"), cell["geo"].get("against_demonstration")
            if other != "geo" and against and geo_against and against["orientation_error_deg"]["max"] > 0:
                extra[f"chamfer in the cell, max orientation error against the demonstration geo/{other}"] = round(
                    geo_against["orientation_error_deg"]["max"] / against["orientation_error_deg"]["max"], 3)
    if args.demo_cuts:
        extra.update(demo_cuts_lines(Path(args.demo_cuts)))
    quality = None
    if args.chamfer_quality:
        qpath = Path(args.chamfer_quality) / "chamfer_quality.md"
        if not qpath.is_file():
            raise CliError(f"--chamfer-quality {args.chamfer_quality}: {qpath} not found (write it with geo-dmp chamfer-quality)")
        quality = qpath.read_text()
    videos = {}
    for item in args.video:
        name, sep, mp4 = item.partition("=")
        if not sep or not name.strip() or not Path(mp4).is_file():
            raise CliError(f"--video {item!r}: expected NAME=MP4 with an existing file")
        videos[name.strip()] = Path(mp4).resolve()
    path = write_report(args.out, results, extra, failed, removal, quality, videos)
    print(path.read_text())
    return 0


COMMANDS = {"report": Command("measure executed grinds from their bags: path vs design and vs the set-points, force, "
                                       "set-point gaps, real-time factor over the pass; failed grinds listed", _add, _run)}
