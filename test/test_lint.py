"""The suite runs the project's linter (ruff, configured in ruff.toml): the package and the tests
stay clean."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_is_clean() -> None:
    res = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "geo_dmp_ros", "test"],
                         cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "All checks passed" in res.stdout


def test_ruff_finds_what_it_is_configured_for(tmp_path: Path) -> None:
    """The configuration is the one in ruff.toml and it does report an unused import."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n")
    res = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--config", str(ROOT / "ruff.toml"),
                          str(bad)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert res.returncode == 1 and "F401" in res.stdout, res.stdout + res.stderr
