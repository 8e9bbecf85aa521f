"""Tests for the hardware backends (mill_plant.backends)."""

import math

import numpy as np
import pytest

from mill_common.machine import load_machine_model
from mill_plant.backends import BACKENDS, Backend, SimBackend, make_backend
from mill_plant.disturbance import DisturbanceTable, Noise, Sinusoid
from mill_plant.sim import MachineSim

MODEL = load_machine_model()
RATE = 1000.0
N = 500
XYZ = ("x", "y", "z")


def disturbance(n: int = N) -> DisturbanceTable:
    terms = [Sinusoid(20e-6, 75.0, 0.3, XYZ), Noise(1e-6, 200.0, XYZ)]
    return DisturbanceTable(terms, RATE, n, seed=3)


def quiet(n: int = N) -> DisturbanceTable:
    return DisturbanceTable([], RATE, n, seed=0)


def varied_commands(n: int = N) -> list[tuple[float, float, float]]:
    """Random (beyond the +-10 V limit), steps, a sine, zeros and a negative ramp."""
    rng = np.random.default_rng(11)
    out = []
    for k in range(n):
        phase = k // 100
        if phase == 0:
            u = rng.uniform(-14.0, 14.0, 3)
        elif phase == 1:
            u = np.array([2.5, -1.0, 0.5]) * (1 if (k // 10) % 2 else -1)
        elif phase == 2:
            u = 4.0 * np.sin(2 * math.pi * 7.0 * k / RATE + np.array([0.0, 1.0, 2.0]))
        elif phase == 3:
            u = np.zeros(3)
        else:
            u = -0.05 * (k - 400) * np.ones(3)
        out.append(tuple(float(v) for v in u))
    return out


def active(sim: MachineSim) -> SimBackend:
    b = SimBackend(sim)
    b.open({})
    b.enable_amplifiers()
    b.release_brake()
    return b


def states(sim: MachineSim) -> list[list[float]]:
    return [p._stepper.state() for p in sim.axes]


@pytest.mark.parametrize("delay", [0, 1])
def test_sim_backend_equals_machine_sim_bit_for_bit(delay):
    ref = MachineSim(MODEL, RATE, disturbance(), delay_ticks=delay)
    b = active(MachineSim(MODEL, RATE, disturbance(), delay_ticks=delay))
    for k, u in enumerate(varied_commands()):
        m = ref.measure(k)
        assert b.read_encoders(k) == m.measured
        assert b.ground_truth(k) == (m.true, m.disturbance)
        applied = ref.apply(u)
        b.write_commands(k, u)
        assert b.last_applied == applied
    assert states(b.sim) == states(ref)
    assert b.read_encoders(N) == ref.measure(N).measured
    # the run really moved the axes and hit the clamp
    assert max(abs(v) for v in ref.measure(N).true) > 1e-6
    assert b.ground_truth(N - 1) is None


def test_missed_write_holds_the_previous_commands():
    ref = MachineSim(MODEL, RATE, disturbance())
    b = active(MachineSim(MODEL, RATE, disturbance()))
    missed = (20, 21, 40)  # no write in these ticks: the DAC keeps the last value
    last = (0.0, 0.0, 0.0)
    for k, u in enumerate(varied_commands(60)):
        m = ref.measure(k)
        assert b.read_encoders(k) == m.measured
        if k in missed:
            ref.apply(last)
        else:
            ref.apply(u)
            b.write_commands(k, u)
            last = u
    assert states(b.sim) == states(ref)


def test_writing_a_tick_twice_raises_and_goes_safe():
    b = active(MachineSim(MODEL, RATE, quiet()))
    b.read_encoders(0)
    b.write_commands(0, (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="tick 0 was already written"):
        b.write_commands(0, (1.0, 1.0, 1.0))
    assert not b.amplifiers_enabled and b.brake_engaged
    with pytest.raises(ValueError, match="in the past"):
        b.read_encoders(0)


def test_fail_safe_state_on_construction_open_and_close():
    b = SimBackend(MachineSim(MODEL, RATE, quiet()))
    assert not b.amplifiers_enabled and b.brake_engaged
    with pytest.raises(RuntimeError, match="not open"):
        b.read_encoders(0)
    with pytest.raises(RuntimeError, match="not open"):
        b.enable_amplifiers()
    b.open()
    assert not b.amplifiers_enabled and b.brake_engaged
    with pytest.raises(RuntimeError, match="already open"):
        b.open()
    b.enable_amplifiers()
    b.release_brake()
    assert b.amplifiers_enabled and not b.brake_engaged
    b.close()
    assert not b.amplifiers_enabled and b.brake_engaged
    b.close()  # idempotent
    b.open()  # re-open after cleanup: safe again
    assert not b.amplifiers_enabled and b.brake_engaged


def test_disabled_amplifiers_apply_zero_volts_and_the_plant_coasts():
    ref = MachineSim(MODEL, RATE, quiet())
    b = active(MachineSim(MODEL, RATE, quiet()))
    for k in range(100):
        ref.measure(k)
        ref.apply((5.0, -5.0, 5.0))
        b.read_encoders(k)
        b.write_commands(k, (5.0, -5.0, 5.0))
    b.disable_amplifiers()
    before = b.ground_truth(99)[0]
    for k in range(100, 200):
        ref.measure(k)
        ref.apply((0.0, 0.0, 0.0))  # no current: exactly the plant's free response
        b.read_encoders(k)
        b.write_commands(k, (5.0, -5.0, 5.0))
        assert b.last_applied == (0.0, 0.0, 0.0)
    assert states(b.sim) == states(ref)
    after = b.ground_truth(199)[0]
    assert all(abs(a - c) > 1e-9 for a, c in zip(after, before))  # it moved: coasting


def test_disabled_amplifiers_drop_the_delayed_command():
    b = active(MachineSim(MODEL, RATE, quiet(), delay_ticks=1))
    b.write_commands(0, (5.0, 5.0, 5.0))
    assert b.last_applied == (0.0, 0.0, 0.0)  # u_-1
    b.disable_amplifiers()
    b.write_commands(1, (5.0, 5.0, 5.0))
    assert b.last_applied == (0.0, 0.0, 0.0)  # not the 5 V of tick 0
    b.enable_amplifiers()
    b.write_commands(2, (3.0, 3.0, 3.0))
    assert b.last_applied == (0.0, 0.0, 0.0)  # what was written while disabled: nothing
    b.write_commands(3, (3.0, 3.0, 3.0))
    assert b.last_applied == (3.0, 3.0, 3.0)


def test_brake_freezes_the_plant():
    b = active(MachineSim(MODEL, RATE, quiet()))
    for k in range(100):
        b.read_encoders(k)
        b.write_commands(k, (8.0, -6.0, 4.0))
    b.engage_brake()  # amplifiers still enabled: the brake alone holds
    frozen = b.read_encoders(100)
    true = b.ground_truth(100)[0]
    state = states(b.sim)
    assert all(abs(v) > 1e-6 for v in frozen)
    for k in range(100, 150):
        assert b.read_encoders(k) == frozen
        assert b.ground_truth(k)[0] == true
        b.write_commands(k, (10.0, -10.0, 10.0))
        assert b.last_applied is None
    assert states(b.sim) == state
    b.release_brake()
    b.read_encoders(150)
    b.write_commands(150, (10.0, -10.0, 10.0))
    assert b.last_applied == (10.0, -10.0, 10.0)
    assert b.read_encoders(151) != frozen


def test_the_brake_stops_the_axis_where_it_is():
    """Engaged while the axes move fast, the brake leaves them at rest at their position:
    released with the input that holds that position (y / G(1)), no axis moves by more
    than 1e-12 m in 200 ticks, where before the brake each moved by millimetres."""
    b = active(MachineSim(MODEL, RATE, quiet()))
    for k in range(300):
        b.read_encoders(k)
        b.write_commands(k, (8.0, -6.0, 4.0))
    before = np.array(b.ground_truth(299)[0])
    b.read_encoders(300)
    moving = np.array(b.ground_truth(300)[0]) - before
    assert np.all(np.abs(moving) > 1e-6)  # m per tick: each axis moves
    b.engage_brake()
    held = np.array(b.ground_truth(300)[0])
    b.release_brake()
    dc = [float(np.polyval(MODEL.axes[a].num, 0) / np.polyval(MODEL.axes[a].den, 0))
          for a in "xyz"]
    hold = tuple(float(y / g) for y, g in zip(held, dc))
    for k in range(300, 500):
        b.read_encoders(k)
        b.write_commands(k, hold)  # type: ignore[arg-type]
    b.read_encoders(500)
    assert np.all(np.abs(np.array(b.ground_truth(500)[0]) - held) < 1e-12)


def test_make_backend():
    sim = MachineSim(MODEL, RATE, quiet())
    b = make_backend("sim", sim=sim)
    assert isinstance(b, SimBackend) and b.sim is sim
    assert sorted(BACKENDS) == ["sim", "udp"] and BACKENDS["sim"] is SimBackend
    with pytest.raises(ValueError, match=r"unknown backend .nidaq.; known backends: sim, udp"):
        make_backend("nidaq")


def test_backend_is_abstract_and_ground_truth_defaults_to_none():
    with pytest.raises(TypeError):
        Backend()  # type: ignore[abstract]

    class Null(Backend):
        def open(self, config=None): ...
        def read_encoders(self, k): return (0.0, 0.0, 0.0)
        def write_commands(self, k, volts): ...
        def enable_amplifiers(self): ...
        def disable_amplifiers(self): ...
        def engage_brake(self): ...
        def release_brake(self): ...
        def close(self): ...
        amplifiers_enabled = False
        brake_engaged = True

    assert Null().ground_truth(0) is None
