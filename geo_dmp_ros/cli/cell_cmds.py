"""``geo-dmp bench cell``: the whole cell in a running grind, today's design against the new one
(the bench: :mod:`geo_dmp_ros.bench.cell`, whose doc says what it starts and measures)."""
from __future__ import annotations

import argparse

from .main import CliError, Command

DEFAULT_DOMAINS = "60-63"


def parse_domains(text: str) -> list[int]:
    """``60-63`` or ``60,62`` or ``64`` -> ROS_DOMAIN_IDs (each 0-101)."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            ids = list(range(int(lo), int(hi) + 1)) if sep else [int(lo)]
        except ValueError:
            raise CliError(f"--domains: bad entry {part!r} (e.g. 60-63 or 60,61)") from None
        out += ids
    if not out or any(not 0 <= d <= 101 for d in out):
        raise CliError(f"--domains must name ROS_DOMAIN_IDs in 0-101, got {text!r}")
    return out


def _add_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--variants", default="baseline,new", help="comma-separated: baseline (legacy_io:=true), new")
    p.add_argument("--runs", type=int, default=1, help="runs of each variant, alternating")
    p.add_argument("--lockstep", action="store_true",
                   help="-p lockstep:=true to sim_bridge, impedance_controller, dmp_stepper")
    p.add_argument("--method", choices=("geo", "quat"), default="geo", help="the stepper's method")
    p.add_argument("--speed", type=float, default=1.0, help="the stepper's feed factor (speed parameter)")
    p.add_argument("--domains", default=DEFAULT_DOMAINS, help="ROS_DOMAIN_IDs the runs take in turn (e.g. 60-63)")
    p.add_argument("--nice", type=int, default=-10,
                   help="niceness of the four nodes where permitted, as scripts/cell_up.sh (0: unchanged)")
    p.add_argument("--pass-timeout", type=float, default=180.0, help="s for the pass itself")
    p.add_argument("--no-grind-metrics", action="store_true", help="skip the force / orientation errors from the bag")
    p.add_argument("--work", help="folder kept for the logs and bags (default: a temporary one, removed unless a run fails)")
    p.add_argument("--out", default="bench_cell.json", help="JSON file for the results")


def _run(args: argparse.Namespace) -> int:
    from ..bench.cell import VARIANTS, run_cell_bench

    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if not variants or unknown or len(set(variants)) != len(variants):
        raise CliError(f"--variants: a comma-separated list of {', '.join(VARIANTS)} (got {args.variants!r})")
    if args.runs < 1:
        raise CliError("--runs must be >= 1")
    if not 0.01 <= args.speed <= 10.0:
        raise CliError("--speed must be in 0.01-10")
    domains = parse_domains(args.domains)
    return run_cell_bench(args, variants, domains)


BENCHES = {
    "cell": Command("the whole cell in a grind (CPU per node, real-time factor, rates, recorder): baseline vs new",
                    _add_args, _run),
}
