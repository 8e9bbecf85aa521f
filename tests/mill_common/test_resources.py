"""Shipped files are found through the ament index, and every one of them is installed."""

from __future__ import annotations

from pathlib import Path

import pytest
from ament_index_python.packages import get_package_share_directory

from mill_common.config import ConfigError
from mill_common.resources import shipped_file

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("mill_common", "mill_ros", "mill_plant", "mill_control", "mill_trajectory",
            "mill_bag", "mill_sim", "mill_graph", "mill_cli", "mill_bringup")
DATA_DIRS = ("config", "scenarios", "parts")


def _shipped(pkg: str) -> list[Path]:
    base = ROOT / "src" / pkg
    return sorted(f.relative_to(base) for d in DATA_DIRS if (base / d).is_dir()
                  for f in (base / d).rglob("*") if f.is_file())


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_shipped_file_is_in_the_share_directory(pkg):
    share = Path(get_package_share_directory(pkg))
    assert (share / "package.xml").read_bytes() == (ROOT / "src" / pkg / "package.xml").read_bytes()
    for rel in _shipped(pkg):
        assert (share / rel).read_bytes() == (ROOT / "src" / pkg / rel).read_bytes(), rel


@pytest.mark.parametrize("pkg, sub, name", [
    ("mill_control", "config/controllers", "published_hinf"),
    ("mill_control", "config/weights", "thesis_weights"),
    ("mill_common", "config", "machine_default"),
    ("mill_bringup", "scenarios", "thesis_hinf"),
])
def test_names_resolve_in_the_ament_share_directory(pkg, sub, name):
    p = shipped_file(pkg, sub, name, "file")
    assert p == Path(get_package_share_directory(pkg)) / sub / f"{name}.yaml"
    assert shipped_file(pkg, sub, f"{name}.yaml", "file") == p


def test_unknown_name_lists_what_is_shipped():
    with pytest.raises(ConfigError, match=r"unknown controller file .nope. \(shipped: .*"
                                          r"published_hinf"):
        shipped_file("mill_control", "config/controllers", "nope", "controller file")
