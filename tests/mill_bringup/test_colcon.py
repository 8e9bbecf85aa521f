"""A plain `colcon build` install runs the stack (README "With colcon").

Builds a clean copy of src/ with colcon into a temporary workspace, removes the copied
sources and the build tree (the install must stand alone), sources install/setup.bash in a
subprocess, starts hinf_axis from install/ with default parameters plus axis y, and runs
`millctl run thesis_hinf --mode graph` from the install for a short while.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("mill_msgs", "mill_common", "mill_ros", "mill_plant", "mill_control", "mill_trajectory",
            "mill_live", "mill_bag", "mill_sim", "mill_graph", "mill_cli", "mill_bringup")

pytestmark = pytest.mark.colcon


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _build_env() -> dict[str, str]:
    """The venv alone (what the README's commands set): no outer install, no old overlay."""
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("COLCON", "AMENT", "PYTHONPATH", "CMAKE_PREFIX_PATH"))}
    env.update(VIRTUAL_ENV=sys.prefix, AMENT_PREFIX_PATH=sys.prefix,
               PATH=f"{sys.prefix}/bin:{env.get('PATH', '')}")
    return env


def _sourced_env(ws: Path, base: dict[str, str]) -> dict[str, str]:
    """The environment after `. install/setup.bash` (it breaks under `set -u`)."""
    out = subprocess.run(["bash", "-c", "set +u; . install/setup.bash && env -0"], cwd=ws,
                         env=base, capture_output=True, check=True)
    return dict(item.split("=", 1) for item in out.stdout.decode().split("\0") if "=" in item)


@pytest.fixture(scope="module")
def colcon_install(tmp_path_factory) -> tuple[Path, dict[str, str]]:
    ws = tmp_path_factory.mktemp("colcon_ws")
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build", "install", "log")
    for pkg in PACKAGES:
        shutil.copytree(ROOT / "src" / pkg, ws / "src" / pkg, ignore=ignore)
    env = _build_env()
    t0 = time.monotonic()
    res = subprocess.run(["colcon", "build", "--event-handlers", "console_cohesion-"],
                         cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    build_s = time.monotonic() - t0
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    print(f"colcon build of {len(PACKAGES)} packages: {build_s:.1f} s")
    shutil.rmtree(ws / "src")
    shutil.rmtree(ws / "build")
    return ws, _sourced_env(ws, env)


def test_install_holds_every_package_and_shipped_file(colcon_install):
    ws, env = colcon_install
    for pkg in PACKAGES:
        assert (ws / "install" / pkg / "share" / pkg / "package.xml").is_file()
        for sub in ("config", "scenarios", "parts", "layouts"):
            src = ROOT / "src" / pkg / sub
            for f in src.rglob("*") if src.is_dir() else ():
                if f.is_file():
                    rel = f.relative_to(ROOT / "src" / pkg)
                    assert (ws / "install" / pkg / "share" / pkg / rel).read_bytes() == \
                        f.read_bytes(), rel
    probe = ("import mill_control.hinf as h, mill_graph.graph as g; "
             "print(h.__file__); print(h.shipped_controller_path('published_hinf')); "
             "print(g.executable_path('mill_bringup', 'millctl'))")
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                         text=True, check=True).stdout.split()
    assert all(p.startswith(str(ws / "install")) for p in out), out


def test_hinf_axis_from_the_install_starts_with_defaults_and_axis_y(colcon_install,
                                                                    domain_id):
    ws, env = colcon_install
    env = {**env, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    exe = ws / "install" / "mill_control" / "lib" / "mill_control" / "hinf_axis"
    node = subprocess.Popen([str(exe), "--ros-args", "-p", "axis:=y"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        probe = (
            "import time, rclpy\n"
            "rclpy.init()\n"
            "n = rclpy.create_node('colcon_probe')\n"
            "end = time.monotonic() + 20\n"
            "while time.monotonic() < end and n.count_publishers('/mill/y/command') < 1:\n"
            "    rclpy.spin_once(n, timeout_sec=0.1)\n"
            "print(n.count_publishers('/mill/y/command'))\n")
        out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                             text=True, timeout=60)
        assert node.poll() is None, node.communicate()[0]
        assert out.stdout.strip() == "1", out.stdout + out.stderr
    finally:
        node.send_signal(signal.SIGINT)
        log = node.communicate(timeout=20)[0]
    assert node.returncode == 0, log
    assert "error" not in log.lower(), log


def test_millctl_run_graph_from_the_install(colcon_install, domain_id, tmp_path):
    ws, env = colcon_install
    millctl = ws / "install" / "mill_bringup" / "lib" / "mill_bringup" / "millctl"
    # SIGINT as from a terminal: its default action even where this test's shell ignores it
    # (a background job's children inherit SIGINT ignored)
    proc = subprocess.Popen([str(millctl), "run", "thesis_hinf", "--mode", "graph",
                             "--no-plots", "--domain-id", str(domain_id)], cwd=tmp_path,
                            env=env, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)
    lines = []
    try:
        assert proc.stderr is not None
        end = time.monotonic() + 90
        for line in proc.stderr:  # progress lines: "thesis_hinf:   9% (1023/10239 ticks)"
            lines.append(line)
            m = re.search(r"\((\d+)/\d+ ticks", line)
            if m and int(m.group(1)) >= 2000 or time.monotonic() > end:
                break
    finally:
        proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=30)
    log = "".join(lines) + rest
    assert "thesis_hinf: 10239 ticks at 1000 Hz, hinf controller, mode graph" in log, log
    assert any("2046/10239 ticks" in ln for ln in lines), log
    assert proc.returncode == 130 and "millctl: interrupted" in log, log
    assert "Traceback" not in log
