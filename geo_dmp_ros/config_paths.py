"""Where the package's configuration files are: the installed share directory, else the source tree.

A colcon or ament install puts ``config/*.yaml`` into ``share/geo_dmp_ros/config`` (see
``setup.py``); the editable install of ``scripts/setup.sh`` does not, so from a source
checkout the files are read where they are in the repository.
"""
from __future__ import annotations

from pathlib import Path

PACKAGE = "geo_dmp_ros"
#: The repository root of a source checkout (holds ``config/`` and ``bags/``).
SOURCE_TREE = Path(__file__).resolve().parents[1]


def config_dir() -> Path:
    """``<share>/geo_dmp_ros/config`` when ament_index_python is importable and the package is
    installed with that folder, else ``config/`` of the source tree."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    except ImportError:
        return SOURCE_TREE / "config"
    try:
        installed = Path(get_package_share_directory(PACKAGE, print_warning=False)) / "config"
    except (PackageNotFoundError, ValueError, OSError):  # not installed, or no AMENT_PREFIX_PATH
        return SOURCE_TREE / "config"
    return installed if installed.is_dir() else SOURCE_TREE / "config"


def config_file(name: str) -> Path:
    """``config_dir() / name``, e.g. ``config_file("sim_bridge.yaml")``."""
    return config_dir() / name
