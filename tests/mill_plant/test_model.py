"""Tests for the machine model file (mill_common.machine)."""

from pathlib import Path

import numpy as np
import pytest

from mill_common.config import ConfigError
from mill_common.machine import load_machine_model, machine_model_path

SHIPPED = machine_model_path()
UM = 1e-6

# Thesis chapter 2, V -> um
THESIS = {
    "x": ([5.693e4, 1389.0], [1.0, 0.2268, 0.002058]),
    "y": ([5.48e5, 1.367e4], [1.0, 1.644, 8.198, 0.06571]),
    "z": ([3.556e5, 5.468e6], [1.0, 607.5, 344.0, 2643.0]),
}


def write_variant(tmp_path: Path, old: str, new: str, count: int = 1) -> Path:
    text = SHIPPED.read_text(encoding="utf-8")
    assert text.count(old) >= count, f"{old!r} not in the shipped model"
    p = tmp_path / "model.yaml"
    p.write_text(text.replace(old, new, count), encoding="utf-8")
    return p


def test_shipped_model_loads():
    m = load_machine_model()
    assert SHIPPED.name == "machine_default.yaml"
    assert m.source == str(SHIPPED)
    assert "thesis" in m.description
    assert sorted(m.axes) == ["x", "y", "z"]
    # loading by name and by path gives the same model
    assert load_machine_model("machine_default").axes == m.axes
    assert load_machine_model(SHIPPED).axes == m.axes


@pytest.mark.parametrize("axis", ["x", "y", "z"])
def test_units_converted(axis):
    ax = load_machine_model().axes[axis]
    num_um, den = THESIS[axis]
    assert ax.name == axis
    assert ax.num == pytest.approx([c * UM for c in num_um], rel=1e-15)
    assert ax.den == tuple(den)
    assert ax.command_limit_v == 10.0
    assert ax.encoder_resolution_m == pytest.approx(10e-9, rel=1e-15)
    assert ax.continuous().dcgain() == pytest.approx(num_um[-1] / den[-1] * UM, rel=1e-12)


def test_x_dc_gain_and_travel():
    m = load_machine_model()
    assert m.axes["x"].continuous().dcgain() == pytest.approx(1389 / 0.002058 * 1e-6, rel=1e-12)
    for a in ("x", "y"):
        assert m.axes[a].travel_min_m == pytest.approx(-0.025, rel=1e-15)
        assert m.axes[a].travel_max_m == pytest.approx(0.025, rel=1e-15)
    assert m.axes["z"].travel_min_m == pytest.approx(-0.015, rel=1e-15)
    assert m.axes["z"].travel_max_m == pytest.approx(0.015, rel=1e-15)


def test_discrete_is_zoh_at_rate():
    ax = load_machine_model().axes["z"]
    d = ax.discrete(1000.0)
    assert d.dt == pytest.approx(1e-3, rel=1e-15)
    expect = np.sort_complex(np.exp(ax.continuous().poles() * 1e-3))
    assert np.max(np.abs(np.sort_complex(d.poles()) - expect)) < 1e-14
    assert d.d == 0.0


def test_output_unit_mm_and_m(tmp_path):
    p = write_variant(tmp_path, "output_unit: um", "output_unit: mm")
    m = load_machine_model(p)
    assert m.axes["x"].num == pytest.approx([56.93, 1.389], rel=1e-15)
    assert m.axes["y"].num == pytest.approx([0.548, 0.01367], rel=1e-15)  # still um
    p = write_variant(tmp_path, "output_unit: um", "output_unit: m")
    assert load_machine_model(p).axes["x"].num == (5.693e4, 1389.0)


def test_encoder_resolution_optional(tmp_path):
    p = write_variant(tmp_path, "    encoder_resolution_nm: 10\n", "", count=1)
    m = load_machine_model(p)
    assert m.axes["x"].encoder_resolution_m == 0.0
    assert m.axes["y"].encoder_resolution_m == pytest.approx(1e-8)


@pytest.mark.parametrize("old,new,msg", [
    ("command_limit_v: 10", "comand_limit_v: 10", r"did you mean 'command_limit_v'"),
    ("num: [5.693e4, 1389]", "numm: [5.693e4, 1389]",
     r"axes\.x\.(numm: unknown key \(did you mean 'num'\?\)|num: required key is missing)"),
    ("num: [5.693e4, 1389]", "zzz: [5.693e4, 1389]", r"axes\.x\.num: required key is missing"),
    ("den: [1, 0.2268, 0.002058]", "den: [1, 0.2268, 0.002058]\n    gain: 3",
     r"axes\.x\.gain: unknown key"),
    ("num: [5.693e4, 1389]", "num: [1, 5.693e4, 1389, 3]", r"must be strictly proper"),
    ("den: [1, 0.2268, 0.002058]", "den: [0, 0.2268, 0.002058]", r"leading coefficient"),
    ("travel_min_mm: -25", "travel_min_mm: 25", r"axes\.x: travel_min must be below travel_max"),
    ("travel_min_mm: -25", "travel_min_mm: 30", r"travel_min must be below travel_max"),
    ("encoder_resolution_nm: 10", "encoder_resolution_nm: -10",
     r"axes\.x\.encoder_resolution: must be >= 0"),
    ("command_limit_v: 10", "command_limit_v: 0", r"command_limit_v: must be > 0"),
    ("command_limit_v: 10", "command_limit: 10", r"state the unit in the key"),
    ("output_unit: um", "output_unit: in", r"'in' is not one of: m, mm, um"),
    ("input_unit: V", "input_unit: mV", r"'mV' is not one of: V"),
    ("travel_max_mm: 25", "travel_max_mm: 25\n    travel_max_um: 25000",
     r"give travel_max once"),
    ("num: [5.693e4, 1389]", "num: [5.693e4, .nan]", r"num\[1\]: must be finite"),
    ("  z:\n", "  w:\n", r"axes\.z: required key is missing"),
])
def test_bad_model_files_refused(tmp_path, old, new, msg):
    p = write_variant(tmp_path, old, new)
    with pytest.raises(ConfigError, match=msg):
        load_machine_model(p)


def test_unknown_top_level_key(tmp_path):
    p = tmp_path / "model.yaml"
    p.write_text(SHIPPED.read_text(encoding="utf-8") + "descripton: typo\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"model\.yaml\.descripton: unknown key "
                                          r"\(did you mean 'description'\?\)"):
        load_machine_model(p)


def test_invalid_yaml_and_missing_file(tmp_path):
    p = write_variant(tmp_path, "num: [5.693e4, 1389]", "num: [5.693e4, 1389")
    with pytest.raises(ConfigError, match=r"invalid YAML at line \d+"):
        load_machine_model(p)
    with pytest.raises(ConfigError, match="machine model not found"):
        load_machine_model(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match=r"unknown machine model 'nope' \(shipped: .*"
                                          r"machine_default"):
        load_machine_model("nope")


def test_biproper_plant_refused(tmp_path):
    p = write_variant(tmp_path, "num: [5.693e4, 1389]", "num: [2, 5.693e4, 1389]")
    with pytest.raises(ConfigError):
        load_machine_model(p)
