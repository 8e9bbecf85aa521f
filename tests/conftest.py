"""Test-wide settings and fixtures: one BLAS thread everywhere; each test that starts nodes
gets its own ROS domain."""

from __future__ import annotations

import itertools
import os
import sys

import pytest

# One BLAS thread for the whole suite and every process it starts (they inherit the
# environment), set before anything imports numpy: OpenBLAS reads the count once, at load.
# A fit's last digits can depend on the threads' summation order (see test_ident_effects.py);
# the machine's OPENBLAS_CORETYPE and OPENBLAS_L2_SIZE are left as they are.
os.environ["OPENBLAS_NUM_THREADS"] = "1"
os.environ["OMP_NUM_THREADS"] = "1"
# What `. .venv/bin/activate` sets: the venv is the ament prefix of the project's packages.
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

_counter = itertools.count()


@pytest.fixture(scope="session", autouse=True)
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """The project's cache (gate verdicts, message definitions) in a fresh directory for
    the session, inherited by every millctl started: tests never see a user's cache."""
    os.environ["MILL_CACHE_DIR"] = str(tmp_path_factory.mktemp("mill-cache"))


@pytest.fixture(scope="session", autouse=True)
def _fastdds_shm_cleanup():
    """At the session's end, remove the Fast DDS shared-memory segments that killed nodes
    (the tests' SIGKILLs) left in /dev/shm; live processes' are never touched."""
    yield
    from mill_ros.fastdds_shm import clean_segments

    clean_segments()


@pytest.fixture
def domain_id() -> int:
    """A ROS domain id in 10..99 for this test (distinct within a run, pid-salted across
    runs); node processes get it through `--domain-id` / graph.ros_env, which also sets
    localhost-only discovery."""
    return 10 + (os.getpid() * 7 + next(_counter)) % 90


@pytest.fixture
def ros_context(domain_id, monkeypatch):
    """An rclpy context of its own in this test's ROS domain, localhost-only discovery."""
    import rclpy

    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = rclpy.context.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


@pytest.fixture(scope="session")
def gated():
    """`gated(name)`: the stability gate of a shipped scenario (`ScenarioGate`), computed once
    per session and shared by the tests that read its figures (read only)."""
    from mill_sim.scenario import load_scenario
    from mill_sim.scenario_gate import gate_scenario

    cache: dict[str, object] = {}

    def gate(name: str):
        if name not in cache:
            cache[name] = gate_scenario(load_scenario(name))
        return cache[name]

    return gate
