"""config_paths: the installed share directory when ament_index finds the package there, the
source tree otherwise (what runs from this checkout's editable install)."""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

from geo_dmp_ros import config_paths
from geo_dmp_ros.config_paths import SOURCE_TREE, config_dir, config_file


def _fake_prefix(root: Path, with_config: bool) -> Path:
    """An install prefix in which ament_index finds geo_dmp_ros (its marker file), with or
    without ``share/geo_dmp_ros/config``."""
    (root / "share/ament_index/resource_index/packages").mkdir(parents=True)
    (root / "share/ament_index/resource_index/packages/geo_dmp_ros").write_text("")
    (root / "share/geo_dmp_ros").mkdir(parents=True)
    if with_config:
        (root / "share/geo_dmp_ros/config").mkdir()
        (root / "share/geo_dmp_ros/config/sim_bridge.yaml").write_text("sim_bridge: {}\n")
    return root


def test_source_tree_fallback_without_ament_index(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ament_index_python", None)  # import fails
    monkeypatch.setitem(sys.modules, "ament_index_python.packages", None)
    assert config_dir() == SOURCE_TREE / "config"
    assert config_file("sim_bridge.yaml").is_file()
    assert config_file("impedance_controller.yaml") == SOURCE_TREE / "config/impedance_controller.yaml"


def test_source_tree_fallback_when_not_installed(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    pytest.importorskip("ament_index_python")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path))  # a prefix without the package
    assert config_dir() == SOURCE_TREE / "config"
    monkeypatch.delenv("AMENT_PREFIX_PATH")  # no prefix at all
    assert config_dir() == SOURCE_TREE / "config"
    prefix = _fake_prefix(tmp_path / "no_config", with_config=False)  # installed, but no config/
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert config_dir() == SOURCE_TREE / "config"


def test_installed_share_directory_first(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    pytest.importorskip("ament_index_python")
    prefix = _fake_prefix(tmp_path / "install", with_config=True)
    monkeypatch.setenv("AMENT_PREFIX_PATH", f"{prefix}:{tmp_path / 'elsewhere'}")
    assert config_dir() == prefix / "share/geo_dmp_ros/config"
    assert config_file("sim_bridge.yaml").read_text() == "sim_bridge: {}\n"


def test_source_tree_is_the_checkout() -> None:
    assert (SOURCE_TREE / "geo_dmp_ros" / "config_paths.py").resolve() == Path(config_paths.__file__).resolve()
    assert (SOURCE_TREE / "setup.py").is_file()
