"""Each package's package.xml declares exactly what its Python code imports:
a colcon build of a package and its declared dependencies runs, and nothing is declared
that no code uses. Imports anywhere in the package count (module level and in functions).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
# Python module -> rosdep key (ROS packages and the project's own are their own keys)
PYTHON_KEYS = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
               "matplotlib": "python3-matplotlib", "mpl_toolkits": "python3-matplotlib",
               "mcap": "python3-mcap",
               "rosbags": "python3-rosbags", "slycot": "python3-slycot",
               "control": "python3-control", "ruamel": "python3-ruamel.yaml",
               "foxglove": "python3-foxglove-sdk-pip"}
# Needed at run time without an import: files read from another package's share directory.
RUNTIME = {"mill_common": {"mill_msgs"}}  # contract.msg_dir reads mill_msgs' .msg files
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml")
                  if (p.parent / p.parent.name / "__init__.py").is_file())


def imported(pkg: str) -> set[str]:
    """rosdep keys of the modules `pkg` imports, itself and the standard library left out."""
    mods = set()
    for f in (SRC / pkg / pkg).rglob("*.py"):
        for n in ast.walk(ast.parse(f.read_text())):
            if isinstance(n, ast.Import):
                mods |= {a.name.split(".")[0] for a in n.names}
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                mods.add(n.module.split(".")[0])
    mods -= set(sys.stdlib_module_names) | {pkg, "__future__"}
    return {PYTHON_KEYS.get(m, m) for m in mods}


def declared(pkg: str) -> set[str]:
    text = (SRC / pkg / "package.xml").read_text()
    return set(re.findall(r"<(?:exec_depend|depend)>([^<]+)</", text))


def test_every_python_package_is_checked():
    assert {"mill_common", "mill_ros", "mill_plant", "mill_control", "mill_trajectory",
            "mill_live", "mill_bringup"} <= set(PACKAGES)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_matches_the_imports(pkg):
    need = imported(pkg) | RUNTIME.get(pkg, set())
    have = declared(pkg)
    assert sorted(need - have) == [], f"{pkg}: imported but not declared"
    assert sorted(have - need) == [], f"{pkg}: declared but never imported"


def test_the_packages_depend_on_each_other_without_a_cycle():
    """colcon refuses a dependency cycle: the project's packages form layers."""
    graph = {pkg: {d for d in declared(pkg) if d.startswith("mill_")} for pkg in PACKAGES}
    done: set[str] = set()
    while len(done) < len(graph):
        ready = [p for p, deps in graph.items() if p not in done and deps - {"mill_msgs"} <= done]
        assert ready, f"dependency cycle among {sorted(set(graph) - done)}"
        done |= set(ready)
