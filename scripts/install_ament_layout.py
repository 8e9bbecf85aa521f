"""Give the venv the layout `ros2 run` and ament_index expect for the editable packages.

`pip install -e` installs neither data_files nor `lib/<package>/<executable>`; colcon would.
For each project package this writes into the prefix (the venv):
- share/ament_index/resource_index/packages/<package>  (the ament index marker)
- share/<package>/package.xml
- lib/<package>/<executable> for every console script of the package;
- bin/<command> for the user commands (millctl), which setup.cfg's script_dir (right for
  colcon: `ros2 run` looks in lib/<package>) would otherwise keep out of bin/.
Run with the venv's Python: `.venv/bin/python scripts/install_ament_layout.py`.
"""

from __future__ import annotations

import sys
from importlib.metadata import distribution
from pathlib import Path

PACKAGES = ("mill_common", "mill_plant", "mill_control", "mill_trajectory", "mill_bringup")
USER_COMMANDS = ("millctl",)
ROOT = Path(__file__).resolve().parents[1]


def _write_entry(exe: Path, pkg: str, module: str, func: str) -> None:
    exe.write_text(
        f"#!{sys.executable}\n"
        f"# entry point of {pkg} (written by scripts/install_ament_layout.py)\n"
        f"import sys\nfrom {module} import {func}\nsys.exit({func}())\n")
    exe.chmod(0o755)


def main() -> int:
    prefix = Path(sys.prefix)
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True, exist_ok=True)
    for pkg in PACKAGES:
        (index / pkg).write_text("")
        share = prefix / "share" / pkg
        share.mkdir(parents=True, exist_ok=True)
        (share / "package.xml").write_bytes((ROOT / "src" / pkg / "package.xml").read_bytes())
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
