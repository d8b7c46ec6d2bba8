"""``geo-dmp grind``: ask the cell's ``grind_sequencer`` for a grind from A to B (``~/grind``),
or for a coverage of the demonstrated area (``--coverage``: ``~/cover``, passes at a step-over
run in sequence), or for a list of both from a file (``--jobs``), and follow it to its end (a
thin ROS client; Ctrl-C cancels the grind)."""
from __future__ import annotations

import argparse
import sys

from .main import CliError, Command


def _add(p: argparse.ArgumentParser) -> None:
    p.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="start on the part, m (world); with --coverage: the start of the first pass (optional)")
    p.add_argument("--goal", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="goal on the part, m (world); with --coverage: the first pass runs towards it (optional)")
    p.add_argument("--frame", default="world")
    p.add_argument("--no-wait", action="store_true", help="return once the sequencer has accepted the grind "
                                                           "(not with --coverage)")
    p.add_argument("--timeout", type=float, default=30.0, help="service timeout, s")
    p.add_argument("--sequencer", default="/grind_sequencer", help="the grind_sequencer node to ask")
    p.add_argument("--coverage", action="store_true",
                   help="cover the demonstrated area: the generator's plan_coverage passes, each planned and run in turn "
                        "with lift, transit and touch-down between them")
    p.add_argument("--step-over", type=float, default=0.0,
                   help="with --coverage: distance between passes, m (default 0: half the generator's tool footprint)")
    p.add_argument("--width", type=float, default=0.0,
                   help="with --coverage, --start and --goal: cover only the rectangle with the edge start-goal and "
                        "this extent to its left (negative: right), m (default 0: the whole support)")
    p.add_argument("--record", action="store_true",
                   help="record the grind to a bag: the recorder's ~/start before the request, ~/stop after its end "
                        "(in any case); prints 'recording to PATH' first")
    p.add_argument("--recorder", default="/demo_recorder", help="with --record: the demo_recorder node")
    p.add_argument("--jobs", default=None, metavar="FILE",
                   help="run the grinds and coverages listed in FILE one after the other from this one process "
                        "(one per line: NAME grind X0 Y0 Z0 X1 Y1 Z1, or NAME cover [X0 Y0 Z0 X1 Y1 Z1] "
                        "[width=M] [step_over=M] [force=MODE]); a failed job clears the controller's fault and the "
                        "next one runs; lines 'job NAME: ...' tell what happens; exit 1 when any failed")
    p.add_argument("--controller", default="/impedance_controller",
                   help="with --jobs: the controller whose fault is cleared after a failed job")
    p.add_argument("--force", default=None, metavar="MODE",
                   help="with --coverage: the generator's force_mode for the passes: field (the encoded force), "
                        "mean (one constant force, the field's mean: the baseline) or newtons (default: as set)")


def _recording(args: argparse.Namespace) -> dict:
    """The client's recording arguments for ``--record``: the recorder, and where its bag is told."""
    if not args.record:
        return {}
    if args.no_wait:
        raise CliError("--record needs the grind followed to its end (not --no-wait)")
    return {"recorder": args.recorder, "on_record": lambda bag: print(f"recording to {bag}", flush=True)}


def _warn(warning: str) -> None:
    if warning:
        print(f"geo-dmp grind: warning: {warning}", file=sys.stderr, flush=True)


def _run_coverage(args: argparse.Namespace) -> int:
    from ..clients.grind_client import PassOutcome, request_coverage

    if args.no_wait:
        raise CliError("--no-wait does not apply to --coverage (its passes are reported as they end)")
    if (args.start is None) != (args.goal is None):
        raise CliError("--coverage: give both --start and --goal, or neither")
    if args.width and args.start is None:
        raise CliError("--width needs --start and --goal (one edge of the rectangle)")
    if not args.step_over >= 0.0:
        raise CliError(f"--step-over must be >= 0, got {args.step_over}")

    def report(out: PassOutcome, planned: int) -> None:
        state = "done" if out.completed else "FAILED"
        print(f"pass {out.index + 1}/{planned} {state} in {out.seconds:.1f} s: {out.samples} samples, progress "
              f"{out.final_progress:.3f}; {out.message}", flush=True)

    try:
        out = request_coverage(args.step_over, args.start, args.goal, args.width, args.frame, timeout=args.timeout,
                               sequencer=args.sequencer, on_pass=report, force_mode=args.force, **_recording(args))
    except (TimeoutError, ValueError) as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        raise CliError("interrupted: the coverage was cancelled") from None
    _warn(out.recording_warning)
    if not out.planned:
        raise CliError(f"coverage refused: {out.message}")
    print(f"coverage: {out.summary(timed=True)}")
    if not out.completed:
        raise CliError(f"the coverage did not run to its end ({out.passes_done}/{out.planned_passes} passes): "
                       f"{out.why_not}")
    return 0


def _run_jobs(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..clients.grind_jobs import GrindJob, parse_jobs, run_jobs

    clash = [flag for flag, on in (("--coverage", args.coverage), ("--start", args.start is not None),
                                   ("--goal", args.goal is not None), ("--no-wait", args.no_wait),
                                   ("--width", bool(args.width)), ("--step-over", bool(args.step_over)),
                                   ("--force", args.force is not None)) if on]
    if clash:
        raise CliError(f"--jobs takes each job's ends and options from its file, not {', '.join(clash)}")
    path = Path(args.jobs)
    try:
        jobs = parse_jobs(path.read_text(), str(path))
    except OSError as exc:
        raise CliError(f"cannot read the jobs file: {exc}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None

    def tell(job: GrindJob, line: str) -> None:
        print(f"job {job.name}: {line}", flush=True)

    try:
        results = run_jobs(jobs, frame_id=args.frame, sequencer=args.sequencer, controller=args.controller,
                           recorder=args.recorder if args.record else None, timeout=args.timeout, on_event=tell)
    except KeyboardInterrupt:
        raise CliError("interrupted: the running job was cancelled, the rest not run") from None
    failed = [r.job.name for r in results if not r.completed]
    print(f"jobs: {len(results) - len(failed)}/{len(results)} done"
          + (f"; failed: {', '.join(failed)}" if failed else ""), flush=True)
    return 1 if failed else 0


def _run(args: argparse.Namespace) -> int:
    if args.jobs is not None:
        return _run_jobs(args)
    if args.coverage:
        return _run_coverage(args)
    from ..clients.grind_client import request_grind

    if args.start is None or args.goal is None:
        raise CliError("--start and --goal are required (or --coverage)")
    try:
        out = request_grind(args.start, args.goal, args.frame, args.sequencer, wait=not args.no_wait,
                            timeout=args.timeout, **_recording(args))
    except (TimeoutError, ValueError) as exc:
        raise CliError(str(exc)) from None
    except KeyboardInterrupt:
        raise CliError("interrupted: the grind was cancelled") from None
    _warn(out.recording_warning)
    if not out.planned:
        raise CliError(f"plan refused: {out.message}")
    if not out.started:
        raise CliError(f"the grind did not run to its end: {out.message}")
    print(f"planned {out.samples} samples; {out.message}; progress {out.final_progress:.3f}")
    return 0


COMMANDS = {"grind": Command("plan a grind between two points on the part and run it, or (--coverage) cover the "
                             "demonstrated area pass by pass (needs the cell up)", _add, _run)}
