"""What every bench ends with: its table on stdout and its results as JSON, or a :class:`BenchError`."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Sequence


class BenchError(Exception):
    """A bench could not run or measure; the message says why (``geo-dmp`` prints it as one
    line, exit code 2, as it does a :class:`~geo_dmp_ros.cli.main.CliError`)."""


def print_rows(rows: Sequence[tuple[str, str, str]], value_width: int) -> None:
    """Print (name, value, verdict) rows, names padded to the longest, values to ``value_width``."""
    width = max(len(r[0]) for r in rows)
    for name, value, verdict in rows:
        print(f"{name:<{width}}  {value:<{value_width}} {verdict}")


def write_json(results: dict[str, Any], out: str | Path) -> None:
    """Write ``results`` (non-JSON numbers as floats) to ``out`` and say so."""
    Path(out).write_text(json.dumps(results, indent=2, default=float))
    print(f"wrote {out}")
