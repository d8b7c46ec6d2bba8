"""The jobs file of ``geo-dmp grind --jobs`` (ROS-free): what it accepts and the errors it gives.
The jobs run in a cell in test_coverage.py."""
from __future__ import annotations

import subprocess
import sys

import pytest

from geo_dmp_ros.clients.grind_jobs import GrindJob, parse_jobs

GOOD = """
# name  kind   start              goal               options
encode  call   /surface_encoder/encode                timeout=300
across  grind  0.57 0.05 0.2335   0.72 0.05 0.2300
field   cover  0.675 -0.12 0.2078 0.675 0.12 0.2078  width=0.045 step_over=0.015 force=field  # the band
whole   cover
"""


def test_a_jobs_file_gives_its_jobs_in_order():
    jobs = parse_jobs(GOOD)
    assert jobs == [
        GrindJob("encode", "call", service="/surface_encoder/encode", timeout=300.0),
        GrindJob("across", "grind", (0.57, 0.05, 0.2335), (0.72, 0.05, 0.23)),
        GrindJob("field", "cover", (0.675, -0.12, 0.2078), (0.675, 0.12, 0.2078), width=0.045, step_over=0.015,
                 force="field"),
        GrindJob("whole", "cover", None, None),
    ]


@pytest.mark.parametrize("text, says", [
    ("", "no jobs"),
    ("# only a comment\n\n", "no jobs"),
    ("across\n", "jobs:1: a job needs a name and a kind"),
    ("across mill 0 0 0 1 1 1\n", "unknown kind 'mill'"),
    ("a/b grind 0 0 0 1 1 1\n", "job name 'a/b'"),
    ("a grind 0 0 0 1 1 1\na cover\n", "jobs:2: job name 'a' used twice"),
    ("a grind 0 0 0\n", "grind a needs a start and a goal (six numbers, m), got 3"),
    ("a grind\n", "got 0 numbers"),
    ("a cover 0 0 0 1\n", "cover a needs a start and a goal or neither, got 4"),
    ("a grind 0 0 zero 1 1 1\n", "must be numbers (m)"),
    ("a grind 0 0 nan 1 1 1\n", "must be finite"),
    ("a grind 0 0 0 1 1 1 width=0.1\n", "grind a takes no options"),
    ("a cover speed=2\n", "unknown option 'speed'"),
    ("a cover 0 0 0 1 1 1 width=wide\n", "width must be a number"),
    ("e call\n", "call e needs one service name"),
    ("e call surface_encoder/encode\n", "call e needs one service name"),
    ("e call /a /b\n", "call e needs one service name"),
    ("e call /surface_encoder/encode width=1\n", "unknown option 'width' for call"),
    ("e call /surface_encoder/encode timeout=0\n", "timeout must be > 0 s"),
    ("a cover step_over=-0.01\n", "step_over must be >= 0"),
    ("a cover width=0.03\n", "width needs a start and a goal"),
])
def test_a_bad_jobs_file_names_its_line_and_what_is_wrong(text, says):
    with pytest.raises(ValueError) as err:
        parse_jobs(text, "jobs")
    assert says in str(err.value)


def test_the_command_refuses_a_bad_file_before_touching_ros(tmp_path):
    bad = tmp_path / "jobs.txt"
    bad.write_text("across grind 0 0 0\n")
    run = [sys.executable, "-m", "geo_dmp_ros.cli.main", "grind", "--jobs"]
    out = subprocess.run([*run, str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and f"{bad}:1: grind across needs a start and a goal" in out.stderr, out.stderr
    out = subprocess.run([*run, str(tmp_path / "missing.txt")], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "cannot read the jobs file" in out.stderr, out.stderr
    # Each job's ends and options come from its line: the single-grind flags are refused with it.
    out = subprocess.run([*run, str(bad), "--coverage", "--width", "0.1"], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "not --coverage, --width" in out.stderr, out.stderr
