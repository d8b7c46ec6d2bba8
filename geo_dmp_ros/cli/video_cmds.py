"""``geo-dmp video``: an MP4 of an executed grind, rendered from its bag's ground truth with
MuJoCo offscreen (``MUJOCO_GL=egl``)::

    geo-dmp video grinds/diagonal --part coated --out diagonal.mp4
    geo-dmp video grinds/geo --part chamfer --camera cell --speed 2 --start 5 --end 25 --out geo.mp4

The arm follows the recorded ``joint_states``; the measured normal force is drawn as a magenta
arrow beside the tool (5 mm/N), the executed path in contact as an amber line, the set-points'
path faintly in blue, and on the coated part the coating is ground away as the video goes
(Preston's law, as ``geo-dmp removal``). See :mod:`geo_dmp_ros.experiments.grind_video`.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .main import CliError, Command


def _size(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m:
        raise CliError(f"--size must be WIDTHxHEIGHT in pixels (e.g. 480x360), got {text!r}")
    return int(m.group(1)), int(m.group(2))


def _add(p: argparse.ArgumentParser) -> None:
    from ..core.removal import DEFAULT_CONTACT_N
    from ..experiments.grind_video import ARROW_MM_PER_N, CAMERAS, QUALITIES
    from ..core.parts import PART_NAMES

    p.add_argument("bag", metavar="BAG", help="an execution bag (folder or .mcap) with the simulator's ground truth: "
                   "joint_states, sim/tool_pose, ft_sensor/wrench")
    p.add_argument("--out", required=True, help="the MP4 to write")
    p.add_argument("--part", required=True, help=f"the part the grind ran on ({'|'.join(PART_NAMES)})")
    p.add_argument("--tool", default=None, help="disc|pen (default: pen on the chamfer, disc otherwise, as cell_up.sh)")
    p.add_argument("--fps", type=float, default=15.0, help="frames per second (default 15)")
    p.add_argument("--size", default="480x360", help="frame size WIDTHxHEIGHT, even (default 480x360, at most 1280x960)")
    p.add_argument("--camera", default="closeup", help=f"{'|'.join(CAMERAS)} (default closeup: tool and part; cell: the whole arm)")
    p.add_argument("--speed", type=float, default=1.0, help="playback speed, bag seconds per video second (default 1)")
    p.add_argument("--start", type=float, default=None, help="first bag time to show, s from the first ground-truth message")
    p.add_argument("--end", type=float, default=None, help="last bag time to show, s")
    p.add_argument("--quality", default="fast", help=f"{'|'.join(QUALITIES)}: fast (default) draws no shadows and no multisampling, high "
                   "(shadows and 4x multisampling, as `geo-dmp` renders stills: five to eight times slower on a software GL)")
    p.add_argument("--no-coating", action="store_true", help="on the coated part, do not grind the coating away")
    p.add_argument("--no-setpoints", action="store_true", help="do not draw the set-points' path")
    p.add_argument("--mm-per-n", type=float, default=ARROW_MM_PER_N, help=f"force arrow length, mm/N (default {ARROW_MM_PER_N:g})")
    p.add_argument("--contact-n", type=float, default=DEFAULT_CONTACT_N,
                   help=f"the path is drawn (and the coating ground) where the tool presses with this much, N "
                        f"(default {DEFAULT_CONTACT_N:g})")


def _run(args: argparse.Namespace) -> int:
    from ..experiments import grind_video as gv

    width, height = _size(args.size)
    out = Path(args.out)
    if out.suffix.lower() != ".mp4":
        raise CliError(f"--out must name an .mp4 file, got {args.out!r}")
    if out.is_dir():
        raise CliError(f"--out {args.out} is a folder; name the .mp4 file")
    tool = args.tool or gv.default_tool(args.part)
    opts = gv.VideoOptions(part=args.part, tool=tool, fps=args.fps, width=width, height=height, camera=args.camera,
                           speed=args.speed, start=args.start, end=args.end, coating=not args.no_coating,
                           quality=args.quality, setpoints=not args.no_setpoints, mm_per_n=args.mm_per_n,
                           contact_n=args.contact_n)
    try:
        opts.check()
    except ValueError as exc:
        raise CliError(str(exc)) from None
    def progress(done: int, total: int) -> None:
        if sys.stderr.isatty() and (done % 25 == 0 or done == total):
            print(f"\r  frame {done}/{total}", end="" if done < total else "\n", file=sys.stderr, flush=True)

    from ..sim.render import RenderUnavailable

    try:
        res = gv.write_video(args.bag, out, opts, progress)  # no ground truth: fails naming the topics
    except RenderUnavailable as exc:
        raise CliError(str(exc)) from None
    video_s = res.frames / res.fps
    extra = f"; coating ground by then: {res.removed_mm3:.0f} mm^3" if res.coating else ""
    print(f"{res.path}: {res.frames} frames, {video_s:.1f} s at {res.fps:g} fps, {width}x{height}, camera {opts.camera}, "
          f"bag {res.window[0]:.2f}-{res.window[1]:.2f} s ({res.clock}) at {res.speed:g}x; {opts.part}, {opts.tool}; "
          f"largest force shown {res.max_fn:.1f} N{extra}")
    size_mb = res.path.stat().st_size / 1e6
    print(f"read the bag in {res.read_s:.1f} s, rendered and encoded in {res.render_s:.1f} s "
          f"({1e3 * res.render_s / max(res.frames, 1):.0f} ms a frame); {size_mb:.2f} MB")
    return 0


COMMANDS = {"video": Command("an MP4 of an executed grind from its bag's ground truth (MuJoCo offscreen): the arm, "
                             "the measured force as an arrow, the executed path, the coating ground away", _add, _run)}
