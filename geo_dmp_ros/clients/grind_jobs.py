"""A list of grinds and coverages run one after the other from one client process
(``geo-dmp grind --jobs FILE``).

A process per grind spent ~3 s of Python start-up and DDS discovery between consecutive jobs
(demoU7: 3.0-5.8 s from one job's recording stopped to the next one accepted); from one process
the next job starts as soon as the last one has lifted off. A failed job does not end the list:
the controller's fault is cleared (as a user would with ``~/reset_fault``) and the next job runs.

The jobs file, one job per line (``#`` starts a comment)::

    # name     kind   start (x y z, m)      goal (x y z, m)       options
    encode     call   /surface_encoder/encode                     timeout=300
    across     grind  0.57 0.05 0.2335      0.72 0.05 0.2300
    field      cover  0.675 -0.12 0.2078    0.675 0.12 0.2078    width=0.045 step_over=0.015 force=field
    whole      cover

``grind`` needs its start and goal (world points on the part); ``cover`` takes both or neither
(the generator's choice), and the options ``width`` (m, with start and goal: the rectangle to
the left of start-goal), ``step_over`` (m, 0: half the footprint) and ``force`` (field, mean or
newtons), as ``geo-dmp grind --coverage``. ``call`` calls a std_srvs/Trigger service (its
``timeout``, s, default 30, for the service to appear and for its answer) and is done when the
answer says success: the encoding before the grinds, from the same process. A ``cover`` job's
``width`` and ``force`` stay set on the generator after it (as after ``geo-dmp grind
--coverage``): a grind listed after ``force=mean`` is planned with the mean force too.

The parsing is ROS-free; :func:`run_jobs` imports rclpy when called.
"""
from __future__ import annotations

import re
import time
from dataclasses import dataclass
from typing import Callable, Sequence

#: The kinds of job a line may ask for.
KINDS = ("grind", "cover", "call")
#: The options a line of each kind may set, with their parsers.
OPTIONS = {"grind": {}, "cover": {"width": float, "step_over": float, "force": str}, "call": {"timeout": float}}
_NAME = re.compile(r"[A-Za-z0-9_.-]+")


@dataclass(frozen=True)
class GrindJob:
    """One line of a jobs file: a grind from ``start`` to ``goal``, a coverage, or a service call.

    Attributes
    ----------
    name : str
        The job's name, unique in its file (letters, digits, ``_ . -``): it names the bag.
    kind : str
        ``grind``, ``cover`` or ``call``.
    start, goal : tuple of 3 float or None
        World points on the part, m (None only for a ``cover`` left to the generator).
    width, step_over : float
        ``cover`` only: the band's extent to the left of start-goal and the distance between
        passes, m (0: the whole support; half the footprint).
    force : str or None
        ``cover`` only: the generator's ``force_mode`` for the passes (None: as set).
    service : str
        ``call`` only: the std_srvs/Trigger service to call.
    timeout : float
        ``call`` only: how long the service may take to appear and to answer, s.
    """

    name: str
    kind: str
    start: tuple[float, float, float] | None = None
    goal: tuple[float, float, float] | None = None
    width: float = 0.0
    step_over: float = 0.0
    force: str | None = None
    service: str = ""
    timeout: float = 30.0


@dataclass(frozen=True)
class JobResult:
    """What a job came to: ``completed`` (every pass run and the tool lifted off), ``message``
    (the outcome, or why not), ``bag`` (its recording, "" when none), ``seconds`` (from its
    request to its end, s), ``reset`` (the controller's answer to the fault reset after a failed
    job, "" when none was made)."""

    job: GrindJob
    completed: bool
    message: str
    bag: str = ""
    seconds: float = 0.0
    reset: str = ""


def parse_jobs(text: str, source: str = "jobs") -> list[GrindJob]:
    """The jobs of a jobs file's ``text`` (format in the module's docstring). Raises ValueError
    naming ``source`` and the line for anything wrong: an unknown kind or option, a point that
    is not three finite numbers, a repeated name, a ``grind`` without its ends, a ``call``
    without its service, no job at all."""
    jobs: list[GrindJob] = []
    for number, raw in enumerate(text.splitlines(), 1):
        words = raw.split("#", 1)[0].split()
        if not words:
            continue
        where = f"{source}:{number}"
        if len(words) < 2:
            raise ValueError(f"{where}: a job needs a name and a kind ({' or '.join(KINDS)}): {raw.strip()!r}")
        name, kind, rest = words[0], words[1], words[2:]
        if not _NAME.fullmatch(name):
            raise ValueError(f"{where}: job name {name!r}: use letters, digits, '_', '.' or '-'")
        if any(j.name == name for j in jobs):
            raise ValueError(f"{where}: job name {name!r} used twice")
        if kind not in KINDS:
            raise ValueError(f"{where}: unknown kind {kind!r}: choose {' or '.join(KINDS)}")
        numbers = [w for w in rest if "=" not in w]
        options = [w for w in rest if "=" in w]
        if kind == "call":
            if len(numbers) != 1 or not numbers[0].startswith("/"):
                raise ValueError(f"{where}: call {name} needs one service name (e.g. /surface_encoder/encode), "
                                 f"got {' '.join(numbers) or 'none'}")
            jobs.append(GrindJob(name, kind, service=numbers[0], **_options(options, kind, name, where, False)))
            continue
        if len(numbers) not in (0, 6) or (kind == "grind" and len(numbers) != 6):
            need = "a start and a goal (six numbers, m)" if kind == "grind" else "a start and a goal or neither"
            raise ValueError(f"{where}: {kind} {name} needs {need}, got {len(numbers)} numbers")
        try:
            values = [float(w) for w in numbers]
        except ValueError:
            raise ValueError(f"{where}: {name}'s start and goal must be numbers (m), got {' '.join(numbers)}") from None
        if not all(abs(v) < float("inf") for v in values):
            raise ValueError(f"{where}: {name}'s start and goal must be finite, got {' '.join(numbers)}")
        start = tuple(values[:3]) if values else None
        goal = tuple(values[3:]) if values else None
        settings = _options(options, kind, name, where, start is not None)
        jobs.append(GrindJob(name, kind, start, goal, **settings))  # type: ignore[arg-type]
    if not jobs:
        raise ValueError(f"{source}: no jobs (one per line: NAME grind|cover ...)")
    return jobs


def _options(words: Sequence[str], kind: str, name: str, where: str, has_ends: bool) -> dict:
    """A line's ``key=value`` options, checked."""
    allowed = OPTIONS[kind]
    if words and not allowed:
        raise ValueError(f"{where}: {kind} {name} takes no options, got {' '.join(words)}")
    out: dict = {}
    for word in words:
        key, value = word.split("=", 1)
        if key not in allowed:
            raise ValueError(f"{where}: unknown option {key!r} for {kind}: choose from {', '.join(allowed)}")
        try:
            out[key] = allowed[key](value)
        except ValueError:
            raise ValueError(f"{where}: {key} must be a number, got {value!r}") from None
    if not out.get("timeout", 1.0) > 0.0:
        raise ValueError(f"{where}: timeout must be > 0 s, got {out['timeout']}")
    if out.get("step_over", 0.0) < 0.0:
        raise ValueError(f"{where}: step_over must be >= 0, got {out['step_over']}")
    if out.get("width", 0.0) and not has_ends:
        raise ValueError(f"{where}: width needs a start and a goal (one edge of the band)")
    return out


def run_jobs(jobs: Sequence[GrindJob], *, frame_id: str = "world", sequencer: str = "/grind_sequencer",
             generator: str = "/trajectory_generator", controller: str = "/impedance_controller",
             recorder: str | None = None, timeout: float = 30.0,
             on_event: Callable[[GrindJob, str], None] | None = None) -> list[JobResult]:
    """Run ``jobs`` in order through ``sequencer`` from one ROS node; after a failed grind or
    coverage, clear ``controller``'s fault (``~/reset_fault``) and go on. ``recorder``: record each job to a bag
    of its own. ``on_event(job, line)`` tells what happens as it happens: ``started``,
    ``recording to BAG``, each coverage pass, and the result (``done in S s: ...`` or
    ``FAILED in S s: ...``). Ctrl-C cancels the running job and raises KeyboardInterrupt."""
    from ..tools.call_trigger import call
    from .grind_client import PassOutcome, grind_client_node

    def tell(job: GrindJob, line: str) -> None:
        if on_event is not None:
            on_event(job, line)

    results: list[JobResult] = []
    with grind_client_node("geo_dmp_grind_jobs") as node:
        for job in jobs:
            tell(job, "started")
            t0 = time.monotonic()

            def on_record(bag: str, job: GrindJob = job) -> None:
                tell(job, f"recording to {bag}")

            def on_pass(out: PassOutcome, planned: int, job: GrindJob = job) -> None:
                state = "done" if out.completed else "FAILED"
                tell(job, f"pass {out.index + 1}/{planned} {state} in {out.seconds:.1f} s: {out.message}")

            try:
                completed, message, bag = _run_one(node, job, frame_id, sequencer, generator, recorder, timeout,
                                                   on_record, on_pass)
            except (TimeoutError, ValueError) as exc:
                completed, message, bag = False, str(exc), ""
            seconds = time.monotonic() - t0
            reset = ""
            if not completed and job.kind != "call":  # a grind's failure may have left the controller in a fault
                reset = call(node, f"{controller}/reset_fault", timeout)[1]
            result = JobResult(job, completed, message, bag, seconds, reset)
            results.append(result)
            tell(job, f"{'done' if completed else 'FAILED'} in {seconds:.1f} s: {message}")
            if reset:
                tell(job, f"{controller}/reset_fault: {reset}")
    return results


def _run_one(node, job: GrindJob, frame_id: str, sequencer: str, generator: str, recorder: str | None,
             timeout: float, on_record: Callable, on_pass: Callable) -> tuple[bool, str, str]:
    """(completed, message, bag) of one job, run through ``node``."""
    from ..tools.call_trigger import call
    from .grind_client import cover_with, grind_with

    if job.kind == "call":
        code, message = call(node, job.service, job.timeout)
        return code == 0, f"{job.service}: {message}", ""
    if job.kind == "grind":
        g = grind_with(node, job.start, job.goal, frame_id, sequencer, True, timeout, recorder=recorder,
                       on_record=on_record)
        if not g.planned:
            return False, f"plan refused: {g.message}", g.bag
        message = g.message + (f"; warning: {g.recording_warning}" if g.recording_warning else "")
        return g.started, message, g.bag
    c = cover_with(node, job.step_over, job.start, job.goal, job.width, frame_id, generator, sequencer, timeout,
                   on_pass=on_pass, force_mode=job.force, recorder=recorder, on_record=on_record)
    if not c.planned:
        return False, f"coverage refused: {c.message}", c.bag
    message = (f"{c.why_not}; " if not c.completed else "") + c.summary()
    if c.recording_warning:
        message += f"; warning: {c.recording_warning}"
    return c.completed, message, c.bag


__all__ = ["GrindJob", "JobResult", "KINDS", "OPTIONS", "parse_jobs", "run_jobs"]
