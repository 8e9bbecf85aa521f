"""Tests for the position disturbances (mill_plant.disturbance)."""

import math

import numpy as np
import pytest

from mill_common.config import ConfigError, parse_yaml
from mill_plant.disturbance import (
    DisturbanceTable,
    Noise,
    Ramp,
    Sinusoid,
    Step,
    parse_disturbances,
)

XYZ = ("x", "y", "z")


def parse(text: str):
    return parse_disturbances(parse_yaml(text, "scenario.yaml").sections("disturbances"))


def test_sinusoid_values_at_known_ticks():
    amp, w, ph, rate = 100e-6, 75.0, 0.3, 1000.0
    tab = DisturbanceTable([Sinusoid(amp, w, ph, XYZ)], rate, 2000, seed=0)
    for k in (0, 1, 21, 500, 1999):
        v = amp * math.sin(w * k / rate + ph)
        assert tab.at(k) == pytest.approx((v, v, v), rel=1e-12, abs=1e-20)
    # quarter period of 75 rad/s: t = pi/150 s, not on a tick; peak bounded by amplitude
    assert np.max(np.abs(tab.array)) <= amp
    assert np.max(np.abs(tab.array)) == pytest.approx(amp, rel=1e-4)
    assert tab.at(0)[0] == pytest.approx(amp * math.sin(ph), rel=1e-15)


def test_sinusoid_only_on_its_axes_and_terms_add():
    terms = [Sinusoid(1e-6, 10.0, 0.0, ("y",)), Step(2e-6, 0.0, ("y", "z"))]
    tab = DisturbanceTable(terms, 100.0, 50, seed=1)
    assert np.all(tab.array[:, 0] == 0.0)
    k = 7
    assert tab.at(k)[1] == pytest.approx(1e-6 * math.sin(10.0 * k / 100.0) + 2e-6, rel=1e-14)
    assert tab.at(k)[2] == 2e-6


def test_step_switches_at_its_time():
    tab = DisturbanceTable([Step(5e-6, 0.5, ("x",))], 1000.0, 1000, seed=0)
    assert tab.at(499) == (0.0, 0.0, 0.0)
    assert tab.at(500) == (5e-6, 0.0, 0.0)
    assert tab.at(999) == (5e-6, 0.0, 0.0)
    assert int(np.count_nonzero(tab.array[:, 0])) == 500
    neg = DisturbanceTable([Step(-1e-6, 0.0, XYZ)], 1000.0, 3, seed=0)
    assert neg.at(0) == (-1e-6, -1e-6, -1e-6)


def test_zero_outside_table():
    tab = DisturbanceTable([Step(1e-6, 0.0, XYZ)], 1000.0, 10, seed=0)
    assert tab.at(9) == (1e-6, 1e-6, 1e-6)
    assert tab.at(10) == (0.0, 0.0, 0.0)
    assert tab.at(-1) == (0.0, 0.0, 0.0)
    assert tab.array.shape == (10, 3)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_noise_rms(seed):
    rms = 2e-6
    tab = DisturbanceTable([Noise(rms, 50.0, XYZ)], 1000.0, 20000, seed=seed)
    measured = np.sqrt(np.mean(tab.array ** 2, axis=0))
    assert np.all(np.abs(measured / rms - 1.0) < 0.10), measured
    # the three axes get different noise
    assert not np.array_equal(tab.array[:, 0], tab.array[:, 1])
    assert abs(np.corrcoef(tab.array[:, 0], tab.array[:, 1])[0, 1]) < 0.3


def test_noise_band_limited():
    bw_hz, rate, n = 20.0, 1000.0, 16384
    x = DisturbanceTable([Noise(1e-6, bw_hz, ("x",))], rate, n, seed=4).array[:, 0]
    spec = np.abs(np.fft.rfft(x * np.hanning(n))) ** 2
    f = np.fft.rfftfreq(n, 1.0 / rate)
    assert spec[f > bw_hz * 1.05].sum() < 1e-9 * spec.sum()
    # and the power is spread over the band (not all in one line)
    assert spec[f < bw_hz / 2].sum() > 0.2 * spec.sum()
    assert spec[(f > bw_hz / 2) & (f <= bw_hz * 1.05)].sum() > 0.2 * spec.sum()


def test_noise_reproducible_and_seeded():
    terms = [Noise(1e-6, 100.0, XYZ)]
    a = DisturbanceTable(terms, 1000.0, 3000, seed=42).array
    b = DisturbanceTable(terms, 1000.0, 3000, seed=42).array
    c = DisturbanceTable(terms, 1000.0, 3000, seed=43).array
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    assert np.max(np.abs(a - c)) > 1e-7


def test_noise_prefix_property():
    terms = [Noise(1e-6, 100.0, XYZ), Sinusoid(1e-4, 75.0, 0.0, ("z",))]
    short = DisturbanceTable(terms, 1000.0, 1000, seed=9)
    long = DisturbanceTable(terms, 1000.0, 2000, seed=9)
    assert np.array_equal(short.array, long.array[:1000])
    assert [short.at(k) for k in range(1000)] == [long.at(k) for k in range(1000)]


def test_noise_depends_on_term_index():
    one = DisturbanceTable([Noise(1e-6, 100.0, ("x",))], 1000.0, 500, seed=5).array[:, 0]
    two = DisturbanceTable([Step(0.0, 0.0, ("x",)), Noise(1e-6, 100.0, ("x",))], 1000.0, 500,
                           seed=5).array[:, 0]
    assert not np.array_equal(one, two)


def test_parse_all_kinds():
    terms = parse("""
disturbances:
  - type: sinusoid
    amplitude_um: 100
    frequency_rad_s: 75
  - type: sinusoid
    amplitude_mm: 0.01
    frequency_hz: 2
    phase_deg: 90
    axes: [z]
  - type: step
    amplitude_um: -3
    time_ms: 250
    axes: xy
  - type: noise
    rms_nm: 50
    bandwidth_hz: 100
""")
    s1, s2, st, nz = terms
    assert s1 == Sinusoid(pytest.approx(1e-4), 75.0, 0.0, XYZ)
    assert s2.amplitude_m == pytest.approx(1e-5)
    assert s2.frequency_rad_s == pytest.approx(4 * math.pi, rel=1e-15)
    assert s2.phase_rad == pytest.approx(math.pi / 2, rel=1e-15)
    assert s2.axes == ("z",)
    assert st == Step(pytest.approx(-3e-6), pytest.approx(0.25), ("x", "y"))
    assert isinstance(nz, Noise)
    assert nz.rms_m == pytest.approx(5e-8)
    assert nz.bandwidth_hz == pytest.approx(100.0, rel=1e-14)  # hz -> rad/s -> hz
    assert nz.axes == XYZ


def test_parsed_thesis_disturbance_table():
    terms = parse("disturbances:\n  - {type: sinusoid, amplitude_um: 100, frequency_rad_s: 75}\n")
    tab = DisturbanceTable(terms, 1000.0, 100, seed=0)
    assert tab.at(40)[1] == pytest.approx(100e-6 * math.sin(75 * 0.04), rel=1e-13)


@pytest.mark.parametrize("entry,msg", [
    ("{type: wave, amplitude_um: 1}", r"disturbances\[0\]\.type: 'wave' is not one of"),
    ("{amplitude_um: 1}", r"disturbances\[0\]\.type: required key is missing"),
    ("{type: sinusoid, amplitude_um: 1}", r"frequency"),
    ("{type: sinusoid, amplitude_um: 1, frequency_rad_s: 0}", r"frequency_rad_s: must be > 0"),
    ("{type: sinusoid, amplitude: 1, frequency_rad_s: 5}", r"state the unit in the key"),
    ("{type: sinusoid, amplitude_um: 1, frequency_rad_s: 5, axes: [w]}",
     r"axes: expected a list of axes from x, y, z"),
    ("{type: sinusoid, amplitude_um: 1, frequency_rad_s: 5, axes: []}", r"axes: expected a list"),
    ("{type: step, amplitude_um: 1, tme_s: 2}", r"tme_s: unknown key \(did you mean 'time_s'"),
    ("{type: noise, rms_um: -1, bandwidth_hz: 10}", r"disturbances\[0\]\.rms: must be >= 0"),
    ("{type: noise, rms_um: 1}", r"bandwidth"),
    ("{type: noise, rms_um: 1, bandwidth_hz: -5}", r"bandwidth_hz: must be > 0"),
    ("{type: step, amplitude_um: .nan}", r"amplitude_um: must be finite"),
])
def test_parse_errors(entry, msg):
    with pytest.raises(ConfigError, match=msg):
        parse(f"disturbances:\n  - {entry}\n")


def test_parse_empty():
    assert parse("disturbances: []\n") == []
    assert parse("disturbances: null\n") == []
    tab = DisturbanceTable([], 1000.0, 5, seed=0)
    assert tab.at(3) == (0.0, 0.0, 0.0)


def test_noise_above_nyquist_refused():
    with pytest.raises(ValueError):
        DisturbanceTable([Noise(1e-6, 800.0, ("x",))], 1000.0, 100, seed=0)


def test_any_chunking_and_no_end_give_the_tables_values():
    """A disturbance without end (the DAQ emulator's), evaluated a few ticks at a time, gives
    bit for bit the values of a run's table (a plant of N ticks: one whole chunk), and goes
    on beyond any N; the same for every chunk length tried."""
    terms = [Noise(1e-6, 40.0, XYZ), Sinusoid(2e-6, 31.4, 0.3, ("x", "z")),
             Ramp(3e-6, 0.1, ("y",)), Step(1e-6, 0.05, XYZ)]
    n = 3000
    table = DisturbanceTable(terms, 1000.0, n, seed=7)
    run = [table.at(k) for k in range(n)]
    for chunk in (1, 7, 16, 333):
        endless = DisturbanceTable(terms, 1000.0, None, seed=7, chunk_ticks=chunk)
        assert [endless.at(k) for k in range(n)] == run, chunk
    endless = DisturbanceTable(terms, 1000.0, None, seed=7, chunk_ticks=16)
    assert table.at(n) == (0.0, 0.0, 0.0)  # a run's table ends with the run
    far = endless.at(10 * (1 << 15) + 5)
    assert all(v != 0.0 for v in far)
    assert far == tuple(DisturbanceTable(terms, 1000.0, 10 * (1 << 15) + 6, 7).values(
        10 * (1 << 15) + 5, 10 * (1 << 15) + 6)[0])
    with pytest.raises(ValueError, match="no whole-run table"):
        endless.array  # noqa: B018
