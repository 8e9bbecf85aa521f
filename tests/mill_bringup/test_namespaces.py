"""Two complete graphs in one ROS domain, under /m1 and /m2, at once: no cross-talk (each
bag equals its own offline run, and the two runs differ)."""

from __future__ import annotations

import subprocess
from pathlib import Path

from mill_bag.bagio import compare_bags
from mill_common import contract as c
from mill_graph import graph

MILLCTL = str(graph.executable_path("mill_bringup", "millctl"))
TOPICS = [t.name for t in c.tick_topics(False)] + [c.SCENARIO.name]


def test_two_namespaced_graphs_in_one_domain_do_not_talk(tmp_path, scenario_file, domain_id):
    scns = {
        "m1": scenario_file("m1", extra="duration_s: 0.4\n"
                            "disturbance:\n  - {type: noise, rms_um: 1, bandwidth_hz: 40}\n"),
        "m2": scenario_file("m2", extra="duration_s: 0.4\n"
                            "disturbance:\n  - {type: sinusoid, amplitude_um: 3, "
                            "frequency_hz: 5}\n"),
    }
    for ns, scn in scns.items():
        off = subprocess.run([MILLCTL, "run", str(scn), "--mode", "offline", "--out",
                              str(tmp_path / f"off_{ns}"), "--no-plots"], capture_output=True,
                             text=True)
        assert off.returncode == 0, off.stderr
    runs = {ns: subprocess.Popen([MILLCTL, "run", str(scn), "--mode", "graph", "--namespace",
                                  f"/{ns}", "--out", str(tmp_path / ns), "--no-plots",
                                  "--domain-id", str(domain_id)], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
            for ns, scn in scns.items()}
    for ns, p in runs.items():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, (ns, err)
    for ns in runs:
        assert compare_bags(tmp_path / f"off_{ns}", tmp_path / ns, TOPICS) == [], ns
    assert compare_bags(tmp_path / "m1", tmp_path / "m2", [c.JOINT_STATES.name]) != []


def test_namespace_must_be_absolute(tmp_path, scenario_file):
    res = subprocess.run([MILLCTL, "run", str(scenario_file("ns")), "--mode", "graph",
                          "--namespace", "m1", "--out", str(tmp_path / "b")],
                         capture_output=True, text=True)
    assert res.returncode == 2
    assert res.stderr.strip().splitlines()[-1] == \
        "millctl: error: namespace must be absolute, e.g. /m1 (letters, digits, _), got 'm1'"
    assert not Path(tmp_path / "b").exists()
