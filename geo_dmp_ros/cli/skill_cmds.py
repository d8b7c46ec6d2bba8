"""``geo-dmp reproduce``, ``geo-dmp experiment chamfer`` and ``geo-dmp bench skill``."""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

from .main import CliError, Command


def _add_reproduce(p: argparse.ArgumentParser) -> None:
    p.add_argument("demo", help="demonstration CSV (t,x,y,z,qw,qx,qy,qz,fn)")
    p.add_argument("--method", choices=("geo", "quat", "riemannian", "classical"), default="geo")
    p.add_argument("--out", required=True, help="output CSV of the 1 kHz closed-loop set-points")
    p.add_argument("--n-basis", type=int, default=None, help="kernels per DMP (default: chosen by GCV)")
    p.add_argument("--speed", type=float, default=1.0, help="run K times faster (feed rate for geo, tau for the others)")
    p.add_argument("--hold", type=float, nargs=2, metavar=("T0", "DURATION"),
                   help="the robot is held in place from T0 for DURATION seconds")
    p.add_argument("--goal", type=float, nargs=7, metavar=("X", "Y", "Z", "QW", "QX", "QY", "QZ"),
                   help="a new goal pose")


def _run_reproduce(args: argparse.Namespace) -> int:
    from ..core import quaternion as quat
    from ..core.rollout import closed_loop
    from ..core.skill import fit_skill
    from ..io.csv_io import read_demo_csv, write_demo_csv

    if args.n_basis is not None and args.n_basis < 2:
        raise CliError(f"--n-basis must be >= 2, got {args.n_basis}")
    if not args.speed > 0:
        raise CliError(f"--speed must be > 0, got {args.speed}")
    demo = read_demo_csv(args.demo)
    goal_p = goal_q = None
    if args.goal is not None:
        g = np.asarray(args.goal, float)
        if not np.all(np.isfinite(g)):
            raise CliError("--goal must be finite numbers")
        goal_p, goal_q = g[:3], quat.as_quaternions(g[3:], "--goal orientation", tol=1e-2)
    skill = fit_skill(demo, args.method, n_basis=args.n_basis)
    ro = closed_loop(skill, speed=args.speed, hold=tuple(args.hold) if args.hold else None, goal_p=goal_p, goal_q=goal_q)
    write_demo_csv(args.out, ro.setpoints)
    print(f"{args.method}: {len(ro.setpoints)} set-points over {ro.setpoints.duration:.3f} s -> {args.out}")
    return 0


def _add_chamfer(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", required=True, help="output folder (results.json, results.md, PNGs)")
    p.add_argument("--quick", action="store_true", help="nominal and hold only")
    p.add_argument("--no-peer", action="store_true", help="skip movement_primitives")


def _run_chamfer(args: argparse.Namespace) -> int:
    from ..experiments.chamfer import results_markdown, run_chamfer

    payload = run_chamfer(args.out, quick=args.quick, with_peer=not args.no_peer)
    print(results_markdown(payload))
    print(f"written: {Path(args.out) / 'results.json'}")
    return 0


def _floats(text: str, what: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CliError(f"{what} must be comma-separated seconds, got {text!r}") from None
    if not values:
        raise CliError(f"{what} is empty")
    return values


def _add_demo_cuts(p: argparse.ArgumentParser) -> None:
    p.add_argument("bag", metavar="BAG", help="a demonstration bag (tool_pose, ft_sensor/wrench), or a demonstration CSV")
    p.add_argument("--out", required=True, help="output folder (demo_cuts.json)")
    p.add_argument("--starts", default="0,0.08,0.16,0.24,0.32,0.4",
                   help="seconds cut off the start, comma-separated (default 0 to 0.4 s in 8 ms control cycles x10)")
    p.add_argument("--ends", default="0", help="seconds cut off the end, comma-separated (default 0)")
    p.add_argument("--methods", default="geo,quat", help="comma-separated (default geo,quat)")
    p.add_argument("--contact-n", type=float, default=3.0, help="pressing threshold, N (default 3)")
    p.add_argument("--workers", type=int, default=1,
                   help="processes to run the cuts in (default 1); with more, set OPENBLAS_NUM_THREADS=1, or each "
                        "one's BLAS threads spread over every core too (2 workers on 2 cores: 10 s against 19 s, "
                        "one BLAS thread each)")


def _run_demo_cuts(args: argparse.Namespace) -> int:
    from ..experiments.demo_cuts import results_payload, run_demo_cuts, spread

    src = Path(args.bag)
    if not src.exists():
        raise CliError(f"{src}: no such bag or CSV")
    if src.suffix == ".csv":
        from ..io.csv_io import read_demo_csv
        demo = read_demo_csv(src)
    else:
        from ..io.bag_demo import read_demo_bag
        demo = read_demo_bag(src)
    starts, ends = _floats(args.starts, "--starts"), _floats(args.ends, "--ends")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    if args.workers < 1:
        raise CliError(f"--workers must be >= 1, got {args.workers}")
    results = run_demo_cuts(demo, starts, ends, methods, args.contact_n, args.workers)
    print(f"{'method':8s} {'start cut (s)':>13s} {'end cut (s)':>11s} {'ori max (deg)':>13s} {'ori RMS (deg)':>13s} "
          f"{'pos max (mm)':>12s}")
    for r in results:
        print(f"{r.method:8s} {r.start_s:13.3f} {r.end_s:11.3f} {r.ori_max_deg:13.2f} {r.ori_rms_deg:13.2f} "
              f"{r.pos_max_mm:12.2f}")
    for m, s in spread(results).items():
        print(f"{m}: max orientation error over {s['cuts']} cuts {s['min']:.2f}-{s['max']:.2f} deg "
              f"(median {s['median']:.2f})")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "demo_cuts.json").write_text(json.dumps(results_payload(results, str(src)), indent=2))
    print(f"written: {out / 'demo_cuts.json'}")
    return 0


def _add_bench_skill(p: argparse.ArgumentParser) -> None:
    p.add_argument("--steps", type=int, default=5000, help="steps per timing run")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default="bench_skill.json", help="JSON output file")


def _time_steps(setup, fn, n: int, repeats: int) -> list[float]:
    """Per-step cost (us) of each of ``repeats`` runs of ``fn(n)`` (``setup()`` untimed)."""
    out = []
    for _ in range(repeats):
        setup()
        t0 = time.perf_counter()
        fn(n)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return out


def _run_bench_skill(args: argparse.Namespace) -> int:
    from movement_primitives.dmp import CartesianDMP

    from ..core.craftsman import chamfer_demonstration
    from ..core.resample import resample_uniform_time
    from ..core.skill import SynchronizedSkill

    noisy, _ = chamfer_demonstration()
    t0 = time.perf_counter()
    skill = SynchronizedSkill.fit(noisy)
    fit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    skill.start()
    start_s = time.perf_counter() - t0

    def run_geo(n: int) -> None:
        sp = skill.step(skill.reference.p[0], skill.reference.q[0], 0.001)
        for _ in range(n):
            sp = skill.step(sp.p, sp.q, 0.001)

    def run_geo_fast(n: int) -> None:
        row = skill.fast_step(tuple(skill.reference.p[0]), tuple(skill.reference.q[0]), 0.001)
        for _ in range(n):
            row = skill.fast_step((row[0], row[1], row[2]), (row[3], row[4], row[5], row[6]), 0.001)

    d = resample_uniform_time(noisy, 200.0)
    tt = d.t - d.t[0]
    t0 = time.perf_counter()
    peer = CartesianDMP(execution_time=float(tt[-1]), dt=0.001, n_weights_per_dim=50)
    peer.imitate(tt, np.column_stack([d.p, d.q]))
    peer_fit_s = time.perf_counter() - t0

    def run_peer(n: int) -> None:
        y, yd = peer.start_y.copy(), np.zeros(6)
        for _ in range(n):
            y, yd = peer.step(y, yd)

    rows = {
        "geo SynchronizedSkill.step (arrays in/out)": _time_steps(skill.start, run_geo, args.steps, args.repeats),
        "geo SynchronizedSkill.fast_step (tuples, 1 kHz loop)": _time_steps(skill.start, run_geo_fast, args.steps, args.repeats),
        "peer movement_primitives CartesianDMP.step": _time_steps(peer.reset, run_peer, args.steps, args.repeats),
    }
    peer_med = statistics.median(rows["peer movement_primitives CartesianDMP.step"])
    result = {
        "machine": {"python": platform.python_version(), "cpu": platform.processor() or platform.machine()},
        "demo_samples": len(noisy),
        "fit_s": {"geo": fit_s, "geo_start": start_s, "peer": peer_fit_s},
        "step_us": {k: {"median": statistics.median(v), "min": min(v), "runs": v} for k, v in rows.items()},
        "target_us": 10.0,
    }
    print(f"{'step (us per call)':58s} {'median':>8s} {'min':>8s} {'vs peer':>8s}")
    for k, v in rows.items():
        med = statistics.median(v)
        print(f"{k:58s} {med:8.2f} {min(v):8.2f} {peer_med / med:7.1f}x")
    print(f"fit: geo {fit_s * 1e3:.0f} ms (+ start/integration {start_s * 1e3:.0f} ms), peer {peer_fit_s * 1e3:.0f} ms")
    Path(args.out).write_text(json.dumps(result, indent=2))
    print(f"written: {args.out}")
    return 0


COMMANDS = {
    "reproduce": Command("reproduce a demonstration CSV with a DMP method (closed loop, 1 kHz)", _add_reproduce, _run_reproduce),
}
EXPERIMENTS = {
    "chamfer": Command("the C-shaped chamfer experiment (paper Figs. 8-9): all methods, all scenarios", _add_chamfer, _run_chamfer),
    "demo-cuts": Command("how much each method's reproduction depends on where its demonstration was cut "
                         "(start and end trimmed by a few control cycles)", _add_demo_cuts, _run_demo_cuts),
}
BENCHES = {
    "skill": Command("online step cost of the synchronized skill vs movement_primitives CartesianDMP", _add_bench_skill, _run_bench_skill),
}
