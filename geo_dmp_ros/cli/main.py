"""The ``geo-dmp`` command: offline work without ROS (reproduce, encode, plan, bag tools,
experiments, benchmarks) plus the ROS client ``grind``.

Each command module in :data:`COMMAND_MODULES` exposes up to three dicts mapping a name to a
:class:`Command`: ``COMMANDS`` (top level), ``EXPERIMENTS`` (``geo-dmp experiment NAME``) and
``BENCHES`` (``geo-dmp bench NAME``). Modules are imported only when their command runs, so a
command that needs no simulator or ROS never loads them.
"""
from __future__ import annotations

import argparse
import importlib
import sys
from dataclasses import dataclass
from typing import Callable, Sequence

from ..bench.output import BenchError

#: Modules under geo_dmp_ros.cli that contribute commands.
COMMAND_MODULES: tuple[str, ...] = ("skill_cmds", "sim_cmds", "surface_cmds", "bag_cmds", "node_cmds", "fault_cmds", "grind_cmds", "report_cmds", "cell_cmds", "coverage_cmds", "removal_cmds", "chamfer_cmds", "video_cmds")


@dataclass(frozen=True)
class Command:
    """One subcommand: ``add_args(parser)`` declares its options, ``run(args)`` returns an exit code."""

    help: str
    add_args: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


class CliError(Exception):
    """A user-facing error: printed as one line, exit code 2."""


def _collect() -> tuple[dict[str, Command], dict[str, Command], dict[str, Command]]:
    commands: dict[str, Command] = {}
    experiments: dict[str, Command] = {}
    benches: dict[str, Command] = {}
    for name in COMMAND_MODULES:
        mod = importlib.import_module(f"geo_dmp_ros.cli.{name}")
        commands.update(getattr(mod, "COMMANDS", {}))
        experiments.update(getattr(mod, "EXPERIMENTS", {}))
        benches.update(getattr(mod, "BENCHES", {}))
    return commands, experiments, benches


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The whole command line's parser; given the ``argv`` it will parse, only the command named
    there declares its options (some declarations import heavy modules for their defaults, and
    a short command such as ``geo-dmp grind`` should not pay for them)."""
    commands, experiments, benches = _collect()
    words = None if argv is None else [w for w in argv if not w.startswith("-")][:2]

    def wanted(*path: str) -> bool:
        return words is None or list(path) == words[:len(path)]

    parser = argparse.ArgumentParser(prog="geo-dmp", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, cmd in sorted(commands.items()):
        p = sub.add_parser(name, help=cmd.help, description=cmd.help)
        if wanted(name):
            cmd.add_args(p)
        p.set_defaults(_run=cmd.run)
    for group, table in (("experiment", experiments), ("bench", benches)):
        gp = sub.add_parser(group, help=f"run a {group}: {', '.join(sorted(table))}")
        gsub = gp.add_subparsers(dest="name", required=True, metavar="NAME")
        for name, cmd in sorted(table.items()):
            p = gsub.add_parser(name, help=cmd.help, description=cmd.help)
            if wanted(group, name):
                cmd.add_args(p)
            p.set_defaults(_run=cmd.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (CliError, BenchError, ValueError, FileNotFoundError, OSError) as exc:
        print(f"geo-dmp {args.command}: error: {exc}", file=sys.stderr)
        return 2


def console_main() -> int:
    """The ``geo-dmp`` program: :func:`main` under :func:`~geo_dmp_ros.tools.supervised_cli.run_supervised`
    (a grind's answer never waits on its ROS teardown)."""
    from ..tools.supervised_cli import run_supervised

    return run_supervised("geo-dmp", main)


if __name__ == "__main__":
    sys.exit(console_main())
