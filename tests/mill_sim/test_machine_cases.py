"""The machines commissioning is checked on are what their descriptions say."""

from __future__ import annotations

import numpy as np
import pytest

from mill_common.machine import AxisModel, load_machine_model
from mill_sim.machine_cases import CASES, get_case, moved, with_mode, write_case

BASE = load_machine_model()


def roots(ax: AxisModel) -> np.ndarray:
    return np.sort_complex(np.roots(ax.den))


def dc(ax: AxisModel) -> float:
    return float(np.polyval(ax.num, 0) / np.polyval(ax.den, 0))


def test_moving_scales_every_pole_and_zero_and_the_gain():
    for a in "xyz":
        ax = BASE.axes[a]
        m = moved(ax, 1.3, 0.7)
        assert np.allclose(roots(m), 1.3 * roots(ax), rtol=1e-9)
        assert np.allclose(np.sort_complex(np.roots(m.num)), 1.3 * np.sort_complex(
            np.roots(ax.num)), rtol=1e-9)
        assert dc(m) == pytest.approx(0.7 * dc(ax), rel=1e-9)
        assert m.den[0] == 1.0


def test_an_added_mode_has_its_frequency_damping_and_unit_dc_gain():
    ax = BASE.axes["y"]
    m = with_mode(ax, 300.0, 0.03)
    new = [p for p in np.roots(m.den) if abs(p) > 100]
    assert len(new) == 2
    assert abs(new[0]) == pytest.approx(300.0, rel=1e-9)
    assert -new[0].real / abs(new[0]) == pytest.approx(0.03, rel=1e-9)
    assert dc(m) == pytest.approx(dc(ax), rel=1e-9)


def test_the_set_and_its_goals(tmp_path):
    assert list(CASES) == ["shipped", "moved_up", "moved_down", "mode_y", "stick_slip",
                           "amp_6v", "tone_40", "two_tones", "noise"]
    assert all(ax.friction is not None and ax.friction.static_v == 0.05
               for ax in get_case("stick_slip").model.axes.values())
    assert {ax.command_limit_v for ax in get_case("amp_6v").model.axes.values()} == {6.0}
    c = get_case("shipped")
    assert c.goal_um(5.05) == pytest.approx(7.575) and c.goal_um(0.0) == 1.5
    for name in CASES:
        model, dist = write_case(get_case(name), tmp_path)
        back = load_machine_model(model)
        for a in "xyz":
            assert np.allclose(back.axes[a].den, get_case(name).model.axes[a].den, rtol=1e-15)
        assert dist.read_text() == get_case(name).disturbance
    with pytest.raises(KeyError, match="no commissioning case 'nope'"):
        get_case("nope")
