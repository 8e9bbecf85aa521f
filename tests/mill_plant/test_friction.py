"""Stick-slip friction (off by default) and drift disturbances."""

from __future__ import annotations

import numpy as np
import pytest

from mill_common.config import ConfigError
from mill_common.machine import Friction, load_machine_model
from mill_plant.disturbance import DisturbanceTable, Ramp
from mill_plant.sim import AxisPlant


def _x(friction=None):
    from dataclasses import replace

    return replace(load_machine_model().axes["x"], friction=friction)


def test_friction_is_off_by_default_and_sticks_below_static():
    assert all(a.friction is None for a in load_machine_model().axes.values())
    free, stuck = AxisPlant(_x(), 1000), AxisPlant(_x(Friction(0.5, 0.3)), 1000)
    for _ in range(200):
        free.apply(0.4)
        assert stuck.apply(0.4) == 0.0  # 0.4 V < 0.5 V static friction: no motion
    assert free.output() > 1e-5 and stuck.output() == 0.0


def test_breakaway_then_coulomb_friction_opposes_motion():
    p = AxisPlant(_x(Friction(0.5, 0.3)), 1000)
    assert p.apply(2.0) == pytest.approx(1.7)  # breaking away: command minus Coulomb
    for _ in range(50):
        u = p.apply(2.0)
    assert u == pytest.approx(1.7)  # moving forward: friction 0.3 V against the motion
    ref = AxisPlant(_x(), 1000)
    for _ in range(51):
        ref.apply(1.7)
    assert p.output() == pytest.approx(ref.output(), rel=1e-12)


def test_friction_file_syntax(tmp_path):
    from mill_common.machine import machine_model_path

    text = machine_model_path().read_text()
    line = "    friction: {static_v: 0.2, coulomb_v: 0.1}\n"
    ok = text.replace("    travel_max_mm: 25\n  y:", f"    travel_max_mm: 25\n{line}  y:", 1)
    p = tmp_path / "m.yaml"
    p.write_text(ok)
    assert load_machine_model(p).axes["x"].friction == Friction(0.2, 0.1, 1e-6)
    p.write_text(ok.replace("coulomb_v: 0.1", "coulomb_v: 0.3"))
    with pytest.raises(ConfigError, match="coulomb_v <= static_v"):
        load_machine_model(p)


def test_ramp_drift():
    t = DisturbanceTable([Ramp(1e-6, 0.5, ("y",))], 1000, 2000, seed=0)
    assert t.at(400) == (0.0, 0.0, 0.0)
    assert t.at(1500)[1] == pytest.approx(1e-6 * 1.0)
    assert np.all(t.array[:, 0] == 0.0)
