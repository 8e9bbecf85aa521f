"""Excited: the excitation of tick k enters the law like a feedforward, before the clamp."""

from __future__ import annotations

import numpy as np
import pytest

from mill_control.excited import Excited
from mill_control.pid import PidController, PidGains

P = PidGains(kp=2.0, ki=0.0, kd=0.0, n=100.0)  # u = 2 V/m * e


def test_the_excitation_of_each_tick_is_added_then_zero_after_the_table():
    x = np.array([0.5, -0.25, 1.0])
    law = Excited(PidController(P, 1000.0, limit_v=10.0), x)
    got = [law.step(0.1, 0.01) for _ in range(5)]
    want = [0.2 + 0.01 + 0.5, 0.2 + 0.01 - 0.25, 0.2 + 0.01 + 1.0, 0.2 + 0.01, 0.2 + 0.01]
    assert [u for u, _ in got] == pytest.approx(want, rel=1e-15)
    assert not any(s for _, s in got)


def test_the_clamp_applies_to_law_plus_excitation():
    law = Excited(PidController(P, 1000.0, limit_v=1.0), [3.0, -3.0])
    assert law.step(0.0) == (1.0, True)
    assert law.step(0.0) == (-1.0, True)
    assert law.step(0.0) == (0.0, False)


def test_reset_restarts_the_table_and_the_law():
    pid = PidGains(kp=0.0, ki=1000.0, kd=0.0, n=100.0)  # integrates: ki T = 1 V/m per tick
    law = Excited(PidController(pid, 1000.0), [0.5, 0.0])
    first = [law.step(1.0)[0] for _ in range(3)]
    law.reset()
    assert [law.step(1.0)[0] for _ in range(3)] == first == [1.5, 2.0, 3.0]
