"""The ``geo-dmp`` parser declares only the command being run: a short client such as ``geo-dmp
grind`` (started once per grind by the scripts) must not import what other commands need for
their defaults (scipy.signal alone took ~1 s, the whole start-up 1.75 s against 0.25 s now)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from geo_dmp_ros.cli.main import build_parser

HEAVY = ("scipy.signal", "geo_dmp_ros.experiments.grind_video", "matplotlib")


def _modules_after(args: list[str]) -> set[str]:
    code = ("import sys\nfrom geo_dmp_ros.cli.main import main\n"
            f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n"
            "print('\\n'.join(sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    return set(out.stdout.split())


@pytest.mark.parametrize("args", [["grind", "--help"], ["--help"], ["bench", "--help"]])
def test_a_short_command_imports_nothing_heavy(args):
    loaded = _modules_after(args)
    assert not loaded & set(HEAVY), sorted(loaded & set(HEAVY))


def test_the_chosen_command_gets_its_options_and_the_full_parser_has_all():
    args = build_parser(["video", "b", "--out", "o.mp4", "--part", "coated"]).parse_args(
        ["video", "b", "--out", "o.mp4", "--part", "coated"])
    assert args.camera == "closeup" and args.speed == 1.0
    # Another command's options are not declared when it is not the one parsed ...
    with pytest.raises(SystemExit):
        build_parser(["grind"]).parse_args(["video", "b", "--out", "o.mp4", "--part", "coated"])
    # ... and all of them are without argv (documentation, completion).
    full = build_parser()
    assert full.parse_args(["grind", "--coverage", "--record"]).record is True
    assert full.parse_args(["bench", "cell", "--runs", "2"]).runs == 2
    assert build_parser(["bench", "cell"]).parse_args(["bench", "cell", "--runs", "3"]).runs == 3
