"""How much a method's reproduction depends on where its demonstration was cut.

A recorded demonstration starts and stops where someone pressed record: a tenth of a second
earlier or later is the same demonstration. A method whose skill changes with that is measured
by the draw of the cut, not by what it does. For each start cut (s later than the bag's start)
and end cut (s earlier than its end), this fits each method to the cut demonstration, rolls it
out nominally (:func:`~geo_dmp_ros.core.rollout.closed_loop`, 1 kHz, an ideal robot) and
measures its pressing set-points (commanded force above ``contact_n``) against the whole
demonstration where it pressed (:func:`~geo_dmp_ros.experiments.chamfer.path_errors`: nearest
point, the orientation there).

On the lockstep chamfer demonstration of the main job, start cuts of 0-0.4 s moved Quat-DMP's
maximum orientation error between 1.1 and 9.1 deg and Geo-DMP's between 1.16 and 1.32 deg
(docs/chamfer_quality.md, "Where the demonstration is cut").
"""
from __future__ import annotations

import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from typing import Sequence

import numpy as np

from ..core.demonstration import Demonstration
from ..core.rollout import closed_loop
from ..core.skill import METHODS, fit_skill
from .chamfer import path_errors


@dataclass(frozen=True)
class CutResult:
    """One method fitted to one cut of the demonstration.

    Attributes
    ----------
    method : str
    start_s, end_s : float
        Seconds cut off the demonstration's start and end.
    ori_max_deg, ori_rms_deg : float
        Orientation error of the pressing set-points against the demonstration, deg.
    pos_max_mm : float
        Their distance to the demonstrated path, mm.
    """

    method: str
    start_s: float
    end_s: float
    ori_max_deg: float
    ori_rms_deg: float
    pos_max_mm: float


def cut(demo: Demonstration, start_s: float, end_s: float) -> Demonstration:
    """The demonstration without its first ``start_s`` and last ``end_s`` seconds, time from 0.

    Raises
    ------
    ValueError
        If a cut is negative or fewer than 10 samples would be left.
    """
    if start_s < 0 or end_s < 0:
        raise ValueError(f"cuts must be >= 0 s, got start {start_s}, end {end_s}")
    i0 = int(np.searchsorted(demo.t, demo.t[0] + start_s - 1e-9))
    i1 = int(np.searchsorted(demo.t, demo.t[-1] - end_s + 1e-9, side="right"))
    if i1 - i0 < 10:
        raise ValueError(f"cutting {start_s:g} s and {end_s:g} s off a {demo.duration:.2f} s demonstration "
                         f"leaves {max(0, i1 - i0)} samples")
    piece = demo.slice(i0, i1)
    return Demonstration(piece.t - piece.t[0], piece.p, piece.q, piece.fn)


def run_demo_cuts(demo: Demonstration, starts: Sequence[float], ends: Sequence[float] = (0.0,),
                  methods: Sequence[str] = ("geo", "quat"), contact_n: float = 3.0,
                  workers: int = 1) -> list[CutResult]:
    """Every method on every (start, end) cut (see the module's text).

    Parameters
    ----------
    demo : Demonstration
        The whole demonstration (t s, p m, q wxyz, fn N).
    starts, ends : sequence of float
        Seconds cut off the start and off the end; every pair is run.
    methods : sequence of str
        Of :data:`geo_dmp_ros.core.skill.METHODS`.
    contact_n : float
        Pressing threshold, N, for the demonstration's path and the set-points measured.
    workers : int
        Processes to fit and roll out in (each cut and method is independent; the results come
        in the same order whatever the number). The main job uses 2: the cuts are its last
        piece of work once the cells are down.

    Raises
    ------
    ValueError
        On an unknown method, a bad cut, or a demonstration that never presses above ``contact_n``.
    """
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise ValueError(f"unknown method(s) {', '.join(unknown)}; choose from {', '.join(METHODS)}")
    pressing = demo.fn > contact_n
    if int(pressing.sum()) < 2:
        raise ValueError(f"the demonstration never presses with more than {contact_n:g} N")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    path = Demonstration(demo.t[pressing], demo.p[pressing], demo.q[pressing], demo.fn[pressing])
    runs = [(cut(demo, float(a), float(b)), path, method, float(a), float(b), contact_n)
            for a in starts for b in ends for method in methods]
    if workers == 1 or len(runs) == 1:
        return [_run_one(*run) for run in runs]
    with ProcessPoolExecutor(max_workers=min(workers, len(runs))) as pool:
        return list(pool.map(_run_one, *zip(*runs)))


def _run_one(piece: Demonstration, path: Demonstration, method: str, start_s: float, end_s: float,
             contact_n: float) -> CutResult:
    """``method`` fitted to one cut ``piece`` and rolled out, against the pressing ``path``."""
    sp = closed_loop(fit_skill(piece, method), dt=0.001).setpoints
    press = sp.fn > contact_n
    if not press.any():
        raise ValueError(f"{method} on the cut ({start_s:g} s, {end_s:g} s) never commands {contact_n:g} N")
    err = path_errors(path, sp.p[press], sp.q[press], sp.fn[press])
    return CutResult(method, start_s, end_s, float(err.orientation_deg.max()),
                     float(np.sqrt(np.mean(err.orientation_deg ** 2))), float(err.position_mm.max()))


def spread(results: Sequence[CutResult]) -> dict[str, dict[str, float]]:
    """Per method, the maximum orientation error's min, median and max over the cuts (deg)."""
    by: dict[str, list[float]] = {}
    for r in results:
        by.setdefault(r.method, []).append(r.ori_max_deg)
    return {m: {"cuts": len(v), "min": min(v), "median": statistics.median(v), "max": max(v)} for m, v in by.items()}


def results_payload(results: Sequence[CutResult], source: str) -> dict[str, object]:
    """The JSON written by ``geo-dmp experiment demo-cuts``."""
    return {"source": source, "measure": "nominal rollout, pressing set-points against the whole demonstration",
            "cuts": [asdict(r) for r in results], "ori_max_deg": spread(results)}
