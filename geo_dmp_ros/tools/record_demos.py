"""Record demonstrations in a running cell, one bag per pass (scripts/record_demos.sh runs it).

Usage::

    python -m geo_dmp_ros.tools.record_demos --passes 7 --retries 2 --timeout 300

For each pass: ``/demonstrator/prepare`` (the move above the pass's start), ``/demo_recorder/start``,
``/demonstrator/demonstrate``, and ``/demo_recorder/stop`` whatever happened, all from this one
process: a process per pass spent ~3 s starting Python and discovering the cell before every
pass (20 s of the main job's seven). A failed pass is given up, or with ``--retries``, its bag
deleted (only a finished one, with its metadata.yaml) and the pass demonstrated again. A pass
whose recording lost ``tool_pose`` messages (stamps further apart than ``--max-gap``, default
0.2 s: a recorder starved of CPU drops best-effort samples, lockstep or not) counts as failed;
the demonstrator counted it as done, so before its retry ``/demonstrator/repeat`` has it play the
same line again. Where holes do no harm (the encoder's kernel fits learn no timing), pass
``--max-gap 0``.

Prints each bag's path on stdout as soon as its pass is done (one a line, flushed: a pipeline can
move it away while the next pass records); progress and failures go to stderr. Exit codes: 0 every
pass recorded, 1 a pass failed beyond its retries (its bag, if any, is kept and named), 2 a
service did not answer in time, 130 Ctrl-C (the recorder is still stopped). Uses
``ROS_DOMAIN_ID`` from the environment.
"""
from __future__ import annotations

import argparse
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

from .call_trigger import call
from .client_node import client_node
from .supervised_cli import run_supervised

PREPARE = "/demonstrator/prepare"
DEMONSTRATE = "/demonstrator/demonstrate"
REPEAT = "/demonstrator/repeat"
RECORDER_START = "/demo_recorder/start"
RECORDER_STOP = "/demo_recorder/stop"
# The recorder answers at once; one that has gone deaf (seen after a 2 s host stall) must not
# hold the sequence up for a pass's timeout.
RECORDER_TIMEOUT_S = 10.0
#: The topic a recording is checked on for lost messages: the skill is learned from it.
GAP_TOPIC = "tool_pose"


@dataclass
class PassResult:
    """One attempt at a pass: ``code`` as the exit codes above (0, 1, 2), the recording's bag
    (None if the recorder did not start) and what the demonstrator (or the failing call) said."""

    code: int
    bag: str | None
    message: str
    demonstrated: bool = False  # the demonstrator played the pass (and walked on to the next line)


def record_pass(node: Any, timeout: float, max_gap: float = 0.0) -> PassResult:
    """Prepare, start the recorder, demonstrate, stop the recorder (in any case, once started);
    ``max_gap`` > 0: then check the bag's ``tool_pose`` stamps for gaps longer than that (s)."""
    code, msg = call(node, PREPARE, timeout)
    if code:
        return PassResult(code, None, msg)
    code, bag = call(node, RECORDER_START, RECORDER_TIMEOUT_S)
    if code:
        return PassResult(code, None, f"the recorder did not start: {bag}")
    try:
        code, msg = call(node, DEMONSTRATE, timeout)
    finally:
        stop_code, stop_msg = call(node, RECORDER_STOP, RECORDER_TIMEOUT_S)
    if not stop_code:
        result = PassResult(code, bag, msg) if code or max_gap <= 0.0 else _checked(bag, msg, max_gap)
    else:
        unconfirmed = f"the recorder did not confirm the stop: {stop_msg}"
        result = PassResult(code or stop_code, bag,
                            f"demonstrated, but {unconfirmed}" if code == 0 else f"{msg}; {unconfirmed}")
    result.demonstrated = code == 0
    return result


def _checked(bag: str, msg: str, max_gap: float) -> PassResult:
    """The pass's result once its bag's ``tool_pose`` has been checked for lost messages."""
    from ..io.bag_demo import stamp_gaps
    from ..io.bag_reader import MissingTopicError

    try:
        gaps = stamp_gaps(bag, GAP_TOPIC, max_gap)
    except MissingTopicError:
        return PassResult(1, bag, f"the recording has no {GAP_TOPIC} (is the controller up?)")
    except (OSError, ValueError) as exc:
        return PassResult(1, bag, f"the recording could not be read back: {exc}")
    if not gaps:
        return PassResult(0, bag, msg)
    where = ", ".join(f"{1e3 * length:.0f} ms at {t:.2f} s" for t, length in gaps[:3])
    return PassResult(1, bag, f"the recording lost {GAP_TOPIC} messages ({len(gaps)} gap(s) over {max_gap:g} s: "
                              f"{where}{', ...' if len(gaps) > 3 else ''}): the recorder was starved")


def delete_finished_bag(bag: str | None) -> None:
    """Delete a failed pass's bag if the recorder finished it (a bag without its metadata.yaml
    may be all there is of something else, and is left alone)."""
    if bag and os.path.isabs(bag) and (Path(bag) / "metadata.yaml").is_file():
        shutil.rmtree(bag)


def record(node: Any, passes: int, retries: int, timeout: float, max_gap: float = 0.0) -> int:
    """Record ``passes`` passes, each tried up to ``retries + 1`` times; the exit code."""
    for i in range(1, passes + 1):
        for attempt in range(retries + 1):
            print(f"record_demos: pass {i}/{passes} ...", file=sys.stderr, flush=True)
            result = record_pass(node, timeout, max_gap)
            if result.code == 0:
                print(f"record_demos: pass {i}/{passes}: {result.message}", file=sys.stderr, flush=True)
                print(result.bag, flush=True)
                break
            print(f"record_demos: pass {i} failed: {result.message}", file=sys.stderr, flush=True)
            if attempt == retries:
                if result.bag:
                    print(f"record_demos: its bag is kept: {result.bag}", file=sys.stderr, flush=True)
                return result.code
            delete_finished_bag(result.bag)
            if result.demonstrated:  # the demonstrator walked on: the same line again
                code, said = call(node, REPEAT, RECORDER_TIMEOUT_S)
                if code:
                    print(f"record_demos: {REPEAT} failed: {said}", file=sys.stderr, flush=True)
                    return code
            print(f"record_demos: retrying pass {i} ({attempt + 1}/{retries})", file=sys.stderr, flush=True)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m geo_dmp_ros.tools.record_demos",
                                     description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--passes", type=int, default=1, help="passes to record (default 1)")
    parser.add_argument("--retries", type=int, default=0, help="tries again per failed pass (default 0)")
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="seconds for the move and for the pass, each (default 300)")
    parser.add_argument("--max-gap", type=float, default=0.2,
                        help="a recording whose tool_pose stamps are further apart than this (s) lost messages: "
                             "the pass failed (default 0.2; 0: no check)")
    args = parser.parse_args(argv)
    if args.passes < 1:
        parser.error("--passes must be a positive integer")
    if args.retries < 0:
        parser.error("--retries must be a non-negative integer")
    if not args.timeout > 0:
        parser.error("--timeout must be > 0")
    if not args.max_gap >= 0:
        parser.error("--max-gap must be >= 0")

    with client_node("record_demos") as node:
        try:
            return record(node, args.passes, args.retries, args.timeout, args.max_gap)
        except KeyboardInterrupt:  # record_pass's finally has stopped the recorder
            print("record_demos: interrupted", file=sys.stderr, flush=True)
            return 130


if __name__ == "__main__":
    raise SystemExit(run_supervised("record_demos", main))
