"""The project's graph with a stopwatch on the plant (helper of graph_ticks.py).

`install_plant_timer(path)` wraps `PlantIO._sample` (one `time.monotonic()` per tick) to
note the monotonic time of the first sample (tick 0, right after the graph is connected) and
of the call after the last command (when the plant is done), and writes
{"ticks", "first_s", "last_s"} to `path` at that moment (composed: see
`install_plant_timer`). Nothing else is changed.

    .venv/bin/python benchmarks/project_run.py plant TIMING --ros-args ...
        the plant_sim executable (as `lib/mill_plant/plant_sim` runs it), timed
    .venv/bin/python benchmarks/project_run.py composed TIMING SCENARIO BAGDIR DOMAIN [realtime]
        `mill_graph.graph.run_composed` of the scenario's plan (all nodes in this process)
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any


def install_plant_timer(path: str, recorder: bool = False) -> None:
    """Time the plant's samples; with `recorder`, the recorder's last message ends it too.

    In one process the executor stops as soon as the recorder holds every tick, which can be
    before the plant's callback for the last commands has run: there the end is whichever of
    the two sees the last tick's commands first (adjacent events of the one executor).
    """
    from mill_plant.plant_io import PlantIO

    state: dict[str, Any] = {"first": None, "written": False}

    def finish(ticks: int, now: float) -> None:
        state["written"] = True
        tmp = f"{path}.part"
        with open(tmp, "w") as fh:
            json.dump({"ticks": ticks, "first_s": state["first"], "last_s": now}, fh)
        os.replace(tmp, path)

    sample = PlantIO._sample

    def timed_sample(self) -> None:
        now = time.monotonic()
        if state["first"] is None:
            state["first"] = now
        sample(self)
        m = self.machine  # the role object (mill_plant.machine_side.MachineSide)
        if m.done and not state["written"]:
            finish(m.k, now)

    setattr(PlantIO, "_sample", timed_sample)  # noqa: B010 (instrumenting a method)
    if not recorder:
        return
    from mill_bag.recorder_node import RecorderNode

    on_raw = RecorderNode.on_raw

    def timed_on_raw(self, topic: str, data, stamped: bool) -> None:
        now = time.monotonic()
        on_raw(self, topic, data, stamped)
        if self.finished and not state["written"] and state["first"] is not None:
            finish(self.expected, now)

    setattr(RecorderNode, "on_raw", timed_on_raw)  # noqa: B010 (instrumenting a method)


def main(argv: list[str]) -> int:
    if len(argv) < 3 or argv[1] not in ("plant", "composed"):
        print(__doc__, file=sys.stderr)
        return 2
    role, timing = argv[1], argv[2]
    install_plant_timer(timing, recorder=role == "composed")
    if role == "plant":
        from mill_plant.plant_sim_node import main as plant_main

        sys.argv = [argv[0], *argv[3:]]
        return plant_main()
    from mill_graph.graph import plan, run_composed
    from mill_sim.scenario import load_scenario

    scenario, bag, domain = argv[3], Path(argv[4]), int(argv[5])
    realtime = argv[6:7] == ["realtime"]
    scn = load_scenario(scenario)
    nodes = plan(scn, bag, realtime=realtime, stats_file=bag.parent / "plant_stats.json")
    run_composed(nodes, timeout_s=120.0 + scn.n_ticks / 50.0, domain_id=domain)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
