"""Give the venv the layout `ros2 run` and ament_index expect for the editable packages.

`pip install -e` installs neither data_files nor `lib/<package>/<executable>`; colcon would.
For each project package this writes into the prefix (the venv), as
`colcon build --symlink-install` would:
- every data file its setup.py declares (`data_files`: the ament index marker
  share/ament_index/resource_index/packages/<package>, share/<package>/package.xml and the
  shipped files under share/<package>/: controllers, weights, machine models, scenarios,
  parts), as symlinks into src/, so edits show at once; dangling links of removed files go;
- lib/<package>/<executable> for every console script of the package;
- bin/<command> for the user commands (millctl), which setup.cfg's script_dir (right for
  colcon: `ros2 run` looks in lib/<package>) would otherwise keep out of bin/.
Run with the venv's Python: `.venv/bin/python scripts/install_ament_layout.py` (setup.sh
runs it on every call, so files added to a package are linked without a reinstall).
"""

from __future__ import annotations

import os
import runpy
import sys
from importlib.metadata import distribution
from pathlib import Path
from typing import Any

PACKAGES = ("mill_common", "mill_ros", "mill_plant", "mill_control", "mill_trajectory",
            "mill_live", "mill_bag", "mill_sim", "mill_graph", "mill_cli", "mill_bringup")
USER_COMMANDS = ("millctl",)
ROOT = Path(__file__).resolve().parents[1]


def _write_entry(exe: Path, pkg: str, module: str, func: str) -> None:
    exe.write_text(
        f"#!{sys.executable}\n"
        f"# entry point of {pkg} (written by scripts/install_ament_layout.py)\n"
        f"import sys\nfrom {module} import {func}\nsys.exit({func}())\n")
    exe.chmod(0o755)


def setup_kwargs(pkg_dir: Path) -> dict[str, Any]:
    """The keyword arguments the package's setup.py passes to setuptools.setup()."""
    import setuptools

    captured: dict[str, Any] = {}
    real, cwd = setuptools.setup, os.getcwd()
    setuptools.setup = lambda **kw: captured.update(kw)
    os.chdir(pkg_dir)
    try:
        runpy.run_path(str(pkg_dir / "setup.py"), run_name="__main__")
    finally:
        setuptools.setup = real
        os.chdir(cwd)
    return captured


def _link(target: Path, source: Path) -> None:
    target.parent.mkdir(parents=True, exist_ok=True)
    if target.is_symlink() or target.exists():
        if target.is_symlink() and target.resolve() == source.resolve():
            return
        target.unlink()
    target.symlink_to(source)


def _drop_dangling(share: Path) -> None:
    for dirpath, _dirs, files in os.walk(share):
        for f in files:
            p = Path(dirpath) / f
            if p.is_symlink() and not p.exists():
                p.unlink()


def main() -> int:
    prefix = Path(sys.prefix)
    for pkg in PACKAGES:
        pkg_dir = ROOT / "src" / pkg
        for dest, files in setup_kwargs(pkg_dir).get("data_files", []):
            for f in files:
                _link(prefix / dest / Path(f).name, pkg_dir / f)
        _drop_dangling(prefix / "share" / pkg)
        libdir = prefix / "lib" / pkg
        libdir.mkdir(parents=True, exist_ok=True)
        for ep in distribution(pkg).entry_points.select(group="console_scripts"):
            module, func = ep.value.split(":")
            _write_entry(libdir / ep.name, pkg, module, func)
            if ep.name in USER_COMMANDS:
                _write_entry(prefix / "bin" / ep.name, pkg, module, func)
    return 0


if __name__ == "__main__":
    sys.exit(main())
